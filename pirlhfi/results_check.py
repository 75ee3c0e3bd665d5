"""Committed results against the code that would make them now (``pirlhfi results check``).

A result file is fresh when the source hash its provenance records (``pirlhfi.sim.provenance``)
equals the hash of the same source folders in the tree now; stale when it differs; unstamped
when it has no provenance. A JSON carries its own provenance; every other result file (Markdown,
CSV, a figure, a model file) is judged by the JSON files beside it in the same folder: fresh if
they are all stamped and fresh, stale if one is stale, unstamped if none is stamped. Not results
(never judged): ``README.md``, TOML files (specs and configurations: inputs), Python scripts,
dot-files, and the list itself.

The list (``LIST_NAME`` in the checked folder, TOML): every committed result that is stale or
unstamped, once, by an entry ``[[stale]]`` with ``path`` (a file or a folder, relative to the
checked folder; a folder covers everything under it), ``reason`` (why it is not fresh, or what
it is) and ``command`` (what remakes it). The check:

- passes on a fresh file, and on a stale or unstamped one that an entry covers;
- fails on a stale or unstamped file no entry covers, naming it, what is wrong and the command
  that remakes it (its provenance's ``command``, else the first command in the README.md of its
  folder or the nearest one above);
- fails on an entry whose path does not exist, and on an entry that covers no stale or
  unstamped file any more (remade results: remove the entry, so the list says what is true);
- raises ParameterError (exit 2) for a corrupt JSON, a provenance record that is not one, a
  corrupt list, a missing folder: each naming the file and what is wrong.
"""

from __future__ import annotations

import json
import re
import shlex
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from pirlhfi.sim import provenance
from pirlhfi.sim.errors import ParameterError

LIST_NAME = "stale.toml"
NOT_RESULTS_NAMES = frozenset({"README.md", LIST_NAME})
NOT_RESULTS_SUFFIXES = frozenset({".toml", ".py"})
ENTRY_KEYS = frozenset({"path", "reason", "command"})


@dataclass(frozen=True)
class Entry:
    """One entry of the list: a path (relative to the checked folder), why, what remakes it."""

    path: str
    reason: str
    command: str

    def covers(self, rel: str) -> bool:
        """Whether this entry covers the result at relative path ``rel``."""
        p = self.path.rstrip("/")
        return rel == p or rel.startswith(p + "/") or p in ("", ".")


@dataclass
class FileStatus:
    """A result file's state: ``fresh``, ``stale`` or ``unstamped``, why, the command."""

    rel: str
    state: str
    why: str = ""
    command: str | None = None


@dataclass
class Report:
    """What ``check`` found: every result's status, the list, and the failures."""

    files: list[FileStatus] = field(default_factory=list)
    entries: list[Entry] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when nothing fails."""
        return not self.failures


def load_list(path: Path) -> list[Entry]:
    """The entries of the list at ``path`` (none when it does not exist); ParameterError naming
    the file and the entry for bad TOML, unknown or missing keys, empty or duplicate paths."""
    if not path.exists():
        return []
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ParameterError(f"{path}: not valid TOML: {e}") from None
    extra = set(data) - {"stale"}
    if extra:
        raise ParameterError(f"{path}: unknown top-level keys {sorted(extra)} (only [[stale]])")
    rows = data.get("stale", [])
    if not isinstance(rows, list):
        raise ParameterError(f"{path}: 'stale' must be an array of tables ([[stale]])")
    out, seen = [], set()
    for k, row in enumerate(rows):
        where = f"{path}: entry {k + 1}"
        if not isinstance(row, dict):
            raise ParameterError(f"{where}: must be a table with {sorted(ENTRY_KEYS)}")
        if set(row) != ENTRY_KEYS:
            missing, unknown = ENTRY_KEYS - set(row), set(row) - ENTRY_KEYS
            raise ParameterError(
                f"{where}: missing keys {sorted(missing)}, unknown keys {sorted(unknown)}"
            )
        bad = [k for k in sorted(ENTRY_KEYS) if not isinstance(row[k], str) or not row[k].strip()]
        if bad:
            raise ParameterError(f"{where}: {bad} must be non-empty strings")
        if row["path"] in seen:
            raise ParameterError(f"{where}: path {row['path']!r} is listed twice")
        seen.add(row["path"])
        out.append(Entry(row["path"], row["reason"].strip(), row["command"].strip()))
    return out


def _is_result(rel: str) -> bool:
    parts = rel.split("/")
    if any(p.startswith(".") or p == "__pycache__" for p in parts):
        return False
    return parts[-1] not in NOT_RESULTS_NAMES and Path(rel).suffix not in NOT_RESULTS_SUFFIXES


def readme_command(folder: Path, top: Path) -> str | None:
    """The first command in the README.md of ``folder`` or of the nearest folder above it (up
    to ``top``): the first line of a fenced code block, else the first inline `pirlhfi …`."""
    for d in [folder, *folder.parents]:
        readme = d / "README.md"
        if readme.is_file():
            text = readme.read_text(encoding="utf-8")
            block = re.search(r"```[^\n]*\n(.*?)```", text, re.S)
            if block:
                lines = [ln.strip() for ln in block.group(1).splitlines()]
                lines = [ln for ln in lines if ln and not ln.startswith("#")]
                if lines:
                    return lines[0]
            inline = re.search(r"`((?:\.venv/bin/)?pirlhfi [^`]+)`", text)
            if inline:
                return inline.group(1)
        if d == top or top not in d.parents:
            break
    return None


def _provenance_status(rel: str, rec, hashes: dict) -> FileStatus:
    """The status of a JSON result whose ``"provenance"`` is ``rec``."""
    if not isinstance(rec, dict):
        raise ParameterError(f"{rel}: 'provenance' is not a record (a JSON object)")
    depends, src = rec.get("depends"), rec.get("sources")
    if (
        not isinstance(depends, list)
        or not depends
        or not all(isinstance(d, str) and d in provenance.FOLDERS for d in depends)
    ):
        raise ParameterError(
            f"{rel}: provenance 'depends' must list source folders of {sorted(provenance.FOLDERS)}"
        )
    if not isinstance(src, dict) or not isinstance(src.get("sha256"), str):
        raise ParameterError(f"{rel}: provenance has no 'sources.sha256' source hash")
    cmd = rec.get("command")
    command = shlex.join(cmd) if isinstance(cmd, list) and cmd else None
    key = tuple(depends)
    if key not in hashes:
        hashes[key] = provenance.sources(key, provenance.checkout_root())
    now = hashes[key]
    if now["sha256"] == src["sha256"]:
        return FileStatus(rel, "fresh", command=command)
    old = src.get("folders") if isinstance(src.get("folders"), dict) else {}
    changed = [d for d in depends if old.get(d) != now["folders"][d]]
    commit = rec.get("commit") or "no commit recorded"
    why = f"its sources changed since it was made ({commit}): {', '.join(changed) or 'sources'}"
    return FileStatus(rel, "stale", why, command)


def statuses(top: Path) -> list[FileStatus]:
    """The status of every result file under ``top`` (sorted by relative path)."""
    hashes: dict = {}
    by_folder: dict[str, list[FileStatus]] = {}
    others: list[str] = []
    for p in sorted(top.rglob("*")):
        rel = p.relative_to(top).as_posix()
        if not p.is_file() or not _is_result(rel):
            continue
        if p.suffix != ".json":
            others.append(rel)
            continue
        try:
            obj = json.loads(p.read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError) as e:
            raise ParameterError(f"{top / rel}: not valid JSON: {e}") from None
        if isinstance(obj, dict) and "provenance" in obj:
            st = _provenance_status(rel, obj["provenance"], hashes)
        else:
            st = FileStatus(rel, "unstamped", "it has no provenance record")
        by_folder.setdefault(str(Path(rel).parent), []).append(st)
    out = [s for group in by_folder.values() for s in group]
    for rel in others:
        beside = [s for s in by_folder.get(str(Path(rel).parent), []) if s.state != "unstamped"]
        if not beside:
            out.append(FileStatus(rel, "unstamped", "no stamped JSON beside it"))
        elif any(s.state == "stale" for s in beside):
            stale = next(s for s in beside if s.state == "stale")
            why = f"the JSON beside it, {stale.rel}, is stale"
            out.append(FileStatus(rel, "stale", why, stale.command))
        else:
            out.append(FileStatus(rel, "fresh", command=beside[0].command))
    return sorted(out, key=lambda s: s.rel)


def check(top: str | Path) -> Report:
    """Check every result under ``top`` against the tree and the list ``top/LIST_NAME`` (the
    module docstring says when it fails)."""
    top = Path(top)
    if not top.is_dir():
        what = "is not a folder" if top.exists() else "does not exist"
        raise ParameterError(f"results folder {top} {what}")
    rep = Report(entries=load_list(top / LIST_NAME))
    rep.files = statuses(top)
    for e in rep.entries:
        if not (top / e.path).exists():
            rep.failures.append(f"{LIST_NAME}: listed path {e.path} does not exist")
    for s in rep.files:
        if s.state == "fresh" or any(e.covers(s.rel) for e in rep.entries):
            continue
        cmd = s.command or readme_command((top / s.rel).parent, top) or "(no command found)"
        rep.failures.append(
            f"{top / s.rel}: {s.state}: {s.why}; remake it with: {cmd} "
            f"(or list it in {top / LIST_NAME} with the reason)"
        )
    for e in rep.entries:
        covered = [s for s in rep.files if e.covers(s.rel)]
        if (top / e.path).exists() and all(s.state == "fresh" for s in covered):
            rep.failures.append(
                f"{LIST_NAME}: {e.path} is listed but nothing under it is stale or unstamped "
                "any more: remove the entry"
            )
    return rep


def render(rep: Report, top: Path) -> str:
    """The report as text: the list (each entry, its reason, its command, the files it
    covers), the counts, then every failure."""
    lines = [f"results in {top}: listed as not fresh ({LIST_NAME}):"]
    for e in rep.entries:
        n = sum(e.covers(s.rel) and s.state != "fresh" for s in rep.files)
        files = f"{n} file" + ("" if n == 1 else "s")
        lines += [f"  {e.path} ({files}): {e.reason}", f"    remake: {e.command}"]
    if not rep.entries:
        lines.append("  (none)")
    counts = {k: sum(s.state == k for s in rep.files) for k in ("fresh", "stale", "unstamped")}
    lines.append(", ".join(f"{v} {k}" for k, v in counts.items()) + " result files")
    lines += [f"FAIL {f}" for f in rep.failures]
    lines.append("ok" if rep.ok else f"{len(rep.failures)} failures")
    return "\n".join(lines)
