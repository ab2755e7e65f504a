"""Probe columns through the gaps of the coarse rows (``selscan.gap_probes``), the hidden parts
they find (``selscan.strategies.hidden_parts``), and what the rules rescan for them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan.coarse_fill import check_second_pass, every_row_between
from selscan.gap_probes import check_probe, interior_misses, probe_columns
from selscan.geometry import points_from_polar
from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization
from selscan.planning import GridOrigin
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.base import MapModel, SelectionRequest
from selscan.strategies.hidden_parts import hidden_cells
from selscan.strategies.range_image import range_image
from selscan.windows import ColumnWindow, ScanWindow

STEP = 0.5  # the coarse grid's step, both axes
FINE = 0.1
GRID = ScanWindow(0.0, 20 * STEP, 0.0, 10 * STEP, STEP, STEP)  # 21 columns, 11 rows


def frame(h: int = 11, w: int = 21) -> np.ndarray:
    """Range per grid cell (NaN: a miss): two posts (columns 2 and 17) and two rails (rows 0
    and 10) at 1 m; inside them nothing the grid's rows hit."""
    range_m = np.full((h, w), np.nan)
    range_m[:, [2, 17]] = 1.0
    range_m[[0, h - 1], 2:18] = 1.0
    return range_m


def cloud_of(range_m: np.ndarray, rows: list[int] | None = None) -> ScanCloud:
    """The grid's samples of ``rows`` (default all), row by row."""
    h, w = range_m.shape
    rows = list(range(h)) if rows is None else rows
    pan = np.concatenate([np.arange(w) * STEP for _ in rows])
    tilt = np.concatenate([np.full(w, r * STEP) for r in rows])
    rng_m = np.concatenate([range_m[r] for r in rows])
    return ScanCloud(STEP, pan, tilt, rng_m, points_from_polar(pan, tilt, rng_m), STEP)


def shots_of(cloud: ScanCloud) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return cloud.pan_deg, cloud.tilt_deg, cloud.valid


def probes_at(pan: float, tilts: list[float]) -> ScanCloud:
    """A probe column's returns at ``tilts`` (degrees), 1 m away."""
    t = np.asarray(tilts, dtype=np.float64)
    p = np.full(t.shape, pan)
    rng_m = np.ones(t.shape)
    return ScanCloud(FINE, p, t, rng_m, points_from_polar(p, t, rng_m), FINE)


def no_map() -> MapModel:
    nm = NeuralMap(np.zeros((0, 3)), np.zeros((0, 2), np.int64), np.zeros(0, np.int64),
                   np.zeros(0), 0, 0.0, 0.0, "none")  # fmt: skip
    return MapModel(nm, Normalization(np.zeros(3), np.ones(3)), np.zeros(0, np.int64))


def test_interior_misses_are_the_misses_between_returns_along_a_row() -> None:
    hit = np.array([[False, True, False, False, True, False]])
    measured = np.array([[True, True, True, False, True, True]])
    inside = interior_misses(hit, measured)
    assert inside.tolist() == [[False, False, True, False, False, False]]  # not the unmeasured


def test_a_frame_seen_by_every_other_row_gets_columns_across_its_gap() -> None:
    first = cloud_of(frame(), rows=[0, 2, 4, 6, 8, 10])  # the first pass: every other row
    columns = probe_columns(GRID, shots_of(first), FINE, FINE)
    # The gap spans columns 3-16 (14 > 8): a column every 8 from the fourth, on grid columns.
    assert [c.pan_min_deg for c in columns] == [7 * STEP, 15 * STEP]
    for c in columns:
        assert isinstance(c, ColumnWindow)
        assert c.n_cols == 1
        assert (c.tilt_min_deg, c.tilt_max_deg) == (0.0, 10 * STEP)  # rail to rail
        assert c.tilt_step_deg == FINE
        assert check_probe(c, GRID, FINE, FINE) is None
    # A gap narrower than the spacing gets one column at its middle.
    narrow = frame()
    narrow[:, 8] = 1.0  # a spindle: gaps 3-7 and 9-16
    middles = probe_columns(GRID, shots_of(cloud_of(narrow, [0, 2, 4, 6, 8, 10])), FINE, FINE)
    assert [c.pan_min_deg for c in middles] == [5 * STEP, 13 * STEP]
    # Fine steps that do not divide the coarse one: on the fine grid, the ends rounded inward.
    odd = probe_columns(GRID, shots_of(first), 0.3, 0.3)
    assert len(odd) == 2
    for c in odd:
        assert check_probe(c, GRID, 0.3, 0.3) is None
        assert c.tilt_min_deg >= 0.0
        assert c.tilt_max_deg <= 10 * STEP


def test_solids_and_open_misses_get_no_column() -> None:
    solid = np.ones((11, 21))
    assert probe_columns(GRID, shots_of(cloud_of(solid)), FINE, FINE) == ()
    open_sides = np.full((11, 21), np.nan)
    open_sides[:, 5:9] = 1.0  # misses only beside the object, none between two returns
    assert probe_columns(GRID, shots_of(cloud_of(open_sides)), FINE, FINE) == ()
    empty = np.zeros(0)
    assert probe_columns(GRID, (empty, empty, empty.astype(bool)), FINE, FINE) == ()
    with pytest.raises(ValueError, match="at least 1"):
        probe_columns(GRID, shots_of(cloud_of(solid)), FINE, FINE, spacing=0)


def test_a_stored_second_pass_may_hold_probe_columns_and_nothing_else_of_their_kind() -> None:
    window = ScanWindow(0.0, 20 * STEP, 0.0, 10 * STEP, FINE, STEP)  # dense rows
    good = ColumnWindow(7 * STEP, 7 * STEP, 0.0, 10 * STEP, FINE, FINE)
    check_second_pass(window, [every_row_between(window), good], (FINE, FINE))
    bad = {
        "off the fine grid": ColumnWindow(0.33, 0.33, 0.0, 10 * STEP, FINE, FINE),
        "outside": ColumnWindow(7 * STEP, 7 * STEP, 0.0, 12 * STEP, FINE, FINE),
        "tilt step": ColumnWindow(7 * STEP, 7 * STEP, 0.0, 10 * STEP, FINE, 0.3),
        "one column": ColumnWindow(1.0, 2.0, 0.0, 10 * STEP, FINE, FINE),
        "a row": ScanWindow(7 * STEP, 7 * STEP, 0.0, 10 * STEP, FINE, FINE),
    }
    for what, column in bad.items():
        if column.by_columns:
            assert check_probe(column, window, FINE, FINE) is not None, what
        with pytest.raises(ValueError, match="raster 2 of the second pass"):
            check_second_pass(window, [every_row_between(window), column], (FINE, FINE))


def test_a_probe_return_between_two_rows_that_missed_flags_the_nearer_rows_gap() -> None:
    image = range_image(cloud_of(frame()))
    # A rung at tilt 3.4 steps: between rows 3 and 4, nearer 3, seen by the column at 7.
    flagged = hidden_cells(image, probes_at(7 * STEP, [3.4 * STEP]))
    assert np.argwhere(flagged).tolist() == [[3, c] for c in range(3, 17)]
    # Returns on a row, or where a row returned, are the rows' to see.
    assert not hidden_cells(image, probes_at(7 * STEP, [3.0 * STEP, 4.05 * STEP])).any()
    assert not hidden_cells(image, probes_at(2 * STEP, [3.4 * STEP])).any()  # the post
    assert not hidden_cells(image, probes_at(7 * STEP, [])).any()


def test_with_a_row_left_unmeasured_the_nearest_measured_row_takes_the_flag() -> None:
    # Rows 0, 2, 4, ... in full; row 3 shot only near the posts (a second pass's fill).
    range_m = frame()
    cloud = cloud_of(range_m)
    keep = ~((np.isclose(cloud.tilt_deg, 3 * STEP)) & (cloud.pan_deg > 4 * STEP))
    image = range_image(cloud.subset(keep))
    assert image.measured[3, 3]
    assert not image.measured[3, 7]
    flagged = hidden_cells(image, probes_at(7 * STEP, [3.3 * STEP]))
    assert np.argwhere(flagged).tolist() == [[4, c] for c in range(3, 17)]  # row 4 it is
    # Where row 3 was shot, the nearer row takes it.
    flagged = hidden_cells(image, probes_at(3 * STEP, [3.3 * STEP]))
    assert np.argwhere(flagged).tolist() == [[3, 3], [3, 4]]  # row 3's run of misses


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1.0, 11.0), max_size=12),
    st.lists(st.integers(0, 20), min_size=1, max_size=6),
)
def test_hidden_cells_are_measured_misses_near_an_off_row_return(
    tilts: list[float], pans: list[int]
) -> None:
    image = range_image(cloud_of(frame()))
    n = min(len(tilts), len(pans))
    probes = ScanCloud(FINE, np.array([pans[i % len(pans)] * STEP for i in range(len(tilts))]),
                       np.asarray(tilts) * STEP, np.ones(len(tilts)),
                       points_from_polar(np.array([pans[i % len(pans)] * STEP
                                                   for i in range(len(tilts))]),
                                         np.asarray(tilts) * STEP, np.ones(len(tilts))),
                       FINE) if n else probes_at(0.0, [])  # fmt: skip
    flagged = hidden_cells(image, probes)
    assert not (flagged & image.hit).any()
    assert not (flagged & ~image.measured).any()
    off_row = [t for t in tilts if abs(t - round(t)) > 0.15]
    for r in np.unique(np.nonzero(flagged)[0]):
        assert any(abs(r - t) <= 1.0 for t in off_row)


def test_the_rules_rescan_a_hidden_part_when_the_request_brings_the_probes() -> None:
    grid = cloud_of(frame())
    probes = probes_at(7 * STEP, [3.4 * STEP])
    origin = GridOrigin(0.0, 0.0)
    with_probes = SelectionRequest(origin, None, FINE, STEP / 2, probe_shots=probes)
    without = SelectionRequest(origin, None, FINE, STEP / 2)

    def covers(plan_windows: object, pan: float, tilt: float) -> bool:
        return any(
            w.window.pan_min_deg - 1e-9 <= pan <= w.window.pan_max_deg + 1e-9
            and w.window.tilt_min_deg - 1e-9 <= tilt <= w.window.tilt_max_deg + 1e-9
            for w in plan_windows  # type: ignore[attr-defined]
        )

    rung = (10 * STEP, 3.4 * STEP)  # the middle of the rung, far from the posts' windows
    rule = make_strategy("refine_edges")
    chosen = rule.select(grid, no_map(), with_probes)
    assert chosen.info["cues"]["hidden"] == 14
    assert covers(chosen.plan.windows, *rung)
    assert not covers(rule.select(grid, no_map(), without).plan.windows, *rung)
    off = make_strategy("refine_edges", {"hidden_parts": False})
    assert not covers(off.select(grid, no_map(), with_probes).plan.windows, *rung)
    for name in ("refine_curvature", "gng_curvature", "refine_bands"):
        found = make_strategy(name).select(grid, no_map(), with_probes).plan.windows
        assert covers(found, *rung), name


def test_a_fence_of_bars_gets_no_column_and_wide_gaps_share_a_capped_sweep() -> None:
    fence = np.full((11, 21), np.nan)
    fence[:, ::2] = 1.0  # a bar on every other column: gaps one column wide
    assert probe_columns(GRID, shots_of(cloud_of(fence, [0, 2, 4, 6, 8, 10])), FINE, FINE) == ()
    # Three gaps three columns wide and one seven wide: one column each, 5 deg apiece; the six
    # rows swept 6 x 10 deg, so a quarter of that (15 deg) holds three: the widest, then the
    # first two of the equal ones.
    gaps = np.full((11, 21), np.nan)
    gaps[:, [0, 4, 8, 12, 16, 20]] = 1.0
    gaps[:, 16] = np.nan  # one gap seven wide at the right: 13-19
    columns = probe_columns(GRID, shots_of(cloud_of(gaps, [0, 2, 4, 6, 8, 10])), FINE, FINE)
    swept = sum(c.tilt_max_deg - c.tilt_min_deg for c in columns)
    assert swept <= 0.25 * 6 * 20 * STEP + 1e-9
    assert [c.pan_min_deg for c in columns] == [2 * STEP, 6 * STEP, 16 * STEP]
    unlimited = probe_columns(
        GRID, shots_of(cloud_of(gaps, [0, 2, 4, 6, 8, 10])), FINE, FINE, sweep_share=1.0
    )
    assert len(unlimited) == 4


def test_two_gaps_above_each_other_make_one_sweep_of_their_column() -> None:
    range_m = frame()
    range_m[6, 2:18] = 1.0  # a rail across the middle: two gaps, one above the other
    columns = probe_columns(GRID, shots_of(cloud_of(range_m, [0, 2, 4, 6, 8, 10])), FINE, FINE)
    assert len({c.pan_min_deg for c in columns}) == len(columns)  # one sweep per column
    poses = [(c.pan_min_deg, t) for c in columns for t in np.round(c.tilt_values(), 9)]
    assert len(set(poses)) == len(poses)
    window = ScanWindow(0.0, 20 * STEP, 0.0, 10 * STEP, FINE, STEP)
    check_second_pass(window, list(columns), (FINE, FINE))
    top = ColumnWindow(7 * STEP, 7 * STEP, 0.0, 6 * STEP, FINE, FINE)
    bottom = ColumnWindow(7 * STEP, 7 * STEP, 6 * STEP, 10 * STEP, FINE, FINE)
    with pytest.raises(ValueError, match="shoot the same poses"):
        check_second_pass(window, [top, bottom], (FINE, FINE))
