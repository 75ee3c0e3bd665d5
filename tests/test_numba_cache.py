"""numba's cache folder is keyed by the sources (pirlhfi/numba_cache.py): a kernel that inlines a
changed function of another file is compiled anew, not taken stale from the cache."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from pirlhfi.numba_cache import cache_dir, package_roots, source_key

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


def test_key_follows_names_and_contents(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    k0 = source_key([tmp_path])
    assert source_key([tmp_path]) == k0
    (tmp_path / "sub" / "b.py").write_text("y = 3\n")
    k1 = source_key([tmp_path])
    (tmp_path / "sub" / "b.py").rename(tmp_path / "sub" / "c.py")
    k2 = source_key([tmp_path])
    (tmp_path / "notes.txt").write_text("not a source\n")
    assert len({k0, k1, k2}) == 3
    assert source_key([tmp_path]) == k2


def test_changed_callee_is_compiled_anew(tmp_path):
    """numba alone keeps the kernel's old code (the failure); keyed by the sources it does not."""
    src = tmp_path / "src"
    src.mkdir()
    (src / "kernel.py").write_text(KERNEL)
    (src / "callee.py").write_text(CALLEE.format(1))
    fixed = tmp_path / "one-folder"
    assert _run_kernel(src, fixed) == 1
    assert _run_kernel(src, tmp_path / source_key([src])) == 1
    (src / "callee.py").write_text(CALLEE.format(2))
    assert _run_kernel(src, fixed) == 1  # stale: why the package keys the folder
    assert _run_kernel(src, tmp_path / source_key([src])) == 2


def test_package_sets_the_keyed_folder_also_after_numba():
    """Importing pirlhfi sets NUMBA_CACHE_DIR to the installed sources' folder, and numba's
    config too when numba was imported first."""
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
    assert Path(want).name == source_key(package_roots())
    assert {p.name for p in package_roots()} >= {"sim", "verify"}
