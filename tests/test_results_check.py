"""`pirlhfi results check` (pirlhfi/results_check.py): passes on the committed docs/results with
its list, fails on a planted stale or unstamped result naming it and its command, on a list
entry that covers nothing stale, and stops with a clear error on corrupt input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from pirlhfi import results_check
from pirlhfi.cli import main
from pirlhfi.sim import provenance
from pirlhfi.sim.errors import ParameterError

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "docs" / "results"
COMMAND = ["pirlhfi", "headroom", "--out", "docs/results/noisy"]


def test_the_committed_results_pass_with_their_list() -> None:
    rep = results_check.check(RESULTS)
    assert rep.ok, "\n".join(rep.failures)
    not_fresh = [s.rel for s in rep.files if s.state != "fresh"]
    assert not_fresh, "today's committed results predate provenance: the list must cover them"
    for rel in not_fresh:
        assert any(e.covers(rel) for e in rep.entries), rel
    assert all(e.reason and e.command for e in rep.entries)


def _folder(tmp_path: Path) -> Path:
    """A copy of a committed results folder (its TOML, and its parent's README that says the
    command), without a list."""
    out = tmp_path / "results" / "noisy"
    shutil.copytree(RESULTS / "headroom" / "noisy", out)
    shutil.copy(RESULTS / "headroom" / "README.md", out.parent / "README.md")
    return out


def _stamp(path: Path, wrong_hash: bool) -> None:
    """Overwrite the folder's JSON with a stamped one (a real stamp of this tree, its hash
    made wrong when asked), as if made by COMMAND."""
    provenance.set_command(COMMAND)
    try:
        rec = provenance.write_result_json(path, {"value": 1.0}, "training")
    finally:
        provenance.set_command(None)
    if wrong_hash:
        rec["provenance"]["sources"]["sha256"] = "0" * 64
        rec["provenance"]["sources"]["folders"]["train"] = "0" * 64
        path.write_text(json.dumps(rec), encoding="utf-8")


def test_a_planted_stale_result_fails_naming_it_and_its_command(tmp_path, capsys) -> None:
    folder = _folder(tmp_path)
    _stamp(folder / "headroom.json", wrong_hash=True)
    rep = results_check.check(folder.parent)
    states = {s.rel: s.state for s in rep.files}
    assert states["noisy/headroom.json"] == "stale"
    assert states["noisy/headroom.md"] == "stale"  # judged by the JSON beside it
    fail = next(f for f in rep.failures if f.startswith(str(folder / "headroom.json")))
    assert "stale" in fail and "train" in fail and " ".join(COMMAND) in fail
    assert main(["results", "check", str(folder.parent)]) == 1
    assert "noisy/headroom.json" in capsys.readouterr().out


def test_a_fresh_result_passes_and_an_unstamped_one_fails(tmp_path) -> None:
    folder = _folder(tmp_path)
    _stamp(folder / "headroom.json", wrong_hash=False)
    rep = results_check.check(folder.parent)
    assert rep.ok, rep.failures
    assert {s.state for s in rep.files} == {"fresh"}
    (folder / "extra.json").write_text('{"no": "provenance"}', encoding="utf-8")
    rep = results_check.check(folder.parent)
    fail = next(f for f in rep.failures if "extra.json" in f)
    # no provenance command: the folder README's command names what remakes it
    readme_cmd = results_check.readme_command(folder, folder.parent)
    assert "unstamped" in fail and readme_cmd and readme_cmd in fail


def test_listed_entries_cover_stale_files_and_must_stay_true(tmp_path) -> None:
    folder = _folder(tmp_path)
    _stamp(folder / "headroom.json", wrong_hash=True)
    listing = folder.parent / results_check.LIST_NAME
    entry = '[[stale]]\npath = "noisy"\nreason = "planted"\ncommand = "pirlhfi headroom"\n'
    listing.write_text(entry, encoding="utf-8")
    assert results_check.check(folder.parent).ok
    _stamp(folder / "headroom.json", wrong_hash=False)  # remade: the entry is now untrue
    rep = results_check.check(folder.parent)
    assert not rep.ok and "remove the entry" in rep.failures[0]
    listing.write_text(entry.replace('"noisy"', '"gone"'), encoding="utf-8")
    assert any("gone does not exist" in f for f in results_check.check(folder.parent).failures)


def test_bad_input_is_a_clear_error(tmp_path) -> None:
    folder = _folder(tmp_path)
    with pytest.raises(ParameterError, match="does not exist"):
        results_check.check(tmp_path / "nowhere")
    (folder / "headroom.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(ParameterError, match=r"headroom\.json: not valid JSON"):
        results_check.check(folder.parent)
    (folder / "headroom.json").write_text('{"provenance": {"depends": ["x"]}}', encoding="utf-8")
    with pytest.raises(ParameterError, match="depends"):
        results_check.check(folder.parent)
    (folder / "headroom.json").unlink()
    listing = folder.parent / results_check.LIST_NAME
    listing.write_text('[[stale]]\npath = "noisy"\n', encoding="utf-8")
    with pytest.raises(ParameterError, match=r"stale\.toml: entry 1: missing keys"):
        results_check.check(folder.parent)
    listing.write_text("[[stale]\n", encoding="utf-8")
    with pytest.raises(ParameterError, match="not valid TOML"):
        results_check.check(folder.parent)
    assert main(["results", "check", str(tmp_path / "nowhere")]) == 2
