"""pirlhfi: physics-informed RL for the HFI amplitude of encoderless 48 V PMSM drives.

Layers, each importing only those below it, a diamond: ``pirlhfi.sim`` (plant, golden
controller, the closed loop, scenarios) <- {``pirlhfi.train`` (env, reward, DDPG, evaluation),
``pirlhfi.verify`` (the C checked against the golden model: SIL, PIL, cycles, the firmware
bundle)} <- ``pirlhfi.export`` (ONNX, quantizer, C codegen, the latency budget) <- the command
layer: ``pirlhfi.config`` (the run configuration), ``pirlhfi.pipeline`` (the main job),
``pirlhfi.sweep`` (sweeps), ``pirlhfi.commands`` and ``pirlhfi.cli`` (the command line).

Reproducibility (README "Reproducibility"): importing the package, which every ``pirlhfi.*``
import does first, sets ``DETERMINISTIC_ENV`` in ``os.environ`` before torch and numpy load, so
the same seed and config give the same actor bit for bit on any x86-64 machine with AVX2 and
FMA (same packages, same glibc): torch's CPU kernels run their AVX2 build on every such machine
(``ATEN_CPU_CAPABILITY=avx2``: an AVX-512 machine would otherwise pick its AVX-512 build, whose
vectorized sums and tanh round differently; the plain C++ build would also be CPU-independent
but costs about 1.5-2x per DDPG update on this machine), MKL's GEMM its CPU-independent branch (``MKL_CBWR``), numpy's float64 math its
AVX2/libm loops, not the AVX-512 ones. The numba kernels (sim/plant.py, sim/noise.py,
sim/fused.py) are compiled without FMA contraction, so they round the same for every CPU.
Child processes (the pipeline's training workers) inherit the settings. A process that imported
numpy before pirlhfi keeps numpy's dispatch; the trainer records torch's kernels, MKL's branch
and numba's CPU in result.json (``numerics``).

Importing the package also points numba's cache at a folder keyed by the sources that compile
(``NUMBA_CACHE_DIR``, ``pirlhfi.numba_cache``): numba alone would run a cached kernel's old code
after a change to a function it inlines from another file.
"""

import os
import sys

__version__ = "0.1.0"
__all__ = ["DETERMINISTIC_ENV", "cli", "commands", "config", "pipeline", "sweep", "toml_writer"]

# environment settings for CPU-independent results (see the module docstring); they win over
# the caller's values
DETERMINISTIC_ENV = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_CBWR": "COMPATIBLE",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
}
os.environ.update(DETERMINISTIC_ENV)

from pirlhfi.numba_cache import cache_dir  # noqa: E402 (it imports numpy: after the settings)

os.environ["NUMBA_CACHE_DIR"] = str(cache_dir())
if "numba" in sys.modules:  # imported before pirlhfi: numba reads its cache folder per kernel
    sys.modules["numba"].config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
