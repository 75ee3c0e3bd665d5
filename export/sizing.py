"""Budget-driven actor sizing: distil a trained actor into smaller ones, keep the largest that fits.

Each candidate (two hidden layers of the same width, ``CANDIDATES``) is a student Actor with the
teacher's input normalization and dv_max, fitted by supervised regression (Adam, seeded, MSE in
V) to the teacher's ΔV_h output on recorded states. Its quantized C (the export path:
export/quantize.py, export/codegen.py) is cross-built as ``VARIANT`` and run in the emulator
(verify/pil_actor.py ``measure_actor``): the worst case over the timed inputs, central band,
is its cost. The largest candidate whose cycles fit ``budget_us * clock_mhz`` is exported; the
table (hidden sizes, cycles, µs, distillation RMS error, optional quick-evaluation mean cost J,
the teacher included) goes into the manifest's ``sizing`` section and ``sizing.md``.

When no candidate fits, ``NoFitError`` (exit code 1) names the smallest candidate's cycles.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from pirlhfi.sim.errors import ParameterError, PirlhfiError

CANDIDATES = (8, 16, 24, 32, 48)  # hidden width per layer, 2 layers
VARIANT = "dsp-O3-unroll"  # the fastest exact build of the latency bench
BAND = "central"


class NoFitError(PirlhfiError):
    """No candidate actor fits the latency budget (exit code 1: the budget check failed)."""

    exit_code = 1


def distil(teacher, hidden: tuple[int, ...], states: np.ndarray, steps: int = 3000, seed: int = 0):
    """A student Actor of ``hidden`` sizes regressed on the teacher's ΔV_h (V) over states (SI,
    [N, n_obs]); Adam lr 3e-3, batches of 256, seeded. Returns (student, RMS error in V over
    states). Runs on one thread (small batches: more threads only contend)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _fit(teacher, hidden, states, steps, seed)
    finally:
        torch.set_num_threads(threads)


def _fit(teacher, hidden, states, steps, seed):
    import torch

    from pirlhfi.train.networks import Actor

    torch.manual_seed(seed)
    student = Actor(teacher.obs_mean, teacher.obs_scale, float(teacher.dv_max), hidden)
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
) -> tuple[dict, list[dict]]:
    """Distil and measure every candidate and the teacher; returns (students by hidden tuple,
    table rows ``{"hidden", "cycles", "us", "fits", "rms_error_V", "teacher"}``, smallest first,
    the teacher last; the largest fitting student's row has ``"chosen": True``). NoFitError when
    none fits."""
    from tqdm import tqdm

    from pirlhfi.export.export_run import default_in_lsb

    if not (budget_us > 0 and clock_mhz > 0):
        raise ParameterError("--budget-us and --clock-mhz must be > 0")
    if not candidates or any(int(h) < 1 for h in candidates):
        raise ParameterError(f"candidate widths must be >= 1, got {list(candidates)}")
    lsb = default_in_lsb(teacher) if in_lsb is None else in_lsb
    budget = budget_us * clock_mhz
    rows, students = [], {}
    for h in tqdm(sorted(set(candidates)), desc="sizing", unit="actor", disable=not progress):
        student, rms = distil(teacher, (h, h), states, steps, seed)
        cyc = actor_cycles(student, lsb, states, build_dir, n_timed, opts)
        students[(h, h)] = student
        rows.append({"hidden": [h, h], "rms_error_V": rms, "teacher": False, "cycles": cyc})
    rows.append(
        {
            "hidden": list(teacher.hidden),
            "rms_error_V": 0.0,
            "teacher": True,
            "cycles": actor_cycles(teacher, lsb, states, build_dir, n_timed, opts),
        }
    )
    for r in rows:
        r["us"] = r["cycles"][BAND] / clock_mhz
        r["fits"] = r["cycles"][BAND] <= budget
    fitting = [r for r in rows[:-1] if r["fits"]]
    if not fitting:
        small = rows[0]
        raise NoFitError(
            f"no candidate fits {budget_us:g} µs = {budget:,.0f} cycles at {clock_mhz:g} MHz: "
            f"the smallest, {small['hidden']}, takes {small['cycles'][BAND]:,} cycles "
            f"({small['us']:.1f} µs, {BAND} band)",
            hint="raise --budget-us or --clock-mhz",
        )
    best = max(fitting, key=lambda r: r["hidden"][0])
    best["chosen"] = True
    return students, rows


def add_costs(
    rows: list[dict], teacher_dir: Path, students: dict, pars, preset: str, tmp: Path
) -> None:
    """Quick evaluation suite (seed 0) of every row's actor on plant ``pars`` (named ``preset``
    in the report): ``mean_cost_J`` into each row."""
    from pirlhfi.train import baselines
    from pirlhfi.train.actor_io import save_actor
    from pirlhfi.train.suite import run_suite

    policies = []
    for r in rows:
        if r["teacher"]:
            policies.append(baselines.make_policy(f"actor:{teacher_dir}"))
        else:
            d = tmp / f"student_{r['hidden'][0]}x{r['hidden'][1]}"
            save_actor(students[tuple(r["hidden"])], d)
            policies.append(baselines.make_policy(f"actor:{d}"))
    raw = run_suite(
        policies, pars, quick=True, seeds=[0], out=tmp / "eval", meta={"preset": preset}
    )
    costs = [v["mean_cost_J"][0] for v in raw["summary"].values()]
    for r, j in zip(rows, costs, strict=True):
        r["mean_cost_J"] = float(j)


def markdown(sizing: dict) -> str:
    """The sizing table as Markdown."""
    lines = [
        f"Actor sizing for {sizing['budget_us']:g} µs at {sizing['clock_mhz']:g} MHz "
        f"({sizing['budget_cycles']:,.0f} cycles), build {sizing['variant']}, "
        f"{sizing['band']} band, worst case over {sizing['timed_inputs']} inputs; students "
        f"distilled from {sizing['teacher']} ({sizing['steps']} Adam steps on "
        f"{sizing['states']} recorded states, seed {sizing['seed']}).",
        "",
        "| hidden | cycles central (low-high) | µs | distil RMS error V | mean cost J | fits |",
        "|---|---|---|---|---|---|",
    ]
    for r in sizing["table"]:
        c = r["cycles"]
        name = "-".join(map(str, r["hidden"])) + (" (teacher)" if r["teacher"] else "")
        name += " **chosen**" if r.get("chosen") else ""
        cost = f"{r['mean_cost_J']:.4f}" if "mean_cost_J" in r else "-"
        lines.append(
            f"| {name} | {c['central']:,} ({c['low']:,}-{c['high']:,}) | {r['us']:.1f} | "
            f"{r['rms_error_V']:.2e} | {cost} | {'yes' if r['fits'] else 'no'} |"
        )
    return "\n".join([*lines, ""])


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
    **export_kw,
) -> dict:
    """Size (``size``), export the chosen student to ``out`` (export_run.export, calibrated on
    states), add the ``sizing`` section to manifest.json and write sizing.md; returns the
    manifest. ``pars`` (SimPars, plant preset name ``preset``): also run the quick evaluation
    suite for mean cost J."""
    from pirlhfi.export.export_run import export
    from pirlhfi.sim.atomic import write_text_atomic
    from pirlhfi.sim.provenance import write_result_json
    from pirlhfi.train.actor_io import load_actor, save_actor

    teacher, teacher_sha = load_actor(source)
    students, rows = size(
        teacher, states, budget_us, clock_mhz, candidates, steps, seed, build_dir, n_timed,
        export_kw.get("in_lsb"), export_kw.get("opts"), progress,
    )  # fmt: skip
    chosen = next(students[tuple(r["hidden"])] for r in rows if r.get("chosen"))
    with tempfile.TemporaryDirectory(prefix="pirlhfi-sizing-") as tmp:
        tmp = Path(tmp)
        if pars is not None:
            add_costs(rows, Path(source), students, pars, preset, tmp)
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
        "seed": seed,
        "states": len(states),
        "chosen_hidden": list(chosen.hidden),
        "evaluation": None if pars is None else f"quick suite, seed 0, plant {preset}",
        "table": rows,
    }
    out = Path(out)
    man = write_result_json(
        out / "manifest.json", man, "export", sort_keys=True, with_command=False
    )
    write_text_atomic(out / "sizing.md", markdown(man["sizing"]))
    return man
