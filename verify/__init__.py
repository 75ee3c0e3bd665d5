"""pirlhfi.verify: the C firmware checked against the golden model (sim/fw_ref), with no
learning in it. Imports pirlhfi.sim only.

``cbuild`` (C builds through cffi), ``firmware`` (where the C lives), ``cfg_codegen`` (the
controller cfg as C), ``sin_table`` (the generated sine table), ``c_controller`` (the C
controller on the host), ``lockstep`` (C and golden tick by tick), ``sil`` (software in the
loop), ``pil`` / ``pil_actor`` / ``pil_ctrl`` / ``pil_isr`` / ``pil_isr_actor`` (processor in the
loop on an emulated Cortex-M4), ``cycles`` (the Cortex-M4 cycle model), ``avr`` (the 16-bit-int
build and the emulated AVR run), ``c2000`` (the C28x cycle estimate) and ``bundle`` (the
firmware bundle a DSP project takes).
"""

__all__ = ["avr", "bundle", "c2000", "c_controller", "cbuild", "cfg_codegen", "cycles"]
__all__ += ["firmware", "lockstep"]
__all__ += ["pil", "pil_actor", "pil_ctrl", "pil_isr", "pil_isr_actor", "sil", "sin_table"]
