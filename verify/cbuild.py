"""Build C sources into a Python extension with cffi in API mode (out of line), cached.

``build(...)`` takes the cdef text from ``/* cffi-begin */ … /* cffi-end */`` blocks of the given
headers (never retyped), compiles the sources with the C compiler, and imports the built module
from ``build_dir``. API mode compiles a checking wrapper against the real headers, so a struct
declared in the cdef differently from the C (a field's type, the struct's size) fails the build
or the import instead of running on garbage. The build is cached under a name keyed on the
sha256 of every input (cdef, sources, headers in the include dirs, flags, Python, cffi).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

from pirlhfi.sim.errors import PirlhfiError, ToolMissingError

_BLOCK = re.compile(r"/\*\s*cffi-begin\s*\*/(.*?)/\*\s*cffi-end\s*\*/", re.S)


class BuildError(PirlhfiError):
    """The C did not compile, or its compiled layout disagrees with the cffi declarations."""

    exit_code = 1


def cdef_from_headers(headers: Sequence[str | Path]) -> str:
    """The text of every marked cffi block of the headers, in order."""
    parts = []
    for h in headers:
        text = Path(h).read_text(encoding="utf-8")
        blocks = _BLOCK.findall(text)
        if not blocks:
            raise BuildError(f"{h}: no /* cffi-begin */ ... /* cffi-end */ block to declare")
        parts += blocks
    return "\n".join(parts)


def _cache_key(
    module_name: str, cdef: str, sources, include_dirs, headers, cflags: Sequence[str]
) -> str:
    h = hashlib.sha256()
    items = [module_name, cdef, sys.version, _cffi_version(), os.environ.get("CC", ""), *cflags]
    for s in items:
        h.update(s.encode() + b"\0")
    files = [Path(s) for s in sources] + [Path(x) for x in headers]
    for d in include_dirs:
        files += sorted(Path(d).glob("*.h"))
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


def _cffi_version() -> str:
    import cffi

    return cffi.__version__


def _load(name: str, so_path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, so_path)
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
        typedefs, structs, unions = mod.ffi.list_types()
        # cffi checks a struct's compiled size and field offsets when the type is first
        # completed: complete every declared struct now, not at the first call
        for t in typedefs:
            if mod.ffi.typeof(t).kind == "struct":
                mod.ffi.sizeof(t)
        for t in structs:
            mod.ffi.sizeof(f"struct {t}")
        for t in unions:
            mod.ffi.sizeof(f"union {t}")
    except Exception as e:
        raise BuildError(f"{so_path.name}: the compiled C disagrees with the cdef: {e}") from e
    return mod


def build(
    module_name: str,
    sources: Sequence[str | Path],
    include_dirs: Sequence[str | Path],
    headers_for_cdef: Sequence[str | Path],
    cflags: Sequence[str] = ("-std=c99", "-O2", "-Wall", "-Werror=incompatible-pointer-types"),
    build_dir: str | Path = "build/cffi",
) -> ModuleType:
    """Compile ``sources`` and import the extension (``.ffi``, ``.lib``); cached by input hash.

    module_name: a Python identifier; the built module is named ``<module_name>_<hash16>`` so
    different builds can live in one process. The headers are ``#include``d by the wrapper.
    cflags apply to the sources and to cffi's generated wrapper (not -Wpedantic clean), so
    check the firmware C for warnings with its own build (firmware_c/Makefile).
    """
    import cffi

    if not re.fullmatch(r"[A-Za-z_]\w*", module_name):
        raise BuildError(f"module name must be a Python identifier, got {module_name!r}")
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc.split()[0]) is None:
        raise ToolMissingError(f"C compiler {cc!r} not found", hint="install gcc or set CC")
    cdef = cdef_from_headers(headers_for_cdef)
    key = _cache_key(module_name, cdef, sources, include_dirs, headers_for_cdef, cflags)
    name = f"{module_name}_{key[:16]}"
    build_dir = Path(build_dir)
    out = build_dir / name
    built = sorted(out.glob(f"{name}*.so")) if out.is_dir() else []
    if built:
        return _load(name, built[0])
    build_dir.mkdir(parents=True, exist_ok=True)
    ffi = cffi.FFI()
    try:
        ffi.cdef(cdef)
    except cffi.CDefError as e:
        raise BuildError(f"cffi cannot parse the marked header blocks: {e}") from e
    ffi.set_source(
        name,
        "".join(f'#include "{Path(h).name}"\n' for h in headers_for_cdef),
        sources=[str(Path(s).resolve()) for s in sources],
        include_dirs=[str(Path(d).resolve()) for d in include_dirs]
        + sorted({str(Path(h).resolve().parent) for h in headers_for_cdef}),
        extra_compile_args=list(cflags),
    )
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=build_dir))
    try:
        so = Path(ffi.compile(tmpdir=str(tmp), verbose=False))
        try:
            os.replace(tmp, out)  # atomic; a concurrent identical build may have won the race
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp = None
        return _load(name, out / so.name)
    except (cffi.VerificationError, OSError) as e:
        raise BuildError(
            f"building {module_name} from {[Path(s).name for s in sources]} failed: {e}",
            hint="the compiler's messages are printed above",
        ) from e
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
