"""numba's cache folder is keyed by the sources (pirlhfi/numba_cache.py): numba alone keeps a
kernel that inlines a changed function of another file; a folder per source version does not."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from pirlhfi.numba_cache import COMPILED_FOLDERS, cache_dir
from pirlhfi.sim import provenance

KERNEL_DEF = re.compile(r"njit\([^)]*cache=True")  # a cached numba kernel (or its decorator)
CALLEE = "import numba\n\n\n@numba.njit(cache=True)\ndef f():\n    return {}\n"
KERNEL = (
    "import numba\nfrom callee import f\n\n\n@numba.njit(cache=True)\ndef g():\n    return f()\n"
)


def _run_kernel(src: Path, numba_cache: Path) -> int:
    """g() of SRC's kernel.py in a fresh process whose numba caches in NUMBA_CACHE."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(numba_cache), PYTHONPATH=str(src))
    out = subprocess.run(
        [sys.executable, "-c", "import kernel; print(kernel.g())"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return int(out.stdout)


def test_changed_callee_is_compiled_anew(tmp_path):
    """One folder for every version keeps the kernel's old code (the failure the package's keyed
    folder avoids); a folder per version of the sources compiles the new one."""
    src = tmp_path / "src"
    src.mkdir()
    (src / "kernel.py").write_text(KERNEL)
    (src / "callee.py").write_text(CALLEE.format(1))
    fixed = tmp_path / "one-folder"
    assert _run_kernel(src, fixed) == 1
    assert _run_kernel(src, tmp_path / "version-1") == 1
    (src / "callee.py").write_text(CALLEE.format(2))
    assert _run_kernel(src, fixed) == 1  # stale: why the package keys the folder
    assert _run_kernel(src, tmp_path / "version-2") == 2


def test_package_sets_the_keyed_folder_also_after_numba():
    """Importing pirlhfi sets NUMBA_CACHE_DIR to the folder of the provenance source hash of the
    compiled folders, and numba's config too when numba was imported first."""
    code = (
        "import numba, os, pirlhfi\n"
        "print(os.environ['NUMBA_CACHE_DIR'])\n"
        "print(numba.config.CACHE_DIR)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    want = str(cache_dir())
    assert out == [want, want]
    assert Path(want).name == provenance.source_hash(COMPILED_FOLDERS)[:16]


def test_every_cached_kernel_is_in_a_keyed_folder():
    """Every source file with a cached numba kernel lies in a folder the key covers."""
    keyed = [provenance.folder_path(f) for f in COMPILED_FOLDERS]
    found = 0
    for folder in provenance.FOLDERS:
        for path in provenance.folder_path(folder).rglob("*.py"):
            if KERNEL_DEF.search(path.read_text(encoding="utf-8")):
                found += 1
                assert any(path.is_relative_to(k) for k in keyed), path
    assert found > 0
