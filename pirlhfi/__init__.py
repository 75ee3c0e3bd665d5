"""pirlhfi: physics-informed RL for the HFI amplitude of encoderless 48 V PMSM drives.

Layers, each importing only those below it: ``pirlhfi.sim`` (plant, golden controller, the
closed loop) <- ``pirlhfi.train`` (env, reward, DDPG, evaluation) <- ``pirlhfi.export`` (ONNX,
quantizer, C codegen, SIL/PIL harnesses) <- ``pirlhfi.config`` (the run configuration),
``pirlhfi.pipeline`` (the main job) and ``pirlhfi.commands`` (the command line).
"""

__version__ = "0.1.0"
__all__ = ["commands", "config", "pipeline"]
