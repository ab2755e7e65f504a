"""Sub-cell bands: a silhouette's band covers every fine position between the hit and the miss,
and no more than ``band_across`` fine steps beyond them; a depth step's band costs fewer rays
than both cells plus a margin and still holds the step."""

from __future__ import annotations

import numpy as np
import pytest

from selscan.selection import make_strategy

from test_refine_edges import grid_scan, no_map  # isort: skip
from test_refine_peaks import FINE, STEP, planned_pan, raised, request  # isort: skip


def half_wall(d: np.ndarray) -> np.ndarray:
    """A wall 0.6 m ahead for x < 0, nothing beyond it."""
    return np.where(d[:, 0] < 0, 0.6 / d[:, 2], np.nan)


def test_a_silhouette_band_spans_the_pair_plus_band_across_fine_steps() -> None:
    scan = grid_scan(half_wall, STEP)
    rule = make_strategy("refine_bands", {"range_noise_m": 0.0002})
    selection = rule.select(scan, no_map(scan), request(scan))
    pan = np.unique(np.round(planned_pan(selection), 9))
    hits = scan.pan_deg[np.isfinite(scan.range_m)]
    last_hit = hits.max()
    first_miss = scan.pan_deg[~np.isfinite(scan.range_m)].min()
    between = np.round(np.arange(last_hit, first_miss + 1e-9, FINE), 9)
    assert set(between) <= set(pan)
    assert pan.min() >= last_hit - 3 * FINE - 1e-9
    assert pan.max() <= first_miss + 3 * FINE + 1e-9


@pytest.mark.parametrize("height", [0.05, 0.1])
def test_a_depth_step_band_costs_fewer_rays_than_both_cells(height: float) -> None:
    scan = grid_scan(raised(height), STEP)
    cells = make_strategy("refine_edges", {"range_noise_m": 0.0002})
    bands = make_strategy("refine_bands", {"range_noise_m": 0.0002})
    n_cells = cells.select(scan, no_map(scan), request(scan)).plan.n_points
    selection = bands.select(scan, no_map(scan), request(scan))
    assert selection.info["cues"]["depth_step"] > 0
    assert 0 < selection.plan.n_points < 0.8 * n_cells
    pan = planned_pan(selection)
    assert pan.min() <= 0.0
    assert pan.max() >= STEP


def test_band_options_are_checked() -> None:
    with pytest.raises(ValueError, match="band_along"):
        make_strategy("refine_bands", {"band_across": -1})
