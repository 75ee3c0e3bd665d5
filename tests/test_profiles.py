"""Profiles: values against hand-written piecewise definitions, parsing, errors, random draws."""

from __future__ import annotations

import numpy as np
import pytest

from pirlhfi.sim import profiles
from pirlhfi.sim.errors import ParameterError

T = np.linspace(-0.1, 1.0, 2201)


def test_constant_step_ramp():
    assert np.all(profiles.parse("8").at(T) == 8.0)
    s = profiles.parse("step:0.1:0:8").at(T)
    assert np.array_equal(s, np.where(T >= 0.1, 8.0, 0.0))
    r = profiles.parse("ramp:0.05:0.25:0:10").at(T)
    expect = np.clip((T - 0.05) / 0.2, 0, 1) * 10
    assert np.allclose(r, expect, atol=1e-12)
    assert profiles.parse("step:0.1:0:8").at(0.1) == 8.0  # the new value holds from t0 on
    assert profiles.parse("8").at(0.3).shape == ()


def test_sequence_matches_piecewise_definition():
    spec = "ramp:0:0.1:0:300,step:0.2:300:100,ramp:0.25:0.3:200:500"
    got = profiles.parse(spec).at(T)
    expect = np.select(
        [T < 0, T < 0.1, T < 0.2, T < 0.25, T < 0.3],
        [0.0, 3000 * T, 300.0, 100.0, 200 + (T - 0.25) / 0.05 * 300],
        500.0,
    )
    assert np.allclose(got, expect, atol=1e-9)


@pytest.mark.parametrize(
    "spec", ["8", "step:0.1:0:8", "ramp:0.05:0.25:0:10", "ramp:0:0.1:0:3,step:0.2:3:-1"]
)
def test_spec_round_trip(spec):
    p = profiles.parse(spec)
    assert profiles.parse(p.spec()) == p


@pytest.mark.parametrize(
    "spec",
    [
        "",
        "fast",
        "step:0.1:0",
        "ramp:0.2:0.1:0:1",
        "step:0.2:0:1,step:0.1:1:0",
        "step:x:0:1",
        "pwl:0:1:2",
        "step:0.1:nan:1",
    ],
)
def test_bad_specs(spec):
    with pytest.raises(ParameterError, match="profile"):
        profiles.parse(spec)


def test_random_profiles_seeded_and_in_range():
    dur = 0.3
    t = np.linspace(0, dur, 301)
    for seed in range(50):
        a = profiles.random_speed_profile(np.random.default_rng(seed), dur)
        b = profiles.random_speed_profile(np.random.default_rng(seed), dur)
        assert a == b
        v = a.at(t)
        assert np.all((v >= 0) & (v <= 500))
        load = profiles.random_load_profile(np.random.default_rng(seed), dur, 10.0).at(t)
        assert np.all((load >= 0) & (load <= 10))
    kinds = {
        len(profiles.random_speed_profile(np.random.default_rng(s), dur).times) for s in range(50)
    }
    assert len(kinds) > 2  # different numbers of events occur
