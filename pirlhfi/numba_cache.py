"""Where numba caches the compiled kernels: one folder per version of the sources that compile.

numba's on-disk cache (``cache=True``) checks only the file that defines a kernel: a kernel that
inlines functions of other files (``sim/fused.py`` runs the plant and ``sim/fw_ref/ctrl.py``'s
controller; ``verify/lockstep.py`` the controller) is taken from the cache after a change to any
of them as long as its argument types are the same, and then runs the old code without a word.
Seen: an edit of ``ctrl.speed_error`` that kept every record type gave the previous edit's
campaign numbers to every digit (and once, after a ``git pull`` that changed a record type, a
training worker died with a TypingError in that shared folder). So the package points numba at
``<base>/<key>``, ``key`` the first 16 hex digits of the provenance source hash of ``sim`` and
``verify`` (``pirlhfi.sim.provenance.source_hash``: every file's path and bytes): any change of
those sources gets a fresh folder, and going back to a commit finds its folder again. ``base``:
``PIRLHFI_NUMBA_CACHE`` if set, else ``~/.cache/pirlhfi/numba``. Old folders are not removed (a
few MB each)."""

from __future__ import annotations

import os
from pathlib import Path

from pirlhfi.sim import provenance

COMPILED_FOLDERS = ("sim", "verify")  # the source folders with numba kernels


def cache_dir() -> Path:
    """The numba cache folder of the installed sources."""
    base = os.environ.get("PIRLHFI_NUMBA_CACHE")
    base_dir = Path(base) if base else Path.home() / ".cache" / "pirlhfi" / "numba"
    return base_dir / provenance.source_hash(COMPILED_FOLDERS)[:16]
