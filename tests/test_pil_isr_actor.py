"""The whole ISR with a trained actor on the emulated Cortex-M4 = host C = golden model, every
tick of the quick scenarios (shortened); worst-case inputs drive the saturation branches.

The actor is the PIRL actor of the quick pipeline committed in docs/results/pil/quick_pirl_s0
(6 inputs, 64-64), exported here with the current codegen. Each of the 5 quick scenarios runs
TICKS ticks (0.1 s: 10 slow tasks with the actor) through the SMLAD build (dsp-O3-unroll) and
the portable build (O2); the full suite at the scenario set's duration is
`pirlhfi pil docs/results/pil/quick_pirl_s0 --scenario all` (docs/results/pil/).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pirlhfi.export import export_run
from pirlhfi.sim.fw_ref.formats import OBS_LSB
from pirlhfi.verify import pil_isr_actor as P
from pirlhfi.verify.c_controller import (
    actor_pointer,
    build_ctrl,
    load_export,
    mlp_model_from_c,
)

pytest.importorskip("unicorn")
ACTOR = Path(__file__).parents[1] / "docs" / "results" / "pil" / "quick_pirl_s0"
TICKS = 1000


@pytest.fixture(scope="module")
def exported(tmp_path_factory, cbuild_dir):
    out = tmp_path_factory.mktemp("pil_isr") / "export"
    export_run.export(ACTOR, out, in_lsb=list(OBS_LSB[:6]))
    exp = load_export(out)
    mod = build_ctrl(cbuild_dir, actor=exp)
    return exp, mod, mlp_model_from_c(mod, actor_pointer(mod, exp))


def test_isr_with_trained_actor_bit_exact_on_the_quick_scenarios(exported, tmp_path) -> None:
    """Every tick of every quick scenario (TICKS each) identical on ARM (both builds), host C
    and golden; the slow (actor) ticks cost more than the others."""
    exp = exported[0]
    res, cov = P.run_suite({"quick_pirl_s0": exp}, _quick(), TICKS * 1e-4,
                           ("dsp-O3-unroll", "O2"), tmp_path / "pil", traced_ticks=40,
                           worst_ticks=150, progress=False)  # fmt: skip
    a = res["actors"]["quick_pirl_s0"]
    assert a["sizes"] == [6, 64, 64, 1]
    for name, row in a["scenarios"].items():
        assert row["ticks"] == TICKS and row["host_c_mismatch"] is None, name
        for v in ("dsp-O3-unroll", "O2"):
            assert row[v]["bit_exact"] and row[v]["ticks_compared"] == TICKS, (name, v)
    assert res["bit_exact"]
    # the slow ticks (actor inside) cost more than the others, and the worst case is a max
    w = a["worst_case"]["dsp-O3-unroll"]["max_over_all_traced"]
    assert w["cycles_slow_tick"]["central"] > w["cycles_fast_tick"]["central"] > 0
    assert "fw_mlp_dsp_layer" in cov and "fw_ctrl_step" in cov


def test_worst_case_inputs_drive_both_scale_backs_and_a_wrong_state_is_caught(
    exported, tmp_path
) -> None:
    """The fuzzed / raised-v_lim inputs run the voltage-circle root and the SVPWM division
    (fw_isqrt executes, a branch of fw_ctrl_step goes both ways) and stay bit-exact; a golden
    model that differs from the built actor is reported at the tick of the first actor call."""
    from pirlhfi.sim.ctrl_pars import CtrlPars, build_cfgs
    from pirlhfi.sim.params import SimPars

    exp, _mod, model = exported
    build = P.IsrBuild.make(exp, "dsp-O3-unroll", tmp_path / "pil")
    cfg = build_cfgs(exp.ctrl(CtrlPars()), SimPars(), 1)
    cw, iw = P.worst_case_inputs(cfg, 200, 3)
    r = P.replay(build, cw, iw, model)
    assert r.first_mismatch is None
    fns = P.executed_functions(build, [r])
    assert "fw_isqrt" in fns and "fw_svpwm_step" in fns
    rows = P.coverage(build, [r], ["fw_ctrl_step", "fw_svpwm_step"])
    assert any(x["kind"] == "branch" and x["taken"] > 0 and x["not_taken"] > 0 for x in rows)
    # the comparison can fail: a golden actor with a moved output bias differs at its first call
    b = model.b.copy()
    b[-1] += 1 << (int(model.shift[-1]) + 12)
    bad = P.replay(build, cw, iw[:20], model._replace(b=b), trace=False)
    assert bad.first_mismatch == 0  # tick 0 runs the slow task (the actor)


def _quick():
    from pirlhfi.sim import scenarios
    from pirlhfi.sim.params import SimPars

    return list(scenarios.quick(SimPars()).scenarios)
