"""The numpy record types of the golden controller ARE the C structs: same fields, order,
offsets, widths, nesting and sizes (what lets the C work on the numpy bytes in place)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pirlhfi.verify import c_controller

# numpy base type -> the C scalar type cffi reports
C_SCALAR = {
    np.dtype(np.int16): "int16_t",
    np.dtype(np.uint16): "uint16_t",
    np.dtype(np.int32): "int32_t",
    np.dtype(np.uint32): "uint32_t",
    np.dtype(np.int64): "int64_t",
}


@pytest.fixture(scope="module")
def mod(cbuild_dir):
    return c_controller.build_ctrl(cbuild_dir)


def _walk_numpy(dt: np.dtype, path: str, base: int):
    """(path, absolute offset, size, C scalar type, element count) of every leaf field."""
    for name in dt.names:
        sub, off = dt.fields[name][:2]
        p = f"{path}.{name}"
        if sub.names is not None:
            yield (p, base + off, sub.itemsize, "struct", 1)
            yield from _walk_numpy(sub, p, base + off)
        else:
            count = int(np.prod(sub.shape)) if sub.shape else 1
            yield (p, base + off, sub.itemsize, C_SCALAR[sub.base], count)


def _walk_cffi(ffi, ct, path: str, base: int):
    for name, f in ct.fields:
        p = f"{path}.{name}"
        t = f.type
        if t.kind == "struct":
            yield (p, base + f.offset, ffi.sizeof(t), "struct", 1)
            yield from _walk_cffi(ffi, t, p, base + f.offset)
        elif t.kind == "array":
            yield (p, base + f.offset, ffi.sizeof(t), t.item.cname, t.length)
        else:
            yield (p, base + f.offset, ffi.sizeof(t), t.cname, 1)


@pytest.mark.parametrize("cname", sorted(c_controller.STRUCTS))
def test_every_field_matches(mod, cname):
    dt = c_controller.STRUCTS[cname]
    ct = mod.ffi.typeof(cname)
    assert mod.ffi.sizeof(cname) == dt.itemsize
    assert mod.ffi.alignof(cname) == dt.alignment
    py = list(_walk_numpy(dt, cname, 0))
    c = list(_walk_cffi(mod.ffi, ct, cname, 0))
    assert [x[0] for x in py] == [x[0] for x in c]  # names and order, nested
    for a, b in zip(py, c, strict=True):
        assert a == b, f"{a} (numpy) != {b} (C)"


def test_walk_sees_a_changed_layout(mod):
    """The comparison can fail: a dtype with two fields swapped is caught."""
    dt = c_controller.STRUCTS["fw_ctrl_in_t"]
    names = list(dt.names)
    swapped = np.dtype([(n, dt.fields[n][0]) for n in [names[1], names[0], *names[2:]]], align=True)
    c = list(_walk_cffi(mod.ffi, mod.ffi.typeof("fw_ctrl_in_t"), "x", 0))
    assert list(_walk_numpy(swapped, "x", 0)) != c


def test_formats_header_matches_python(mod):
    """fw_formats.h lists the same Q-formats as sim/fw_ref/formats.py."""
    from pirlhfi.sim.fw_ref import formats

    lib = mod.lib
    assert (lib.FW_Q_I, lib.FW_Q_V, lib.FW_Q_T) == (formats.Q_I, formats.Q_V, formats.Q_T)
    assert (lib.FW_Q_TRIG, lib.FW_Q_ERR, lib.FW_Q_DUTY) == (
        formats.Q_TRIG,
        formats.Q_ERR,
        formats.Q_DUTY,
    )
    assert lib.FW_DUTY_ONE == formats.DUTY_ONE
    q_obs = tuple(getattr(lib, f"FW_Q_OBS_{n.upper()}") for n in formats.OBS_NAMES)
    assert q_obs == formats.Q_OBS
    assert lib.FW_OBS_LEN == len(formats.OBS_NAMES)


def test_status_codes_match_python(mod):
    """fw_status_t of fw_types.h == sim/fw_ref/status.py: the same names (FW_ prefix) in the
    same order with the same numbers, read from the header text and from the compiled C, and
    a NAMES entry for every code."""
    from pirlhfi.sim.fw_ref import status
    from pirlhfi.verify.firmware import firmware_dir

    text = (firmware_dir() / "include" / "fw_types.h").read_text(encoding="utf-8")
    body = re.search(r"typedef enum \{(.*?)\} fw_status_t;", text, re.S)
    assert body is not None
    in_header = [(n, int(v)) for n, v in re.findall(r"\b(FW_\w+)\s*=\s*(\d+)", body.group(1))]
    py = [(f"FW_{k}", v) for k, v in vars(status).items() if k == "OK" or k.startswith("ERR_")]
    assert in_header == py
    assert [(n, getattr(mod.lib, n)) for n, _ in in_header] == py  # the compiled values
    assert mod.ffi.typeof("fw_status_t").relements == dict(py)
    assert sorted(status.NAMES) == sorted(v for _, v in py)
    assert len({v for _, v in py}) == len(py)  # no two names share a code


def test_block_constants_match_python(mod):
    """Policy codes, biquad formats and transform constants: C header == Python module."""
    from pirlhfi.sim.fw_ref import bpf, ctrl, transforms, vh_law

    lib = mod.lib
    policies = [lib.FW_VH_FIXED, lib.FW_VH_HEURISTIC, lib.FW_VH_VESC, lib.FW_VH_EXTERNAL]
    policies.append(lib.FW_VH_ACTOR)
    want = [vh_law.FIXED, vh_law.HEURISTIC, vh_law.VESC, vh_law.EXTERNAL, vh_law.ACTOR]
    assert policies == want
    assert lib.FW_VH_ACTOR_SHIFT_MAX == vh_law.ACTOR_SHIFT_MAX
    assert lib.FW_CTRL_MLP_MAX_WIDTH == ctrl.MLP_MAX_WIDTH
    assert (lib.FW_BPF_Q_COEF, lib.FW_BPF_Y_GUARD) == (bpf.Q_COEF, bpf.Y_GUARD)
    assert (lib.FW_K_THIRD, lib.FW_K_INV_SQRT3, lib.FW_K_SQRT3_2) == (
        transforms.K_THIRD,
        transforms.K_INV_SQRT3,
        transforms.K_SQRT3_2,
    )
