"""Where the C firmware lives and what it is made of: the one place that knows firmware_c's
layout (include/, src/, port/, tools/) for the host build, the cross build and the bundle.

A firmware folder is firmware_c itself or a bundle (verify/bundle.py), which keeps the same
include/ and src/ layout; ``root`` names it (default: the packaged firmware_c)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = [
    "CDEF_HEADERS",
    "CTRL_BLOCKS",
    "DSP_KERNEL",
    "ctrl_headers",
    "ctrl_sources",
    "firmware_dir",
    "port_template",
    "target_headers",
    "target_sources",
]

# controller blocks, one fw_<block>.c each, in dependency order
CTRL_BLOCKS = ("qmath", "pi", "bpf", "carrier", "demod", "observer", "transforms", "svpwm")
CTRL_BLOCKS += ("vh_law", "mlp", "cordic", "startup", "emf", "handover", "lockloss", "sqdemod")
CTRL_BLOCKS += ("fault",)
CTRL_BLOCKS += ("ctrl",)
# the actor's dense layer with the Cortex-M4 dual MACs, used by fw_mlp.c with -DFW_MLP_DSP
# (compiles to nothing without the DSP extension)
DSP_KERNEL = "mlp_dsp"
# headers whose cffi blocks declare the controller's C API, in dependency order
CDEF_HEADERS = ("fw_types.h", "fw_formats.h", "fw_qmath.h", "fw_pi.h", "fw_bpf.h")
CDEF_HEADERS += ("fw_carrier.h", "fw_demod.h", "fw_observer.h", "fw_transforms.h")
CDEF_HEADERS += ("fw_svpwm.h", "fw_vh_law.h", "fw_mlp.h", "fw_cordic.h", "fw_startup.h")
CDEF_HEADERS += ("fw_emf.h", "fw_handover.h", "fw_lockloss.h", "fw_sqdemod.h", "fw_fault.h")
CDEF_HEADERS += ("fw_ctrl.h",)


def firmware_dir() -> Path:
    """The packaged firmware_c folder (include/, src/, port/, tools/)."""
    return Path(str(resources.files("pirlhfi.firmware_c")))


def ctrl_sources(root: Path | None = None) -> list[Path]:
    """The controller's C sources (fw_ctrl and every block it calls)."""
    return [(root or firmware_dir()) / "src" / f"fw_{b}.c" for b in CTRL_BLOCKS]


def ctrl_headers(root: Path | None = None) -> list[Path]:
    """The controller's public headers, CDEF_HEADERS order."""
    return [(root or firmware_dir()) / "include" / h for h in CDEF_HEADERS]


def target_sources() -> list[Path]:
    """What a DSP project compiles: the controller's sources and the DSP kernel."""
    return [*ctrl_sources(), firmware_dir() / "src" / f"fw_{DSP_KERNEL}.c"]


def target_headers() -> list[Path]:
    """Every header of the target sources (firmware_c/include), sorted by name."""
    return sorted((firmware_dir() / "include").glob("fw_*.h"))


def port_template() -> Path:
    """The ADC-complete interrupt template of a Cortex-M application."""
    return firmware_dir() / "port" / "cortex_m_isr_example.c"
