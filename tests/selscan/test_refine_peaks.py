"""One-sided creases: a low step (under the jump factor) is a crease in the cells on both of
its sides; with ``peak_creases`` in the nearer one only, and its windows still cover the
step."""

from __future__ import annotations

import numpy as np

from selscan.planning import GridOrigin
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.base import SelectionRequest
from selscan.strategies.range_image import range_image

from test_refine_edges import grid_scan, no_map  # isort: skip

STEP, FINE = 0.5, 0.1


def raised(height: float, noise: float = 0.0002, seed: int = 0):  # type: ignore[no-untyped-def]
    """A wall 0.6 m ahead whose part right of pan 0.2 deg (between two samples of a 0.5 deg
    grid from 0) stands ``height`` closer: a vertical step."""
    rng = np.random.default_rng(seed)

    def range_of(d: np.ndarray) -> np.ndarray:
        far = 0.6 / d[:, 2]
        near = (0.6 - height) / d[:, 2]
        edge = np.tan(np.radians(0.2)) * (0.6 - height)
        return np.where(near * d[:, 0] > edge, near, far) + rng.normal(0, noise, len(d))

    return range_of


def request(scan: ScanCloud, margin: float = STEP / 2) -> SelectionRequest:
    origin = GridOrigin(float(scan.pan_deg.min()), float(scan.tilt_deg.min()))
    return SelectionRequest(origin, None, FINE, margin_deg=margin)


def planned_pan(selection) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Every planned fine pan angle, degrees (all rows)."""
    return np.concatenate(
        [np.repeat(w.window.pan_values(), w.window.n_rows) for w in selection.plan.windows]
    )


def selection_rows(rule, scan: ScanCloud):  # type: ignore[no-untyped-def]
    """The planned windows of ``rule`` on ``scan``."""
    return rule.select(scan, no_map(scan), request(scan)).plan.windows


def flagged_columns(scan: ScanCloud, options: dict[str, object]) -> set[int]:
    """Columns of the range image holding flagged samples (the middle row's)."""
    rule = make_strategy("refine_edges", {"range_noise_m": 0.0002, **options})
    image = range_image(scan)
    flagged, _ = rule.edge_cells(image)  # type: ignore[attr-defined]
    middle = image.shape[0] // 2
    return {int(c) for c in np.flatnonzero(flagged[middle])}


def test_a_low_step_is_a_crease_in_both_cells_and_a_peak_in_one() -> None:
    scan = grid_scan(raised(0.008), STEP)  # 8 mm over a 5.2 mm spacing: under the jump factor
    both = flagged_columns(scan, {})
    one = flagged_columns(scan, {"peak_creases": True})
    assert len(both) == 2
    assert max(both) - min(both) == 1
    assert len(one) == 1
    assert one <= both


def test_the_peak_cells_windows_still_cover_the_step() -> None:
    scan = grid_scan(raised(0.008), STEP)
    rule = make_strategy("refine_edges", {"range_noise_m": 0.0002, "peak_creases": True})
    pan = planned_pan(rule.select(scan, no_map(scan), request(scan)))
    # the step lies between the samples at pan 0 and 0.5: both lie within the windows
    assert pan.min() <= 0.0
    assert pan.max() >= STEP
    middle = [
        w.window.pan_values()
        for w in selection_rows(rule, scan)
        if w.window.tilt_min_deg <= 0 and w.window.tilt_max_deg >= 0
    ]
    # on the middle row: one cell plus half a cell each side, not two cells
    assert np.ptp(np.concatenate(middle)) <= 2 * STEP - FINE + 1e-9
