"""Which code made a result: the provenance record every result file of the product carries.

``stamp(kind)`` returns a dict that the writers put under the ``"provenance"`` key of the JSON
they write (``write_result_json`` does both, atomically). A Markdown or CSV result has no room
for it: the JSON written beside it, in the same folder, carries it (``pirlhfi results check``
reads it that way). The record holds no time and nothing of the run's randomness: two results
made by the same checkout on the same machine with the same command get the same record, so a
file that is byte-identical for the same model stays byte-identical.

Fields (``SCHEMA`` = 1):

- ``schema``: the record's version.
- ``kind``: the writer's kind (the table below), which says what the result depends on.
- ``commit``: ``git rev-parse HEAD`` of the checkout the package runs from; ``null`` when the
  package is not in a git checkout (an installed wheel, a tarball) or git is missing.
- ``dirty``: the checkout's tracked files differ from ``commit`` (untracked files ignored;
  ``null`` without git); ``sources_dirty``: the same for the ``depends`` folders only.
- ``depends``: the source folders the result depends on (``DEPENDS[kind]``).
- ``sources``: ``{"sha256": hash of all depends folders together, "folders": {folder: hash}}``,
  each hash over the folder's files as ``source_hash`` computes it, from the working tree.
- ``command``: the command that wrote the file (``set_command``'s, else ``sys.argv``), paths
  under the checkout made relative to it.
- ``packages``: versions of the Python packages the results depend on (``PACKAGES``), without
  importing them; ``python``: the interpreter's version.
- ``tools``: for kinds that build C (``TOOL_KINDS``), the first line of ``--version`` of the C
  compilers (``null`` if missing).
- ``cpu``: model name, machine, logical CPU count and the instruction-set flags that change
  numba's and torch's code paths (``CPU_FLAGS``, those present).

What each writer depends on (the one place this is decided):

| kind | depends | writers |
|---|---|---|
| ``sim`` | sim | ``pirlhfi bench sim``, ``closed-loop`` (sim/bench.py); ``pirlhfi simulate`` metrics.json (sim/trace.py) |
| ``training`` | sim, train | train/ddpg.py result.json (``pirlhfi train``); train/suite.py results.json beside train/report.py's tables and figures (``pirlhfi evaluate``, the pipeline's evaluate stage); ``pirlhfi headroom`` headroom.json (train/headroom.py's result); ``pirlhfi startup`` results.json beside train/startup_report.py's files; ``pirlhfi bench env``, ``train`` (train/bench.py) |
| ``export`` (no command) | sim, train, verify, export, firmware_c | export/export_run.py and export/sizing.py manifest.json (``pirlhfi export``) |
| ``firmware`` | sim, verify, firmware_c | verify/sil.py sil.json and each scenario's metrics.json (``pirlhfi sil``, the pipeline's sil stage); ``pirlhfi pil`` pil_isr.json (verify/pil_isr_actor.py's result); ``pirlhfi startup --sil/--pil`` sil.json, pil.json; ``pirlhfi bench sil`` |
| ``latency`` | sim/fw_ref, verify, export, firmware_c | ``pirlhfi bench latency`` JSON and the pipeline's latency.json (export/latency.py's result; the Markdown beside it) |
| ``firmware`` (no command) | sim, verify, firmware_c | verify/bundle.py bundle.json (``pirlhfi firmware bundle``, the pipeline's firmware stage) |
| ``pipeline`` | sim, train, verify, export, firmware_c, pirlhfi | the pipeline's done.json / failed.json per stage and report.json beside report.md (pirlhfi/pipeline.py) |

Not stamped: generated C and headers (``pirlhfi export``'s tables, ``pirlhfi firmware cfg`` and
``sin-table``: byte-identical for the same inputs, and firmware a project compiles), model
files (actor.json, checkpoints), a trace's ``.json`` sidecar (a format of its own; the
metrics.json beside it is stamped), the sweep's own files (pirlhfi/sweep.py: its runs'
result.json, manifest.json and results.json are stamped by the writers above).

``sim`` includes ``sim/fw_ref`` (the golden controller) and the plant presets; a firmware
result depends on the plant too (the SIL runs the Python plant), which is why it is ``sim`` and
not ``sim/fw_ref`` only; the latency of the C actor does not run the plant. ``pirlhfi`` (the
command layer, its presets) is a dependency of the pipeline only: the other commands take their
configuration from their arguments, which ``command`` records.

The source hash: the files of a folder are its git-tracked files present in the working tree
when the package runs from a git checkout, else every file under the folder; ``__pycache__``
folders and ``.pyc`` files never count. Each file contributes its path relative to the checkout
(``sim/fw_ref/mlp.py``: the folder name first, ``/`` separators) and its bytes as read from the
working tree, in sorted path order; so a fresh clone of the same content (CI) computes the same
hash as the session that made the result, whatever the commit. An installed wheel holds only
the package files (no ``.gitignore``-d or non-package files), so its hash can differ from the
checkout's.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import platform
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from pirlhfi.sim.atomic import write_text_atomic
from pirlhfi.sim.errors import ParameterError

SCHEMA = 1

# source folder (as in the checkout) -> the package that is that folder when installed
FOLDERS: dict[str, str] = {
    "sim": "pirlhfi.sim",
    "sim/fw_ref": "pirlhfi.sim.fw_ref",
    "train": "pirlhfi.train",
    "verify": "pirlhfi.verify",
    "export": "pirlhfi.export",
    "firmware_c": "pirlhfi.firmware_c",
    "pirlhfi": "pirlhfi",
}

# kind -> the source folders its results depend on (the table of the module docstring)
DEPENDS: dict[str, tuple[str, ...]] = {
    "sim": ("sim",),
    "training": ("sim", "train"),
    "export": ("sim", "train", "verify", "export", "firmware_c"),
    "firmware": ("sim", "verify", "firmware_c"),
    "latency": ("sim/fw_ref", "verify", "export", "firmware_c"),
    "pipeline": ("sim", "train", "verify", "export", "firmware_c", "pirlhfi"),
}

# kinds whose results come from C built on this machine: their record names the compilers
TOOL_KINDS = frozenset({"export", "firmware", "latency", "pipeline"})
TOOLS = ("gcc", "arm-none-eabi-gcc")

PACKAGES = (
    "pirlhfi",
    "numpy",
    "numba",
    "llvmlite",
    "torch",
    "onnx",
    "onnxruntime",
    "scipy",
    "gymnasium",
    "cffi",
    "unicorn",
)

# instruction-set flags (Linux /proc/cpuinfo names) that select numba's / torch's kernels
CPU_FLAGS = (
    "sse4_2",
    "avx",
    "avx2",
    "fma",
    "f16c",
    "avx512f",
    "avx512dq",
    "avx512bw",
    "avx512vl",
    "avx512_vnni",
    "avx512_bf16",
    "amx_tile",
    "asimd",
    "sve",
)

_command: list[str] | None = None


def set_command(argv: list[str] | None) -> None:
    """Record the command line of this process for the stamps (``pirlhfi.cli.main`` calls it
    with ``["pirlhfi", *args]``); None forgets it (the stamps then use ``sys.argv``)."""
    global _command
    _command = None if argv is None else [str(a) for a in argv]


def folder_path(folder: str) -> Path:
    """Where source folder ``folder`` (a key of FOLDERS) is: the package's own directory, found
    without importing it (an editable install finds the checkout's folder)."""
    if folder not in FOLDERS:
        raise ParameterError(f"unknown source folder {folder!r}; known: {sorted(FOLDERS)}")
    spec = importlib.util.find_spec(FOLDERS[folder])
    if spec is None or not spec.submodule_search_locations:
        raise ParameterError(f"source folder {folder!r}: package {FOLDERS[folder]} not found")
    return Path(next(iter(spec.submodule_search_locations))).resolve()


def _git(root: Path, *args: str) -> str | None:
    """git's stdout in ``root``, or None when git is missing or fails (not a checkout)."""
    if shutil.which("git") is None:
        return None
    try:
        r = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, check=True, timeout=60
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.decode("utf-8", "surrogateescape")


def checkout_root() -> Path | None:
    """The git checkout the package's source folders are in, or None (not a git checkout, no
    git, or the folders are not laid out as in the repository: an installed wheel)."""
    sim = folder_path("sim")
    top = _git(sim, "rev-parse", "--show-toplevel")
    if top is None:
        return None
    root = Path(top.strip()).resolve()
    if any(folder_path(f) != root / f for f in FOLDERS):
        return None
    return root


def _counts(rel: str) -> bool:
    parts = rel.split("/")
    return "__pycache__" not in parts and not rel.endswith(".pyc")


def source_files(folder: str, root: Path | None = None) -> list[tuple[str, Path]]:
    """(path relative to the checkout, file) of every file of source folder ``folder`` that
    the source hash covers, sorted by path (the module docstring says which files)."""
    base = folder_path(folder)
    if root is not None:
        out = _git(root, "ls-files", "-z", "--", folder)
        if out is not None:
            rels = [r for r in out.split("\0") if r and _counts(r)]
            return sorted((r, root / r) for r in rels if (root / r).is_file())
    # an installed wheel nests the other layers inside pirlhfi/: they are not this folder's
    others = [
        folder_path(f)
        for f in FOLDERS
        if f != folder and not f.startswith(folder + "/") and folder_path(f) != base
    ]
    others = [o for o in others if o.is_relative_to(base)]
    files = []
    for p in base.rglob("*"):
        rel = f"{folder}/{p.relative_to(base).as_posix()}"
        if p.is_file() and _counts(rel) and not any(p.is_relative_to(o) for o in others):
            files.append((rel, p))
    return sorted(files)


def source_hash(folders: tuple[str, ...] | list[str], root: Path | None = None) -> str:
    """sha256 over the files of ``folders`` (each file once, in sorted path order): for each,
    its relative path, a NUL, the sha256 of its bytes, a newline."""
    files = {}
    for f in folders:
        files.update(source_files(f, root))
    h = hashlib.sha256()
    for rel in sorted(files):
        h.update(rel.encode("utf-8") + b"\0")
        h.update(hashlib.sha256(files[rel].read_bytes()).hexdigest().encode("ascii") + b"\n")
    return h.hexdigest()


def sources(depends: tuple[str, ...], root: Path | None = None) -> dict:
    """{"sha256": the hash of all ``depends`` together, "folders": {folder: its hash}}."""
    return {
        "sha256": source_hash(depends, root),
        "folders": {f: source_hash((f,), root) for f in depends},
    }


def _relative_arg(arg: str, root: Path | None) -> str:
    """An argument with an absolute path under the checkout (or the working directory) made
    relative to it; ``--opt=PATH`` too."""
    if "=" in arg and arg.startswith("-"):
        key, _, val = arg.partition("=")
        return f"{key}={_relative_arg(val, root)}"
    if not os.path.isabs(arg):
        return arg
    p = Path(arg).resolve()
    for base in (root, Path.cwd().resolve()):
        if base is not None and p.is_relative_to(base):
            return p.relative_to(base).as_posix() or "."
    return arg


def command(root: Path | None = None) -> list[str]:
    """The command that is writing the result: ``set_command``'s argv, else ``sys.argv`` (the
    program as its file name), paths under the checkout or the working directory relative."""
    argv = list(_command) if _command is not None else [Path(sys.argv[0]).name, *sys.argv[1:]]
    return [argv[0], *(_relative_arg(a, root) for a in argv[1:])]


def packages() -> dict[str, str | None]:
    """{distribution: installed version or None} for PACKAGES (nothing is imported)."""
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def tools() -> dict[str, str | None]:
    """{compiler: first line of its ``--version``, or None when it is not installed}."""
    out: dict[str, str | None] = {}
    for t in TOOLS:
        path = shutil.which(t)
        if path is None:
            out[t] = None
            continue
        try:
            r = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
            out[t] = (r.stdout.splitlines() or [""])[0].strip() or None
        except (OSError, subprocess.SubprocessError):
            out[t] = None
    return out


def cpu() -> dict:
    """The CPU: model name, machine, logical CPUs and the flags of CPU_FLAGS it has."""
    model, flags = platform.processor() or None, set()
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = ""
    for line in text.splitlines():
        key, _, val = line.partition(":")
        key = key.strip().lower()
        if key in ("model name", "cpu model") and model in (None, "", platform.machine()):
            model = val.strip()
        elif key in ("flags", "features") and not flags:
            flags = set(val.split())
    return {
        "model": model,
        "machine": platform.machine(),
        "logical_cpus": os.cpu_count(),
        "flags": [f for f in CPU_FLAGS if f in flags],
    }


def stamp(kind: str, *, with_command: bool = True) -> dict:
    """The provenance record of a result of writer kind ``kind`` (a key of DEPENDS), as the
    module docstring describes it; ``with_command=False`` records ``"command": null`` (the
    export's manifest: the same model exported to two folders must give the same bytes)."""
    if kind not in DEPENDS:
        raise ParameterError(f"unknown provenance kind {kind!r}; known: {sorted(DEPENDS)}")
    depends = DEPENDS[kind]
    root = checkout_root()
    commit = dirty = sources_dirty = None
    if root is not None:
        head = _git(root, "rev-parse", "HEAD")
        commit = head.strip() if head else None
        status = _git(root, "status", "--porcelain", "--untracked-files=no")
        dirty = None if status is None else bool(status.strip())
        st = _git(root, "status", "--porcelain", "--untracked-files=no", "--", *depends)
        sources_dirty = None if st is None else bool(st.strip())
    return {
        "schema": SCHEMA,
        "kind": kind,
        "commit": commit,
        "dirty": dirty,
        "sources_dirty": sources_dirty,
        "depends": list(depends),
        "sources": sources(depends, root),
        "command": command(root) if with_command else None,
        "python": platform.python_version(),
        "packages": packages(),
        "tools": tools() if kind in TOOL_KINDS else None,
        "cpu": cpu(),
    }


def stamped(obj: dict, kind: str, *, with_command: bool = True) -> dict:
    """``obj`` with its ``"provenance"`` key set to ``stamp(kind)`` (a new dict; the stamp comes
    last so that the result's own keys stay first in the file)."""
    if not isinstance(obj, dict):
        raise ParameterError(f"a stamped result must be a JSON object, got {type(obj).__name__}")
    rec = stamp(kind, with_command=with_command)
    return {**{k: v for k, v in obj.items() if k != "provenance"}, "provenance": rec}


def write_result_json(
    path: str | Path,
    obj: dict,
    kind: str,
    *,
    indent: int = 2,
    sort_keys: bool = False,
    with_command: bool = True,
) -> dict:
    """Atomically write ``obj`` with its provenance (``stamped(obj, kind)``) as JSON to
    ``path`` (``indent``, ``sort_keys`` as json.dumps'); returns the dict written."""
    out = stamped(obj, kind, with_command=with_command)
    write_text_atomic(path, json.dumps(out, indent=indent, sort_keys=sort_keys) + "\n")
    return out
