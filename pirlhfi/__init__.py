"""pirlhfi: physics-informed RL for the HFI amplitude of encoderless 48 V PMSM drives.

Layers, each importing only those below it, a diamond: ``pirlhfi.sim`` (plant, golden
controller, the closed loop, scenarios) <- {``pirlhfi.train`` (env, reward, DDPG, evaluation),
``pirlhfi.verify`` (the C checked against the golden model: SIL, PIL, cycles, the firmware
bundle)} <- ``pirlhfi.export`` (ONNX, quantizer, C codegen, the latency budget) <- the command
layer: ``pirlhfi.config`` (the run configuration), ``pirlhfi.pipeline`` (the main job),
``pirlhfi.sweep`` (sweeps), ``pirlhfi.commands`` and ``pirlhfi.cli`` (the command line).
"""

__version__ = "0.1.0"
__all__ = ["cli", "commands", "config", "pipeline", "sweep", "toml_writer"]
