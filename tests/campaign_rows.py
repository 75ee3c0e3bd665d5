"""Test helper: the fault campaign's first cases of some presets with one controller tuning
changed, as the campaign runs them (the default drive controller, seed 0, d-axis saturation
0.75 where a plant has none)."""

from __future__ import annotations

from dataclasses import replace

from pirlhfi.commands import campaign as campaign_cmd
from pirlhfi.train import campaign


def first_rows(presets: list[str], n: int, **ctrl) -> dict[tuple[str, int], dict]:
    """{(preset, index): campaign row} of cases 0..n-1 of each preset, CtrlPars fields ctrl
    set (e.g. emf_psi_adapt=False); the same cases for any ctrl."""
    rows = {}
    for name, (pars, cp) in campaign_cmd.drives(presets, True, "0.75").items():
        cp = replace(cp, **ctrl)
        for k in range(-(-n // campaign.CHUNK)):
            cases = campaign.chunk_cases(pars, cp, name, n, k)
            for c, r in zip(cases, campaign.chunk_rows(pars, cp, cases, 0), strict=True):
                rows[(name, c.index)] = r
    return rows


def count(rows: dict, key: str) -> int:
    """How many rows have key (a count or a flag) above 0."""
    return sum(r[key] > 0 for r in rows.values())


def total(rows: dict, key: str) -> int:
    """The sum of a count over the rows."""
    return sum(r[key] for r in rows.values())
