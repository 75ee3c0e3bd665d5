"""A distilled student is its teacher in closed loop: the budget sizing's students
(export/sizing.py distil) run by the evaluation as a user meets them, their cost J and amplitude
beside the teacher's. The student of the last wave lost its teacher's command ("target" teachers
got "delta" students) and passed every test, as none ran it in closed loop; the planted twin of
that bug here must fail the same bound."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from contracts import contract

from pirlhfi.export import export_run, sizing
from pirlhfi.sim import scenarios
from pirlhfi.sim.ctrl_pars import CtrlPars, paper_setup
from pirlhfi.sim.params import SimPars
from pirlhfi.train import baselines
from pirlhfi.train.env import OBS_MEAN, OBS_SCALE
from pirlhfi.train.evaluate import run_policy
from pirlhfi.train.networks import Actor

PARS = SimPars()
CTRL = paper_setup(CtrlPars())
HALF = 0.5 * (CTRL.vh_max - CTRL.vh_min)  # the target command's bound


def _teacher() -> Actor:
    """A seeded "target" actor whose amplitude target moves with the load current."""
    torch.manual_seed(5)
    c = contract(5, HALF, (32, 32), OBS_MEAN[:5], OBS_SCALE[:5], command="target")
    a = Actor(c)
    with torch.no_grad():
        a.net[4].weight.mul_(0.3)
        a.net[4].bias.fill_(-0.3)
    return a.eval()


def _closed_loop(actor: Actor, name: str) -> tuple[float, np.ndarray]:
    """(mean cost J, V_h trace) of the actor as the evaluation runs it on two quick scenarios."""
    sset = scenarios.quick(PARS, CTRL)
    short = scenarios.ScenarioSet(sset.scenarios[:2], 0.45, 0.25)
    pol = baselines.actor_policy(actor, CTRL, name)
    res = run_policy(pol, short, PARS, seed=0, progress=False, trace_keys=("V_h",))
    j = float(np.mean([r["mean_cost_J"] for r in res.rows]))
    return j, np.stack([res.traces[s.name]["V_h"] for s in short.scenarios])


@pytest.fixture(scope="module")
def teacher_and_students():
    teacher = _teacher()
    states = export_run.synthetic_states(teacher, 4096, 0)
    student, rms = sizing.distil(teacher, (16, 16), states, steps=1500)
    # the planted bug: the student built without the teacher's command, as export/sizing.py did
    planted = Actor(teacher.contract.__class__(**{**teacher.contract.__dict__, "command": "delta",
                                                  "hidden": (16, 16)}))  # fmt: skip
    planted.load_state_dict(student.state_dict())
    return teacher, student.eval(), planted.eval(), rms


def test_the_student_keeps_the_teachers_contract(teacher_and_students):
    teacher, student, _, rms = teacher_and_students
    teacher.contract.require_same(student.contract, "student", ignore_hidden=True)
    assert student.hidden == (16, 16) and rms < 0.05 * HALF


def _gap(teacher: Actor, other: Actor) -> tuple[float, float]:
    j_t, v_t = _closed_loop(teacher, "teacher")
    j_o, v_o = _closed_loop(other, "student")
    return abs(j_o - j_t) / j_t, float(np.max(np.abs(v_o - v_t)))


def test_the_student_costs_what_its_teacher_costs_in_closed_loop(teacher_and_students):
    teacher, student, planted, _ = teacher_and_students
    rel, dv = _gap(teacher, student)
    assert rel < 0.03 and dv < 0.25, (rel, dv)
    rel_bug, dv_bug = _gap(teacher, planted)
    assert not (rel_bug < 0.03 and dv_bug < 0.25), ("the planted bug passes", rel_bug, dv_bug)
