"""benchmarks/paper_figures.py on tiny clouds: the matching rule, the statistics, the outputs."""

from __future__ import annotations

import struct
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import paper_figures as pf


@pytest.fixture(scope="module")
def trials() -> list[pf.Trial]:
    return [
        pf.trial(scene, n, rep, 10 * rep + i)
        for rep in range(2)
        for n in (300, 450)
        for i, scene in enumerate(["figurine", "cushion"])
    ]


@pytest.fixture(autouse=True)
def tiny_sizes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(pf, "SIZES", (300, 450))


def test_ng_is_the_smallest_size_reaching_the_gng_error(trials: list[pf.Trial]):
    for t in trials:
        assert t.ng_reached
        assert t.ng["qe_mm"] <= t.gng["qe_mm"] + 1e-12
        assert t.ng_same["nodes"] == t.gng["nodes"]
        assert t.ng_search_ms >= t.ng["train_ms"]


def test_summary_averages_scenes_then_seeds(trials: list[pf.Trial]):
    mean, sd = pf.summary(trials, 450, "gng", "qe_mm")
    per_rep = [
        np.mean([t.gng["qe_mm"] for t in trials if t.n == 450 and t.rep == r]) for r in (0, 1)
    ]
    assert mean == pytest.approx(np.mean(per_rep))
    assert sd == pytest.approx(np.std(per_rep, ddof=1))
    assert sd > 0  # two different clouds per scene: the seeds really differ


def test_table_and_verdict_follow_the_numbers(trials: list[pf.Trial]):
    text = pf.table(trials)
    lines = [ln for ln in text.splitlines() if ln.startswith("| 300") or ln.startswith("| 450")]
    assert len(lines) == 2
    mean, sd = pf.summary(trials, 300, "ng", "nodes")
    assert f"| {mean:.0f} +- {sd:.0f} |" in lines[0]
    smaller = sum(
        pf.summary(trials, n, "gng", "nodes")[0] < pf.summary(trials, n, "ng", "nodes")[0]
        for n in (300, 450)
    )
    assert f"smaller than NG's at {smaller} of 2 sizes" in pf.verdict(trials)


def test_plots_are_small_pngs(trials: list[pf.Trial], tmp_path: Path):
    for metric in pf.METRICS:
        path = tmp_path / f"{metric}.png"
        pf.plot(trials, metric, path)
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert struct.unpack(">II", data[16:24]) == (600, 380)
        assert len(data) < 80_000


def test_write_section_replaces_only_its_own(tmp_path: Path):
    from _results_doc import replace_section

    results = tmp_path / "results.md"
    results.write_text(
        f"# Results\n\n## Other\n\nkeep me\n\n{pf.HEADING}\n\nold\n\n## Last\n\nme too\n"
    )
    replace_section(results, pf.HEADING, "new body")
    text = results.read_text()
    assert "old" not in text
    assert "keep me" in text
    assert "me too" in text
    assert text.index("new body") < text.index("## Last")


def test_write_section_appends_a_missing_section(tmp_path: Path):
    from _results_doc import replace_section

    results = tmp_path / "results.md"
    results.write_text("# Results\n\n## Other\n\nkeep me\n")
    replace_section(results, pf.HEADING, "body")
    assert results.read_text() == f"# Results\n\n## Other\n\nkeep me\n\n{pf.HEADING}\n\nbody\n"
