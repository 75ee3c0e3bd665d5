"""pirlhfi.sim: the PMSM plant, inverter, sensors, profiles and parameters (SI units), the one
closed loop (``loop``) and the golden fixed-point controller (``fw_ref``).

What a user imports: ``params`` (SimPars), ``presets`` (plant presets), ``plant`` (Plant),
``loop`` (Runner, golden, run), ``ctrl_pars`` (CtrlPars, build_cfg), ``profiles``,
``scenarios`` (the evaluation scenario sets), ``trace`` (trace files), ``metrics``; ``bench``
measures speed.
"""

__all__ = ["bench", "ctrl_pars", "loop", "metrics", "params", "plant", "presets", "profiles"]
__all__ += ["scenarios", "trace"]
