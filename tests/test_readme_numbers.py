"""Every number of a README results paragraph is in the file the paragraph cites.

The convention (README.md, "Results"): a paragraph (a block between blank lines; a bullet item
is its own paragraph) whose numbers come from result files ends with a source clause,
``(source: `docs/results/x/y.json`)`` or ``(sources: `a`, `b`)``, paths from the repository
root. Each number of the paragraph outside the clause and outside `code spans` must appear in
one of the cited files, as text or as a value that rounds to it: thousands separators are
ignored (7,034 is 7034), a number printed with d decimals is found when a file value is within
half a unit of its last digit (3.22 matches 3.2249), signs are ignored (a file's -0.05 is a
printed 0.05), and a unit after the number (or after a range a-b) allows its scalings: % a
fraction (0.049 is 4.9 %), µs / ms / ns a value in seconds, min a value in seconds, M and k
millions and thousands. Every paragraph with a number in the "## Results" section must carry
such a clause (a table: the paragraph just before it).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"

CLAUSE = re.compile(r"\(sources?:\s*((?:`[^`]+`(?:,\s*)?)+)\)")
NUMBER = re.compile(
    r"(?<![\w.,/])(\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d+(?:\.\d+)?(?:e[-−]?\d+)?)(?![\w])"
)
UNIT = re.compile(r"\s*(?:[-–]\s*[\d.,]+\s*)?(%|µs|us\b|ms\b|ns\b|min\b|M\b|k\b)")
# unit -> the factors a file value may be scaled by to be the printed number
SCALES = {
    None: (1.0,),
    "%": (1.0, 100.0),
    "µs": (1.0, 1e6),
    "us": (1.0, 1e6),
    "ms": (1.0, 1e3),
    "ns": (1.0, 1e9),
    "min": (1.0, 1 / 60),
    "M": (1e-6, 1.0),
    "k": (1e-3, 1.0),
}
FILE_NUMBER = re.compile(r"-?\d+(?:,\d{3})*(?:\.\d+)?(?:[eE][-+]?\d+)?")


def paragraphs(text: str) -> list[tuple[str, str, str | None]]:
    """(section heading, paragraph, the source clause that covers it) of every paragraph of
    the README outside code blocks, bullet items split; a table is covered by the clause of
    the paragraph just before it (a table row cannot hold one)."""
    out: list[tuple[str, str, str | None]] = []
    section, fenced, prev = "(top)", False, None
    for block in re.split(r"\n\s*\n", text):
        stripped = block.strip()
        if not stripped:
            continue
        if stripped.count("```") % 2 == 1:
            fenced = not fenced
            continue
        if fenced or stripped.startswith("```"):
            continue
        lines = stripped.splitlines()
        if lines[0].startswith("#"):
            section, prev = lines[0], None
            stripped = "\n".join(lines[1:]).strip()
            if not stripped:
                continue
        if stripped.startswith("|"):
            out.append((section, stripped, prev))
            continue
        for item in re.split(r"\n(?=- )", stripped):
            m = CLAUSE.search(item)
            prev = m.group(0) if m else None
            out.append((section, item, prev))
    return out


def numbers(paragraph: str) -> list[tuple[str, str | None]]:
    """(number as printed, its unit or None) of a paragraph, outside its source clause and its
    code spans."""
    body = CLAUSE.sub(" ", paragraph)
    body = re.sub(r"`[^`]*`", " ", body)
    body = re.sub(r"\]\([^)]*\)", "]", body)  # link targets
    out = []
    for m in NUMBER.finditer(body):
        u = UNIT.match(body, m.end())
        out.append((m.group(1), u.group(1) if u else None))
    return out


def file_values(path: Path) -> np.ndarray:
    """Every number written in a file (JSON, Markdown or CSV text), absolute values."""
    text = path.read_text(encoding="utf-8")
    vals = [float(t.replace(",", "")) for t in FILE_NUMBER.findall(text)]
    return np.abs(np.array(vals, dtype=np.float64))


def found(printed: str, unit: str | None, values: np.ndarray) -> bool:
    """Whether a printed number is one of the values as the module docstring allows."""
    text = printed.replace(",", "").replace("−", "-")
    x = abs(float(text))
    mant = text.split("e")[0]
    d = len(mant.split(".")[1]) if "." in mant else 0
    tol = 0.5 * 10.0**-d
    if "e" in text:  # 1.1e-5: half a unit of the mantissa's last digit
        tol *= 10.0 ** int(text.split("e")[1])
    tol *= 1 + 1e-9
    return any(bool(np.any(np.abs(values * k - x) <= tol)) for k in SCALES[unit])


def check(paragraph: str, clause: str) -> list[str]:
    """What is wrong with a paragraph covered by a source clause: files it cites that do not
    exist, numbers in none of them."""
    paths = re.findall(r"`([^`]+)`", clause)
    missing = [p for p in paths if not (REPO / p).is_file()]
    if missing:
        return [f"cites missing files {missing}"]
    values = np.concatenate([file_values(REPO / p) for p in paths])
    return [
        f"{n}{'' if u is None else ' ' + u} is not in {', '.join(paths)}"
        for n, u in numbers(paragraph)
        if not found(n, u, values)
    ]


PARAGRAPHS = paragraphs(README.read_text(encoding="utf-8"))
CITED = [(s, p, c) for s, p, c in PARAGRAPHS if c is not None]


@pytest.mark.parametrize(
    ("section", "paragraph", "clause"), CITED, ids=[f"{s[:30]}:{p[:40]}" for s, p, _ in CITED]
)
def test_every_number_of_a_cited_paragraph_is_in_its_source(section, paragraph, clause) -> None:
    bad = check(paragraph, clause)
    assert not bad, f"{section}: {paragraph[:80]}…\n" + "\n".join(bad)


def test_every_results_paragraph_cites_its_sources() -> None:
    """Every paragraph with a number in the results sections (### under ## Results) and the
    quick run's paragraph carry a source clause."""
    results, in_results = [], False
    for s, p, c in PARAGRAPHS:
        in_results = s.startswith("## Results") or (in_results and s.startswith("### "))
        if in_results and numbers(p):
            results.append((s, p, c))
    assert results, "README has no results paragraphs"
    bare = [f"{s}: {p[:70]}…" for s, p, c in results if c is None]
    assert not bare, "results paragraphs without a (source: …) clause:\n" + "\n".join(bare)
    quick = [c for _, p, c in PARAGRAPHS if "quick-pipeline" in p and "mean cost J" in p]
    assert quick and all(quick), "the quick run's paragraph cites no source"


def test_the_matcher_finds_formatted_numbers_and_rejects_absent_ones(tmp_path) -> None:
    values = np.abs(np.array([7034.0, 3.2249, 0.049, 168.0, 2.21e7, -0.05]))
    assert found("7,034", None, values) and found("3.22", None, values)
    assert found("4.9", "%", values) and found("2.8", "min", values)
    assert found("22.1", "M", values) and found("0.05", None, values)
    assert not found("3.23", None, values) and not found("4.9", None, values)
    assert not found("7,035", None, values)
    para = "J 3.22 and 7,034 cycles, 9.99 % (source: `x.json`)"
    assert numbers(para) == [("3.22", None), ("7,034", None), ("9.99", "%")]
