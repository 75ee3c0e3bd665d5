"""The controller (fw_ctrl_init, fw_ctrl_step) brought up on the emulated Cortex-M4: the one
bring-up of the ISR cycle bench and the start-up lock-step (verify/pil_isr.py) and of the ISR
with the embedded actor (verify/pil_isr_actor.py).

``ctrl_image`` cross-builds firmware_c's controller sources (plus, on request, an actor's
weights or the DSP kernel); ``ArmCtrl.load`` loads the image in Unicorn (verify/pil.py), puts
the cfg record into SRAM and allocates the state, input and output records there; its
``init`` and ``step`` call the controller on them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pirlhfi.sim.fw_ref import ctrl
from pirlhfi.verify.firmware import ctrl_sources, firmware_dir
from pirlhfi.verify.pil import OPT_VARIANTS, Image, Pil, Trace, cross_build

__all__ = ["ArmCtrl", "ctrl_image"]


def ctrl_image(
    build_dir: Path,
    opt: tuple[str, ...] = OPT_VARIANTS["O2"],
    sources: tuple[Path, ...] = (),
    include_dirs: tuple[Path, ...] = (),
    defines: tuple[str, ...] = (),
) -> Image:
    """The controller cross-built with the compiler flags ``opt``: its sources and
    firmware_c/include, plus ``sources``, ``include_dirs`` and ``defines`` (an actor's
    weights and folder, the DSP kernel)."""
    includes = [firmware_dir() / "include", *include_dirs]
    return cross_build([*ctrl_sources(), *sources], build_dir, includes, opt, defines)


@dataclass(frozen=True)
class ArmCtrl:
    """A controller image in Unicorn and the SRAM addresses of its records: the cfg, the state,
    the input and the output; ``actor`` the address of the actor's model (0: none, NULL)."""

    pil: Pil
    cfg: int
    state: int
    ins: int
    out: int
    actor: int

    @classmethod
    def load(
        cls, elf: Path, cfg: np.ndarray, actor_prefix: str | None = None, wait_states: int = 0
    ) -> ArmCtrl:
        """Load the image (data reads from flash watched when ``wait_states`` > 0), put the
        first cfg record (ctrl_cfg_t) into SRAM and allocate the state, input and output
        records; the actor is ``<actor_prefix>_model`` of the image."""
        pil = Pil(elf, watch_flash_data=wait_states > 0)
        c_addr = pil.put(np.ascontiguousarray(cfg[:1]).view(np.uint8))
        s_addr = pil.alloc(ctrl.ctrl_state_t.itemsize)
        in_addr = pil.alloc(ctrl.ctrl_in_t.itemsize)
        out_addr = pil.alloc(ctrl.ctrl_out_t.itemsize)
        actor = 0 if actor_prefix is None else pil.symbol(f"{actor_prefix}_model")
        return cls(pil, c_addr, s_addr, in_addr, out_addr, actor)

    def init(self) -> int:
        """fw_ctrl_init on the state: its status."""
        status, _ = self.pil.call("fw_ctrl_init", self.state, self.cfg, self.actor)
        return status

    def step(self, inp: np.ndarray, trace: bool = False, flash_reads: bool = False) -> Trace | None:
        """fw_ctrl_step on one input (a ctrl_in_t record or its bytes): the call's Trace with
        ``trace`` (data reads from flash too with ``flash_reads``), else None."""
        self.pil.write(self.ins, np.ascontiguousarray(inp).view(np.uint8))
        _, tr = self.pil.call("fw_ctrl_step", self.state, self.cfg, self.actor, self.ins,
                              self.out, trace=trace, flash_reads=flash_reads)  # fmt: skip
        return tr

    def state_bytes(self) -> np.ndarray:
        """The state record's bytes (uint8 [sizeof ctrl_state_t])."""
        return self.pil.read(self.state, np.uint8, ctrl.ctrl_state_t.itemsize)

    def duty(self) -> np.ndarray:
        """The output record's three duties (uint16)."""
        return self.pil.read(self.out, np.uint16, 3)
