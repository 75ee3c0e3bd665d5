"""The C fixed-point kit (fw_qmath.h/.c, fw_sin_table.h) equals its Python twin (qmath.py)."""

from __future__ import annotations

import numpy as np
import pytest

from pirlhfi.sim.fw_ref import qmath
from pirlhfi.verify import sin_table
from pirlhfi.verify.c_controller import build_ctrl
from pirlhfi.verify.firmware import firmware_dir


@pytest.fixture(scope="module")
def lib(cbuild_dir):
    return build_ctrl(cbuild_dir).lib


def test_sin_table_header_is_the_generator_output():
    """The committed header is exactly what `pirlhfi firmware sin-table` writes from qmath."""
    header = firmware_dir() / "include" / "fw_sin_table.h"
    assert header.read_text(encoding="utf-8") == sin_table.render()
    body = sin_table.render().split("{", 1)[1].split("}", 1)[0]
    vals = [int(v) for v in body.replace("\n", " ").split(",") if v.strip()]
    assert vals == qmath.sin_table().tolist()


def test_sin_table_steps_fit_the_int32_interpolation():
    """fw_sin_q15 interpolates in int32: |t[i+1] - t[i]| * (2^16 - 1) + 2^15 must stay < 2^31."""
    steps = np.abs(np.diff(qmath.sin_table().astype(np.int64)))
    assert steps.max() * 0xFFFF + (1 << 15) < 1 << 31


def test_sin_cos_equal_python_and_near_exact(lib):
    rng = np.random.default_rng(1)
    angles = rng.integers(0, 1 << 32, 20000, dtype=np.uint64).tolist()
    for a in [*angles, 0, 1, (1 << 32) - 1, 1 << 30, 1 << 31]:
        s = lib.fw_sin_q15(a)
        assert s == qmath.sin_q15(a)
        assert lib.fw_cos_q15(a) == qmath.cos_q15(a)
        assert abs(s - 32767 * np.sin(2 * np.pi * a / 2**32)) <= 2.5


def test_isqrt_div_round_sat_equal_python(lib):
    rng = np.random.default_rng(2)
    xs = rng.integers(0, 1 << 62, 5000, dtype=np.int64).tolist()
    xs += rng.integers(0, 1 << 32, 5000, dtype=np.int64).tolist()  # the C's 32-bit path
    xs += [0, 1, 2, 3, 4, 15, 16, 17, (1 << 32) - 1, 1 << 32, (1 << 62) - 1, -5]
    for x in xs:
        r = lib.fw_isqrt(x)
        assert r == qmath.isqrt(x)
        if x >= 0:
            assert r * r <= x < (r + 1) * (r + 1)
    pairs = rng.integers(-(1 << 40), 1 << 40, (5000, 2), dtype=np.int64)
    for a, b in pairs.tolist():
        if b == 0:
            continue
        assert lib.fw_div_trunc(a, b) == qmath.div_trunc(a, b)
        n = abs(b) % 40
        assert lib.fw_rshift_round(a, n) == qmath.rshift_round(a, n)
        assert lib.fw_sat16(a) == qmath.sat16(a)
        assert lib.fw_sat32(a) == qmath.sat32(a)
        lim = abs(b)
        assert lib.fw_clamp(a, lim) == qmath.clamp(a, lim) == min(max(a, -lim), lim)
    # fw_mul_div_trunc: both its 32-bit path and its 64-bit path
    for a, b, c in zip(
        rng.integers(-40000, 40000, 4000).tolist(),
        rng.integers(0, 70000, 4000).tolist(),
        rng.integers(1, 1 << 33, 4000).tolist(),
        strict=True,
    ):
        assert lib.fw_mul_div_trunc(a, b, c) == qmath.mul_div_trunc(a, b, c)
        assert qmath.mul_div_trunc(a, b, c) == qmath.div_trunc(a * b, c)
    # the truncation rule is C's: toward zero for negative quotients
    assert lib.fw_div_trunc(-7, 2) == -3 and lib.fw_div_trunc(7, -2) == -3


def test_sat_at_the_int32_and_int16_edges(lib):
    """fw_sat32 (high word vs the low word's sign) and fw_sat16 at and around every edge,
    against the clamp written out in Python ints."""
    edges = [0, 1 << 15, 1 << 16, 1 << 31, 1 << 32, 1 << 33, 1 << 62, (1 << 63) - 1]
    xs = [s * e + d for e in edges for d in (-2, -1, 0, 1, 2) for s in (1, -1)]
    xs = [x for x in xs if -(1 << 63) <= x < 1 << 63] + [-(1 << 63)]
    for x in xs:
        assert lib.fw_sat32(x) == min(max(x, -(1 << 31)), (1 << 31) - 1)
        assert lib.fw_sat16(x) == min(max(x, -(1 << 15)), (1 << 15) - 1)


def test_shifts_of_a_count_below_32_equal_the_general_ones(lib):
    """fw_asr64_31, fw_rshift_round_31 and fw_mul_pow2_31 (counts 0..31 in 32-bit halves) equal
    floor(x / 2^n), fw_rshift_round and x 2^n (where it fits int64) for every n in 0..31, also
    at the high-word carry and |x| near 2^62."""
    rng = np.random.default_rng(3)
    xs = rng.integers(-(1 << 62), 1 << 62, 600, dtype=np.int64).tolist()
    xs += rng.integers(-(1 << 34), 1 << 34, 600, dtype=np.int64).tolist()
    xs += [0, 1, -1, (1 << 32) - 1, 1 << 32, -(1 << 32), (1 << 31) - 1, -(1 << 31)]
    xs += [(1 << 62) - 1, -(1 << 62) + 1]
    for n in range(32):
        for x in [*xs, (1 << 32) - (1 << n) // 2, -(1 << n) // 2]:
            assert lib.fw_asr64_31(x, n) == x >> n
            if -(1 << 63) <= x * (1 << n) < 1 << 63:
                assert lib.fw_mul_pow2_31(x, n) == x * (1 << n)
            assert (
                lib.fw_rshift_round_31(x, n)
                == lib.fw_rshift_round(x, n)
                == qmath.rshift_round(x, n)
            )
