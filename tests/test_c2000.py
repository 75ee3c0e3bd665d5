"""The C2000 cycle estimate (verify/c2000.py, `pirlhfi bench c2000`): an estimate, so the tests
check its arithmetic against independent recomputations and physical bounds (DMAC's two MACs
per cycle), and the command's files."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from pirlhfi.cli import main
from pirlhfi.sim.errors import ParameterError
from pirlhfi.verify import c2000


def test_an_int32_actor_never_beats_two_macs_per_cycle_and_int64_costs_more() -> None:
    for h in (4, 8, 16, 32, 64, 128):
        a = c2000.actor_cycles((6, h, h, 1), (0, 0, 0))
        assert a["macs"] == 6 * h + h * h + h
        assert a["cycles"] > a["macs"] / 2  # RPT || DMAC: at best 2 MACs per cycle
        wide = c2000.actor_cycles((6, h, h, 1), (1, 1, 1))
        assert wide["cycles"] > a["cycles"]
        assert sum(la["cycles"] for la in a["layers"]) < a["cycles"]  # + clamp, tanh, output
    costs = [c2000.actor_cycles((5, h, h, 1), (0, 0, 1))["cycles"] for h in range(2, 80, 2)]
    assert costs == sorted(costs)  # more hidden units never cost less


def test_the_largest_fitting_size_is_the_one_the_table_says(tmp_path: Path) -> None:
    res = c2000.estimate((8, 16, 24, 32, 40, 48, 56, 64), 6, 150.0, 18.0)
    budget = 18.0 * 150.0
    assert res["budget_cycles"] == int(budget)
    sweep = [a for a in res["actor"] if a["accumulation"] == "layers 1-2 int32"]
    fits = [a["sizes"][1] for a in sweep if a["cycles"] <= budget]
    assert res["largest_fitting_hidden"] == max(fits)
    assert all(a["fits"] == (a["cycles"] <= budget) for a in res["actor"])
    assert all(a["us"] == pytest.approx(a["cycles"] / 150.0, abs=0.01) for a in res["actor"])
    # twice the clock, twice the cycles in the same time: a size at least as large fits
    fast = c2000.estimate((8, 16, 24, 32, 40, 48, 56, 64), 6, 300.0, 18.0)
    assert fast["largest_fitting_hidden"] >= res["largest_fitting_hidden"]


def test_every_block_is_its_operations_times_their_timings() -> None:
    t = c2000.tick_cycles()
    for name, b in t["blocks"].items():
        assert b["cycles"] == sum(c2000.TIMINGS[k][0] * n for k, n in b["ops"].items()), name
    fast = sum(b["cycles"] for b in t["blocks"].values() if b["group"] == "fast")
    slow = sum(b["cycles"] for b in t["blocks"].values() if b["group"] == "slow")
    assert t["paper_fast_tick"] == fast and t["paper_slow_tick"] == fast + slow
    assert t["paper_fast_tick"] < t["drive_fast_tick"] < t["drive_slow_tick"]


def test_the_command_writes_json_and_markdown_beside_the_m4_figures(tmp_path: Path) -> None:
    m4 = {"measurements": {
        "actor": {"sizes": [5, 32, 32, 1], "acc64": [0, 0, 1],
                  "variants": {"dsp-O2": {"cycles": {"central": 2222}}}},
        "tick": {"fast_tick_cycles": 1111, "slow_tick_cycles": 1555,
                 "variants": {"O2": {"cycles": {"central": 1555}}}},
    }}  # fmt: skip
    lat = tmp_path / "lat.json"
    lat.write_text(json.dumps(m4))
    out = tmp_path / "c2000"
    assert main(["bench", "c2000", "--hidden", "16,32", "--m4", str(lat), "--out", str(out)]) == 0
    res = json.loads((out / "c2000_estimate.json").read_text())
    md = (out / "c2000_estimate.md").read_text()
    assert "ESTIMATE" in md and "not a measurement" in res["kind"]
    assert [a["sizes"] for a in res["actor"]][:2] == [[6, 16, 16, 1], [6, 32, 32, 1]]
    (cmp,) = res["actor_vs_m4"]
    assert cmp["m4_cycles"] == 2222 and cmp["sizes"] == [5, 32, 32, 1]
    assert f"| 5-32-32-1 | 0,0,1 | {cmp['cycles']:,} |" in md
    assert res["tick"]["m4_cycles"] == {"paper_fast_tick": 1111, "paper_slow_tick": 1555}
    assert len(res["assumptions"]) == 5 and all(a in md for a in res["assumptions"])


def test_bad_options_are_clear_errors(tmp_path: Path) -> None:
    assert main(["bench", "c2000", "--m4", str(tmp_path / "missing.json")]) == 2
    assert main(["bench", "c2000", "--clock-mhz", "0"]) == 2
    with pytest.raises(ParameterError, match="one flag per layer"):
        c2000.actor_cycles((6, 8, 1), (0,))


def test_every_block_named_after_a_function_names_one_of_the_firmware() -> None:
    from pirlhfi.verify.firmware import firmware_dir

    files = [*(firmware_dir() / "src").glob("*.c"), *(firmware_dir() / "include").glob("*.h")]
    text = "".join(p.read_text(encoding="utf-8") for p in files)
    for name in c2000.BLOCKS:
        for word in re.findall(r"fw_\w+", name):
            assert f" {word}(" in text, f"{name}: no function {word} in firmware_c"
