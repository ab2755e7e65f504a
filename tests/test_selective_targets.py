"""The issue 12 targets as benchmarks/selective_vs_uniform.py scores them: a 40 % cap on points
and seconds (keys 70 %, the dome 10 % of points alone), within 3 points of dense, and +5 over
the equal-count uniform raster only where the rule rescans at most 60 %."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import selective_vs_uniform as svu


def result(
    name: str, points: int, seconds: float, fc: float, uniform_fc: float
) -> svu.ObjectResult:
    res = svu.ObjectResult(name)
    res.rows = [
        svu.Row("dense uniform", 1000, 1000, 100.0, 99.0, 90.0, 1.0),
        svu.Row("r (GNG)", points, points, seconds, 60.0, fc, 2.0),
        svu.Row("uniform = r (GNG)", points, points, seconds, 90.0, uniform_fc, 1.0),
    ]
    return res


@pytest.mark.parametrize(
    ("name", "points", "seconds", "fc", "met"),
    [
        ("door", 400, 40.0, 87.0, True),
        ("door", 410, 40.0, 87.0, False),  # points over 40 %
        ("door", 400, 41.0, 87.0, False),  # seconds over 40 %
        ("door", 400, 40.0, 86.9, False),  # more than 3 points short
        ("keys:0", 700, 70.0, 89.0, True),
        ("dome:1", 100, 90.0, 50.0, True),  # the control: its points alone
        ("dome:1", 110, 10.0, 90.0, False),
    ],
)
def test_target_2_caps_by_kind(name: str, points: int, seconds: float, fc: float, met: bool):
    assert svu.verdict(result(name, points, seconds, fc, fc), "r")[2] is met


def test_target_1_needs_plus_five_only_up_to_sixty_percent():
    assert svu.verdict(result("door", 600, 60.0, 85.0, 80.0), "r")[1]
    assert not svu.verdict(result("door", 600, 60.0, 85.0, 80.1), "r")[1]
    assert svu.verdict(result("door", 610, 60.0, 85.0, 85.0), "r")[1]  # above 60 %: exempt


def test_an_auto_noise_spec_parses_as_a_word():
    assert svu.parse_spec("refine_curvature:range_noise_m=auto") == (
        "refine_curvature",
        {"range_noise_m": "auto"},
    )
