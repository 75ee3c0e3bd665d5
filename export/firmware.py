"""Where the C firmware lives and what it is made of: the one place that knows firmware_c's
layout (include/, src/, port/, tools/) for the host build, the cross build and the bundle."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["CDEF_HEADERS", "CTRL_BLOCKS", "ctrl_headers", "ctrl_sources", "firmware_dir"]

# controller blocks, one fw_<block>.c each, in dependency order
CTRL_BLOCKS = ("qmath", "pi", "bpf", "carrier", "demod", "observer", "transforms", "svpwm")
CTRL_BLOCKS += ("vh_law", "mlp", "cordic", "startup", "emf", "handover", "lockloss", "sqdemod")
CTRL_BLOCKS += ("ctrl",)
# headers whose cffi blocks declare the controller's C API, in dependency order
CDEF_HEADERS = ("fw_types.h", "fw_formats.h", "fw_qmath.h", "fw_pi.h", "fw_bpf.h")
CDEF_HEADERS += ("fw_carrier.h", "fw_demod.h", "fw_observer.h", "fw_transforms.h")
CDEF_HEADERS += ("fw_svpwm.h", "fw_vh_law.h", "fw_mlp.h", "fw_cordic.h", "fw_startup.h")
CDEF_HEADERS += ("fw_emf.h", "fw_handover.h", "fw_lockloss.h", "fw_sqdemod.h", "fw_ctrl.h")


def firmware_dir() -> Path:
    """The packaged firmware_c folder (include/, src/, port/, tools/)."""
    return Path(str(resources.files("pirlhfi.firmware_c")))


def ctrl_sources() -> list[Path]:
    """The controller's C sources (fw_ctrl and every block it calls)."""
    return [firmware_dir() / "src" / f"fw_{b}.c" for b in CTRL_BLOCKS]


def ctrl_headers() -> list[Path]:
    """The controller's public headers, CDEF_HEADERS order."""
    return [firmware_dir() / "include" / h for h in CDEF_HEADERS]
