"""Amplitude policies by spec, every kind: the train layer's (train/baselines.py) and the
embedded actor of a run folder, quantized here as ``pirlhfi export RUN`` would (the export's
defaults: formats.OBS_LSB inputs, Q10 V output, synthetic calibration states, seed 0). A run
folder that holds its own export (``RUN/export``, as a sweep writes it, perhaps a sized student)
is refused: its deployed actor is the export, not the float actor quantized anew."""

from __future__ import annotations

from pathlib import Path

from pirlhfi.export import export_run, quantize
from pirlhfi.sim.ctrl_pars import CtrlPars
from pirlhfi.sim.errors import ModelFileError
from pirlhfi.train import actor_io, baselines

__all__ = ["make_policy"]


def make_policy(spec: str, base: CtrlPars | None = None) -> baselines.Policy:
    """Policy from a spec string: fixed | fixed:V | heuristic | vesc | actor:RUN_DIR |
    embedded:EXPORT_OR_RUN_DIR (base: the controller tuning, default CtrlPars())."""
    base = base or CtrlPars()
    kind, _, arg = spec.partition(":")
    folder = Path(arg)
    if kind == "embedded" and arg and not (folder / actor_io.MODEL_FILE).is_file():
        if not (folder / "actor.safetensors").is_file():
            raise ModelFileError(
                f"{spec}: {folder} holds neither {actor_io.MODEL_FILE} (an export) nor "
                "actor.safetensors (a run)"
            )
        if (folder / "export" / actor_io.MODEL_FILE).is_file():
            raise ModelFileError(
                f"{spec}: {folder} holds its export {folder / 'export'}, the actor it deploys"
                " (perhaps a sized student); quantizing the float actor anew would evaluate"
                " another actor",
                hint=f"pass embedded:{folder / 'export'}",
            )
        actor, _ = actor_io.load_actor(folder)
        states = export_run.synthetic_states(actor, export_run.N_SYNTHETIC, 0)
        q = quantize.quantize(actor, export_run.default_in_lsb(actor), states)
        algo, training = baselines.run_info(folder)
        ia = actor_io.IntegerActor(q.model, q.opts.out_lsb, actor.contract)
        return baselines.embedded_policy(ia, base, folder, algo, training)
    return baselines.train_policy(spec, base)
