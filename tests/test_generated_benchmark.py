"""benchmarks/generated_scenes.py: its bump score tells a rule that rescans the bumps of a
relief from one that does not, at the benchmark's own steps."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import generated_scenes as bench
import selective_vs_uniform as svu

from sim_device.urlhandler import register_url_handler


def _cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def test_relief_rows_score_bumps_and_curvature_covers_them() -> None:
    register_url_handler()
    rules = ["refine_edges", "refine_curvature:range_noise_m=0.0002"]
    lines = bench.run("relief:0", rules, "0.2,0", svu.Setup(max_samples=200_000))
    rows = {cells[1]: cells for cells in map(_cells, lines)}
    assert set(rows) == {"dense", *rules}
    worst = {label: float(cells[6].split("/")[0]) for label, cells in rows.items()}
    share = {label: float(cells[4].rstrip(" %")) for label, cells in rows.items()}
    assert share["dense"] == 100
    assert worst["dense"] > 50
    assert worst["refine_edges"] < 20  # the edge cues see no bump
    assert worst[rules[1]] > worst["dense"] - 10  # the curvature cue rescans every bump
    assert share["refine_edges"] < share[rules[1]] < 60
