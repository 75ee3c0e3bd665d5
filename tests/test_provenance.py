"""The provenance record (pirlhfi.sim.provenance): what it holds, a source hash of the working
tree's content (the same from a git listing and from a plain folder, blind to caches, changed by
any byte), a non-git checkout, the command made relative."""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

import pytest

from pirlhfi.sim import provenance
from pirlhfi.sim.errors import ParameterError

REPO = Path(__file__).resolve().parents[1]


def test_the_record_names_the_code_the_machine_and_the_command() -> None:
    provenance.set_command(["pirlhfi", "sil", "--out", str(REPO / "runs" / "x")])
    try:
        rec = provenance.stamp("firmware")
    finally:
        provenance.set_command(None)
    assert rec["depends"] == list(provenance.DEPENDS["firmware"])
    assert rec["command"] == ["pirlhfi", "sil", "--out", "runs/x"]  # relative to the checkout
    git = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True)
    if git.returncode == 0:
        assert rec["commit"] == git.stdout.decode().strip()
        assert isinstance(rec["dirty"], bool) and isinstance(rec["sources_dirty"], bool)
    root = provenance.checkout_root()
    for f in rec["depends"]:
        assert rec["sources"]["folders"][f] == provenance.source_hash((f,), root)
    assert rec["sources"]["sha256"] == provenance.source_hash(rec["depends"], root)
    assert rec["packages"]["numpy"] == __import__("numpy").__version__
    assert set(rec["tools"]) == set(provenance.TOOLS)
    assert set(rec["cpu"]["flags"]) <= set(provenance.CPU_FLAGS) and rec["cpu"]["machine"]
    json.dumps(rec, allow_nan=False)  # JSON as it is
    assert provenance.stamp("training")["tools"] is None
    assert provenance.stamp("export", with_command=False)["command"] is None
    with pytest.raises(ParameterError, match="unknown provenance kind"):
        provenance.stamp("nope")


def _fake_package(tmp_path: Path, monkeypatch) -> Path:
    """A checkout at tmp_path whose "sim" folder holds two files; folder_path points at it."""
    sim = tmp_path / "sim"
    (sim / "sub").mkdir(parents=True)
    (sim / "a.py").write_bytes(b"x = 1\n")
    (sim / "sub" / "b.c").write_bytes(b"int b;\n")
    real = provenance.folder_path
    monkeypatch.setattr(
        provenance, "folder_path", lambda f: tmp_path / f if f == "sim" else real(f)
    )
    return sim


def test_the_source_hash_is_the_content_of_the_files(tmp_path, monkeypatch) -> None:
    sim = _fake_package(tmp_path, monkeypatch)
    before = provenance.source_hash(("sim",))
    # independent reimplementation of the documented rule: sorted paths, NUL, sha256, newline
    h = hashlib.sha256()
    for rel in ("sim/a.py", "sim/sub/b.c"):
        h.update(
            rel.encode()
            + b"\0"
            + hashlib.sha256((tmp_path / rel).read_bytes()).hexdigest().encode()
            + b"\n"
        )
    assert before == h.hexdigest()
    (sim / "__pycache__").mkdir()
    (sim / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"\0\1")
    (sim / "sub" / "c.pyc").write_bytes(b"\0")
    assert provenance.source_hash(("sim",)) == before
    (sim / "sub" / "b.c").write_bytes(b"int b; \n")
    assert provenance.source_hash(("sim",)) != before


def test_a_git_checkout_hashes_its_tracked_files_like_a_plain_copy(tmp_path, monkeypatch) -> None:
    """A clean clone (git listing) and the same files without git give the same hash; an
    untracked file is not a source."""
    if subprocess.run(["git", "--version"], capture_output=True).returncode != 0:
        pytest.skip("git is not installed")
    sim = _fake_package(tmp_path, monkeypatch)
    plain = provenance.source_hash(("sim",), None)
    git = ["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t"]
    for args in (["init", "-q"], ["add", "sim"], ["commit", "-qm", "x"]):
        subprocess.run([*git, *args], check=True, capture_output=True)
    (sim / "untracked.py").write_bytes(b"y = 2\n")
    assert provenance.source_hash(("sim",), tmp_path) == plain
    assert provenance.source_hash(("sim",), None) != plain  # no git: every file counts


def test_a_checkout_without_git_is_stamped_with_a_null_commit(monkeypatch) -> None:
    monkeypatch.setattr(provenance.shutil, "which", lambda name: None)
    assert provenance.checkout_root() is None
    rec = provenance.stamp("sim")
    assert rec["commit"] is None and rec["dirty"] is None and rec["sources_dirty"] is None
    assert rec["sources"]["sha256"] == provenance.source_hash(("sim",), None)


def test_write_result_json_adds_the_record_and_refuses_a_non_object(tmp_path) -> None:
    out = provenance.write_result_json(tmp_path / "r.json", {"j": 3.25}, "training")
    on_disk = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))
    assert on_disk == out and on_disk["j"] == 3.25 and on_disk["provenance"]["kind"] == "training"
    with pytest.raises(ParameterError, match="JSON object"):
        provenance.write_result_json(tmp_path / "l.json", [1], "training")


def test_an_installed_layout_keeps_each_layer_out_of_the_others_hash(tmp_path, monkeypatch):
    """A wheel nests sim/ inside pirlhfi/: the pirlhfi folder's hash does not cover it."""
    pkg = tmp_path / "site" / "pirlhfi"
    (pkg / "sim").mkdir(parents=True)
    (pkg / "cli.py").write_bytes(b"main = 1\n")
    (pkg / "sim" / "plant.py").write_bytes(b"x = 1\n")
    where = {"pirlhfi": pkg, "sim": pkg / "sim"}
    real = provenance.folder_path
    monkeypatch.setattr(provenance, "folder_path", lambda f: where.get(f) or real(f))
    assert [r for r, _ in provenance.source_files("pirlhfi")] == ["pirlhfi/cli.py"]
    assert [r for r, _ in provenance.source_files("sim")] == ["sim/plant.py"]
    before = provenance.source_hash(("pirlhfi",))
    (pkg / "sim" / "plant.py").write_bytes(b"x = 2\n")
    assert provenance.source_hash(("pirlhfi",)) == before
