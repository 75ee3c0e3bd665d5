"""Budget-driven actor sizing: export the trained actor as it is when it fits the budget, else
distil it into smaller ones and export the smallest that fits and costs what its teacher costs.

The trained actor is measured first (its quantized C in the emulator, as below): when it fits
``budget_us * clock_mhz`` it is exported as trained, no student is distilled, and the table has
its row alone (with its closed-loop J when a plant is given), marked ``"as_trained"``.

Each candidate (two hidden layers of the same width, ``CANDIDATES``) is a student Actor with its
teacher's contract (sim/actor_contract.py: command, action bound, observation layout and
normalization; ``with_hidden``), fitted by supervised regression (Adam, seeded, MSE in V) to the
teacher's output on recorded states, then, given a ``rollout`` (states the environment visits
under an actor), by DAgger: ``dagger_rounds`` times the student is rolled out in closed loop,
the states it visits are labelled by the teacher, aggregated with the earlier ones and the
student refitted (warm start), so it learns the teacher's answer where its own errors take it.
Its quantized C (the export path: export/quantize.py, export/codegen.py) is cross-built as
``VARIANT`` and run in the emulator (verify/pil_actor.py ``measure_actor``): the worst case over
the timed inputs, central band, is its latency.

Choice: with a plant to evaluate on (``pars``), every candidate that fits ``budget_us *
clock_mhz`` and the teacher run as deployed (the integer actor inside the golden controller,
quantized on the same states) on the full suite's nominal scenarios (the evaluation's mean J;
``COST_SEEDS`` noise seeds); the
smallest fitting candidate whose mean cost J is at most (1 + ``tol``) × the teacher's is
exported (``NoFitError`` with the table when none is). Without a plant, the largest that fits
(by cycles alone, marked so). The table (hidden sizes, cycles, µs, distillation RMS error, mean
cost J, the teacher included) goes into the manifest's ``sizing`` section and ``sizing.md``.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from pirlhfi.sim.errors import ParameterError, PirlhfiError

CANDIDATES = (8, 16, 24, 32, 48)  # hidden width per layer, 2 layers
# noise seeds of the closed-loop cost of each candidate, on the full suite's 25 nominal
# scenarios (train/validation.py suite_set; the evaluation's mean J). On the quick suite's 3
# the 1 % test was noise-limited: the quick run's students cost +0.34 % (8-8), +0.10 %, +0.69 %
# against their teacher on seeds 0-1, but +3.5 %, +1.9 %, +2.3 % on seeds 0-3 (main 2411e9f);
# the full suite averages over 8 x as many scenarios. Seeds 1000-1001, apart from every
# evaluation's 0..N-1 on the same scenarios: with 0-1 the deployed row was scored on the cells
# its pass/fail test had seen (docs/results/deployed-18us, made so)
COST_SEEDS = (1000, 1001)
TOL = 0.01  # a student may cost at most 1 % more than its teacher
DAGGER_ROUNDS = 3  # rollouts of each student in the training env (the pipeline's)
VARIANT = "dsp-O3-unroll"  # the fastest exact build of the latency bench
BAND = "central"


class NoFitError(PirlhfiError):
    """No candidate actor fits the latency budget (exit code 1: the budget check failed)."""

    exit_code = 1


def distil(
    teacher,
    hidden: tuple[int, ...],
    states: np.ndarray,
    steps: int = 3000,
    seed: int = 0,
    rollout=None,
    dagger_rounds: int = 0,
):
    """A student Actor of ``hidden`` sizes (the teacher's contract) regressed on the teacher's
    output (V) over states (SI, [N, n_obs]); Adam lr 3e-3, batches of 256, seeded; then
    ``dagger_rounds`` DAgger rounds on ``rollout(student)`` (SI states the student visits),
    aggregated. Returns (student, RMS error in V over all states it was fitted on). Runs on
    one thread (small batches: more threads only contend)."""
    import torch

    if dagger_rounds and rollout is None:
        raise ParameterError("distil: DAgger rounds need a rollout")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        student, rms = _fit(teacher, hidden, states, steps, seed, None)
        data = np.asarray(states, dtype=np.float64)
        for r in range(dagger_rounds):
            torch.set_num_threads(threads)
            visited = np.asarray(rollout(student), dtype=np.float64)
            torch.set_num_threads(1)
            data = np.concatenate([data, visited])
            student, rms = _fit(teacher, hidden, data, steps, seed + 1 + r, student)
        return student, rms
    finally:
        torch.set_num_threads(threads)


def _fit(teacher, hidden, states, steps, seed, init):
    import copy

    import torch

    from pirlhfi.train.networks import Actor

    torch.manual_seed(seed)
    student = Actor(teacher.contract.with_hidden(hidden)) if init is None else copy.deepcopy(init)
    student.train()
    x = torch.from_numpy(np.asarray(states, dtype=np.float32))
    with torch.no_grad():
        y = teacher(x)
    scale = float(teacher.dv_max)
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(student.parameters(), lr=3e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    for _ in range(steps):
        idx = torch.randint(0, len(x), (min(256, len(x)),), generator=gen)
        loss = torch.mean(((student(x[idx]) - y[idx]) / scale) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    student.eval()
    with torch.no_grad():
        rms = float(torch.sqrt(torch.mean((student(x) - y) ** 2)))
    return student, rms


def actor_cycles(
    actor, in_lsb, states: np.ndarray, build_dir: Path, n_timed: int = 128, opts=None
) -> dict:
    """Worst-case cycles per band of the actor quantized with opts (default: the export's),
    calibrated on states,
    as ``VARIANT`` in the emulator over n_timed inputs (int16 box corners first, then random),
    checked bit-exact against the integer reference (sim/fw_ref/mlp.py)."""
    from pirlhfi.export import random_actor
    from pirlhfi.export.quantize import QuantOptions, quantize
    from pirlhfi.sim.fw_ref import mlp
    from pirlhfi.verify import pil_actor
    from pirlhfi.verify.pil import PilError

    q = quantize(actor, np.asarray(in_lsb, dtype=np.float64), states, None, opts or QuantOptions())
    with tempfile.TemporaryDirectory(prefix="pirlhfi-sizing-") as tmp:
        src = random_actor.generated_sources(q, Path(tmp))
        inputs = pil_actor.actor_inputs(src.sizes[0], max(n_timed, 2 ** (src.sizes[0] + 1)), 0)
        outs, res = pil_actor.measure_actor(src, VARIANT, inputs, n_timed, 0, build_dir)
    bad = int(np.count_nonzero(np.any(outs != mlp.step_batch(q.model, inputs), axis=1)))
    if bad:
        raise PilError(f"actor {src.sizes}: {bad} ARM outputs differ from the integer reference")
    return res["cycles"]


def size(
    teacher,
    states: np.ndarray,
    budget_us: float,
    clock_mhz: float,
    candidates: tuple[int, ...] = CANDIDATES,
    steps: int = 3000,
    seed: int = 0,
    build_dir: Path = Path("build/pil"),
    n_timed: int = 128,
    in_lsb=None,
    opts=None,
    progress: bool = False,
    rollout=None,
    dagger_rounds: int = 0,
) -> tuple[dict, list[dict]]:
    """Measure the teacher; when it fits the budget, returns ({}, [its row]): nothing to
    distil. Else distil (``distil``, with DAgger when rollout is given) and measure every
    candidate; returns (students by hidden tuple, table rows ``{"hidden", "cycles", "us",
    "fits", "rms_error_V", "teacher"}``, smallest first, the teacher last). NoFitError when no
    candidate fits the budget."""
    from tqdm import tqdm

    from pirlhfi.export.export_run import default_in_lsb

    if not (budget_us > 0 and clock_mhz > 0):
        raise ParameterError("--budget-us and --clock-mhz must be > 0")
    if not candidates or any(int(h) < 1 for h in candidates):
        raise ParameterError(f"candidate widths must be >= 1, got {list(candidates)}")
    lsb = default_in_lsb(teacher) if in_lsb is None else in_lsb
    budget = budget_us * clock_mhz

    def row(hidden, rms, is_teacher, cyc) -> dict:
        return {"hidden": list(hidden), "rms_error_V": rms, "teacher": is_teacher, "cycles": cyc,
                "us": cyc[BAND] / clock_mhz, "fits": cyc[BAND] <= budget}  # fmt: skip

    own = row(
        teacher.hidden, 0.0, True, actor_cycles(teacher, lsb, states, build_dir, n_timed, opts)
    )
    if own["fits"]:
        return {}, [own]
    rows, students = [], {}
    for h in tqdm(sorted(set(candidates)), desc="sizing", unit="actor", disable=not progress):
        student, rms = distil(teacher, (h, h), states, steps, seed, rollout, dagger_rounds)
        students[(h, h)] = student
        cyc = actor_cycles(student, lsb, states, build_dir, n_timed, opts)
        rows.append(row((h, h), rms, False, cyc))
    rows.append(own)
    if not any(r["fits"] for r in rows[:-1]):
        small = rows[0]
        raise NoFitError(
            f"no candidate fits {budget_us:g} µs = {budget:,.0f} cycles at {clock_mhz:g} MHz: "
            f"the smallest, {small['hidden']}, takes {small['cycles'][BAND]:,} cycles "
            f"({small['us']:.1f} µs, {BAND} band)",
            hint="raise --budget-us or --clock-mhz",
        )
    return students, rows


def add_costs(rows, teacher, students, states, pars, ctrl, in_lsb=None, opts=None) -> None:
    """Mean cost J (``mean_cost_J``) into the teacher's row and every fitting candidate's: each
    run as deployed, its integer actor (quantized on ``states`` as the export quantizes it)
    inside the golden controller tuned by ``ctrl`` with the actor's contract, on the full
    suite's nominal scenarios (validation.suite_set) of plant ``pars``, noise seeds COST_SEEDS;
    ``cost_seeds_J``: per seed."""
    from pirlhfi.export.export_run import default_in_lsb
    from pirlhfi.export.quantize import QuantOptions, quantize
    from pirlhfi.train import actor_io, baselines
    from pirlhfi.train.evaluate import evaluate
    from pirlhfi.train.validation import suite_set

    policies, measured = [], []
    for r in rows:
        if not (r["fits"] or r["teacher"]):
            continue
        actor = teacher if r["teacher"] else students[tuple(r["hidden"])]
        lsb = default_in_lsb(actor) if in_lsb is None else np.asarray(in_lsb, dtype=np.float64)
        q = quantize(actor, lsb, states, None, opts or QuantOptions())
        ia = actor_io.IntegerActor(q.model, q.opts.out_lsb, actor.contract)
        name = "-".join(map(str, r["hidden"])) + (" teacher" if r["teacher"] else "")
        policies.append(baselines.embedded_policy(ia, ctrl, Path(name)))
        measured.append(r)
    results = evaluate(policies, suite_set(pars, ctrl), pars, list(COST_SEEDS), progress=False)
    for k, r in enumerate(measured):
        per_seed = [
            float(np.mean([row["mean_cost_J"] for row in res.rows]))
            for res in results[k * len(COST_SEEDS) : (k + 1) * len(COST_SEEDS)]
        ]
        r["cost_seeds_J"] = per_seed
        r["mean_cost_J"] = float(np.mean(per_seed))


def choose(rows: list[dict], tol: float = TOL) -> dict:
    """The row to export: the teacher's when it fits (``"as_trained": True``); else, with
    costs, the smallest fitting candidate whose mean_cost_J is at most (1 + tol) × the
    teacher's (NoFitError naming the best one when none is); without costs, the largest
    fitting candidate. Marks it ``"chosen": True`` and returns it."""
    fitting = [r for r in rows if r["fits"] and not r["teacher"]]
    teacher = rows[-1]
    if teacher["fits"]:
        best = teacher
        best["as_trained"] = True
        best["chosen_by"] = "fit: the trained actor fits the budget, exported as trained"
    elif "mean_cost_J" not in teacher:
        best = max(fitting, key=lambda r: r["hidden"][0])
        best["chosen_by"] = "cycles (no plant to evaluate on)"
    else:
        limit = (1.0 + tol) * teacher["mean_cost_J"]
        good = [r for r in fitting if r["mean_cost_J"] <= limit]
        if not good:
            near = min(fitting, key=lambda r: r["mean_cost_J"])
            raise NoFitError(
                f"no candidate within the budget costs at most {1 + tol:g} × its teacher's J "
                f"({teacher['mean_cost_J']:.4g}): the best, {near['hidden']}, costs "
                f"{near['mean_cost_J']:.4g}\n" + markdown_table(rows),
                hint="raise --budget-us, or --tol",
            )
        best = min(good, key=lambda r: r["hidden"][0])
        best["chosen_by"] = f"cost: the smallest fitting with J <= {1 + tol:g} x the teacher's"
    best["chosen"] = True
    return best


def chosen_and_teacher(rows: list[dict]) -> tuple[dict, dict]:
    """The chosen row and the teacher's row of a sizing table (``choose`` marked the first; the
    teacher's row is the trained actor's, the chosen one when it fit)."""
    chosen = next(r for r in rows if r.get("chosen"))
    return chosen, next(r for r in rows if r["teacher"])


def markdown_table(rows: list[dict]) -> str:
    """The candidates' rows as a Markdown table."""
    lines = [
        "| hidden | cycles central (low-high) | µs | distil RMS error V | mean cost J | fits |",
        "|---|---|---|---|---|---|",
    ]
    alone = len(rows) == 1  # the trained actor fits: no students
    for r in rows:
        c = r["cycles"]
        role = " (trained)" if alone else " (teacher)"
        name = "-".join(map(str, r["hidden"])) + (role if r["teacher"] else "")
        name += " **chosen**" if r.get("chosen") else ""
        cost = f"{r['mean_cost_J']:.4f}" if "mean_cost_J" in r else "-"
        lines.append(
            f"| {name} | {c['central']:,} ({c['low']:,}-{c['high']:,}) | {r['us']:.1f} | "
            f"{r['rms_error_V']:.2e} | {cost} | {'yes' if r['fits'] else 'no'} |"
        )
    return "\n".join([*lines, ""])


def markdown(sizing: dict) -> str:
    """The sizing report as Markdown: what was compared, then the table."""
    chosen, _ = chosen_and_teacher(sizing["table"])
    if chosen.get("as_trained"):
        name = "-".join(map(str, chosen["hidden"]))
        return "\n".join([
            f"Actor sizing for {sizing['budget_us']:g} µs at {sizing['clock_mhz']:g} MHz "
            f"({sizing['budget_cycles']:,.0f} cycles), build {sizing['variant']}, "
            f"{sizing['band']} band, worst case over {sizing['timed_inputs']} inputs. The "
            f"trained actor {sizing['teacher']} ({name}) fits the budget: it is exported as "
            f"trained, no students were distilled. Mean cost J: "
            f"{sizing['evaluation'] or 'not evaluated'}.",
            "",
            markdown_table(sizing["table"]),
        ])  # fmt: skip
    lines = [
        f"Actor sizing for {sizing['budget_us']:g} µs at {sizing['clock_mhz']:g} MHz "
        f"({sizing['budget_cycles']:,.0f} cycles), build {sizing['variant']}, "
        f"{sizing['band']} band, worst case over {sizing['timed_inputs']} inputs; students "
        f"distilled from {sizing['teacher']} ({sizing['steps']} Adam steps on "
        f"{sizing['states']} recorded states, {sizing['dagger_rounds']} DAgger rounds, seed "
        f"{sizing['seed']}). Mean cost J: {sizing['evaluation'] or 'not evaluated'}. Chosen by "
        f"{chosen['chosen_by']}.",
        "",
        markdown_table(sizing["table"]),
    ]
    return "\n".join(lines)


def export_sized(
    source: str | Path,
    out: str | Path,
    states: np.ndarray,
    budget_us: float,
    clock_mhz: float,
    pars=None,
    preset: str = "",
    candidates: tuple[int, ...] = CANDIDATES,
    steps: int = 3000,
    seed: int = 0,
    build_dir: Path = Path("build/pil"),
    n_timed: int = 128,
    progress: bool = False,
    ctrl=None,
    rollout=None,
    dagger_rounds: int = 0,
    tol: float = TOL,
    **export_kw,
) -> dict:
    """Size (``size``), choose (``add_costs`` on plant ``pars``, named ``preset``, with the
    controller tuning ``ctrl`` (default CtrlPars()), then ``choose``), export the chosen student,
    or the trained actor itself when it fits, to ``out`` (export_run.export, calibrated on
    states), add the ``sizing`` section to manifest.json and write sizing.md; returns the
    manifest."""
    from pirlhfi.export.export_run import export
    from pirlhfi.sim.atomic import write_text_atomic
    from pirlhfi.sim.ctrl_pars import CtrlPars
    from pirlhfi.sim.provenance import write_result_json
    from pirlhfi.train.actor_io import load_actor, save_actor

    if not (tol >= 0 and np.isfinite(tol)):
        raise ParameterError(f"--tol must be a finite number >= 0, got {tol}")
    teacher, teacher_sha = load_actor(source)
    students, rows = size(
        teacher, states, budget_us, clock_mhz, candidates, steps, seed, build_dir, n_timed,
        export_kw.get("in_lsb"), export_kw.get("opts"), progress, rollout, dagger_rounds,
    )  # fmt: skip
    if pars is not None:
        add_costs(rows, teacher, students, states, pars, ctrl or CtrlPars(),
                  export_kw.get("in_lsb"), export_kw.get("opts"))  # fmt: skip
    row = choose(rows, tol)
    chosen = teacher if row["teacher"] else students[tuple(row["hidden"])]
    teacher.contract.require_same(chosen.contract, "the chosen student", ignore_hidden=True)
    with tempfile.TemporaryDirectory(prefix="pirlhfi-sizing-") as tmp:
        tmp = Path(tmp)
        run = Path(source)
        if not row["teacher"]:
            run = tmp / ("distilled_" + "x".join(map(str, chosen.hidden)))  # manifest source.file
            save_actor(chosen, run)
        calib = tmp / "states.npy"
        np.save(calib, np.asarray(states, dtype=np.float64), allow_pickle=False)
        man = export(run, out, calib=calib, seed=seed, progress=progress, **export_kw)
    man["sizing"] = {
        "teacher": str(source),
        "teacher_sha256": teacher_sha,
        "budget_us": budget_us,
        "clock_mhz": clock_mhz,
        "budget_cycles": budget_us * clock_mhz,
        "band": BAND,
        "variant": VARIANT,
        "timed_inputs": n_timed,
        "steps": steps,
        "dagger_rounds": dagger_rounds,
        "seed": seed,
        "states": len(states),
        "tol": tol,
        "chosen_hidden": list(chosen.hidden),
        "evaluation": None
        if pars is None
        else f"the integer actors in the closed loop, full suite (nominal scenarios), plant "
        f"{preset}, noise seeds {list(COST_SEEDS)}",
        "table": rows,
    }
    out = Path(out)
    man = write_result_json(
        out / "manifest.json", man, "export", sort_keys=True, with_command=False
    )
    write_text_atomic(out / "sizing.md", markdown(man["sizing"]))
    return man
