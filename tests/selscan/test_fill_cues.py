"""The second pass's ``"cues"`` form: the rows between the first pass's are wanted only where
the first pass's rows show an edge, a crease, a thin part or a gap, never across a smooth
surface, and never where the ``"returns"`` form would not shoot."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan import fill_cues
from selscan.coarse_fill import every_row_between, fill_grid, fill_rows, first_pass
from selscan.fill_cues import FillCues, cue_rows, fill_cues_for, first_pass_cells
from selscan.geometry import points_from_polar
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.range_cues import RangeCueParams
from selscan.windows import ScanWindow

RES = 185.1428 / 3600
STEP = 10 * RES  # the coarse step: 10 head positions, 0.514 deg
#: Range of a shot: (pan deg, tilt deg) arrays -> metres, NaN for a miss.
Scene = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _window(cols: int, rows: int, k: int = 5) -> ScanWindow:
    """A coarse window of ``cols`` x ``rows`` cells centred on the axis, its rows shot every
    ``STEP / k``."""
    return ScanWindow(
        -(cols // 2) * STEP, (cols - 1 - cols // 2) * STEP, -(rows // 2) * STEP,
        (rows - 1 - rows // 2) * STEP, STEP / k, STEP,
    )  # fmt: skip


def _first(window: ScanWindow, scene: Scene) -> ScanCloud:
    """The first pass of ``scene`` as shot, every shot of its rows."""
    one = first_pass(window)
    assert one is not None
    pan, tilt = np.meshgrid(one.pan_values(), one.tilt_values())
    return _cloud(window, pan.ravel(), tilt.ravel(), scene(pan.ravel(), tilt.ravel()))


def _cloud(window: ScanWindow, pan: np.ndarray, tilt: np.ndarray, rng: np.ndarray) -> ScanCloud:
    points = points_from_polar(pan, tilt, rng).reshape(-1, 3)
    return ScanCloud(window.pan_step_deg, pan, tilt, rng, points, 2 * window.tilt_step_deg)


def _cue_rows(window: ScanWindow, first: ScanCloud) -> list[ScanWindow]:
    return cue_rows(window, STEP, first, FillCues())


def _wall(distance: float) -> Scene:
    """A frontal wall ``z = distance`` filling the view."""

    def rng(pan: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        return distance / (np.cos(np.radians(tilt)) * np.cos(np.radians(pan)))

    return rng


def _inside(scene: Scene, pan_lo: float, pan_hi: float, tilt_lo: float, tilt_hi: float) -> Scene:
    """``scene`` seen only inside a pan/tilt box (a panel against empty space)."""

    def rng(pan: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        out = scene(pan, tilt)
        box = (pan >= pan_lo) & (pan <= pan_hi) & (tilt >= tilt_lo) & (tilt <= tilt_hi)
        return np.where(box, out, np.nan)

    return rng


def _shot_cells(rows: list[ScanWindow], window: ScanWindow) -> set[tuple[int, int]]:
    """(row, coarse column) of every pose of ``rows`` that lies on a coarse column."""
    out = set()
    for w in rows:
        for t in w.tilt_values():
            for p in w.pan_values():
                c = (p - window.pan_min_deg) / STEP
                if abs(c - round(c)) < 1e-6:
                    out.add((round((t - window.tilt_min_deg) / STEP), round(c)))
    return out


def test_a_smooth_panel_gets_the_rows_between_only_along_its_outline():
    window = _window(40, 31)
    scene = _inside(_wall(0.6), -7.0, 7.0, -5.0, 5.0)
    first = _first(window, scene)
    shot = _shot_cells(_cue_rows(window, first), window)
    returns = _shot_cells(
        fill_rows(window, STEP, first.pan_deg, first.tilt_deg, first.valid), window
    )
    assert shot < returns
    col = lambda pan: (pan - window.pan_min_deg) / STEP  # noqa: E731
    row = lambda tilt: (tilt - window.tilt_min_deg) / STEP  # noqa: E731
    inside = {
        (r, c)
        for r, c in returns
        if col(-7.0) + 2 < c < col(7.0) - 2 and row(-5.0) + 2 < r < row(5.0) - 2
    }
    assert inside
    assert not inside & shot
    # Along the panel's left and right edges every row between is shot.
    for r in range(1, window.n_rows, 2):
        if row(-5.0) + 1 < r < row(5.0) - 1:
            assert (r, int(np.ceil(col(-7.0)))) in shot
            assert (r, int(np.floor(col(7.0)))) in shot


def test_a_crease_gets_the_rows_between_along_it_and_a_plane_none():
    window = _window(30, 21)

    def wedge(pan: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        # Two planes meeting at x = 0 (a vertical ridge 45 deg each side), 0.6 m away.
        d = np.stack(
            [
                np.cos(np.radians(tilt)) * np.sin(np.radians(pan)),
                np.sin(np.radians(tilt)),
                np.cos(np.radians(tilt)) * np.cos(np.radians(pan)),
            ]
        )
        # Plane z + |x| = 0.6 on each side: t (d_z + sign(d_x) d_x) = 0.6.
        return 0.6 / (d[2] + np.abs(d[0]))

    rows = _cue_rows(window, _first(window, wedge))
    shot = _shot_cells(rows, window)
    ridge = round(-window.pan_min_deg / STEP)
    assert shot, "the ridge wants the rows between"
    # Two cells each side: the noise-safe baseline at the first pass's half crease angle is
    # two cells long, so it straddles the ridge from two cells away; one more grown each side.
    assert all(abs(c - ridge) <= 3 for _, c in shot)
    assert {r for r, _ in shot} == set(range(1, window.n_rows, 2))  # along the whole ridge
    # A plane filling the view is smooth everywhere: nothing between.
    assert _cue_rows(window, _first(window, _wall(0.6))) == []


def test_a_depth_step_gets_the_rows_between_beside_it():
    window = _window(30, 21)

    def step(pan: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        return np.where(pan > 2.0, _wall(0.65)(pan, tilt), _wall(0.6)(pan, tilt))

    shot = _shot_cells(_cue_rows(window, _first(window, step)), window)
    edge = (2.0 - window.pan_min_deg) / STEP
    assert shot
    assert all(abs(c - edge) <= 2.5 for _, c in shot)


def test_a_frames_opening_gets_the_rows_between_for_what_may_lie_inside():
    # A frame: a wall with a hole in it. The hole's inside is a gap of the first pass's rows;
    # a bar between two rows would lie there, so the rows between cross it.
    window = _window(30, 21)
    wall = _wall(0.6)

    def frame(pan: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        hole = (np.abs(pan) < 4.0) & (np.abs(tilt) < 3.0)
        return np.where(hole, np.nan, wall(pan, tilt))

    shot = _shot_cells(_cue_rows(window, _first(window, frame)), window)
    centre_row = window.n_rows // 2 | 1
    centre_col = round(-window.pan_min_deg / STEP)
    assert (centre_row, centre_col) in shot


def test_a_thin_bar_between_the_grids_columns_gets_the_rows_between():
    # A vertical bar narrower than a coarse step, between two of the grid's columns: only the
    # rows' shots at the fine pan step see it.
    window = _window(30, 21)
    bar_at = window.pan_min_deg + 12.5 * STEP

    def bar(pan: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        on = np.abs(pan - bar_at) < 0.15 * STEP
        return np.where(on, _wall(0.6)(pan, tilt), np.nan)

    first = _first(window, bar)
    on_grid = np.abs((first.pan_deg - window.pan_min_deg) / STEP % 1) < 1e-6
    assert not first.valid[on_grid].any()  # the grid's columns see nothing
    shot = _shot_cells(_cue_rows(window, first), window)
    assert {c for _, c in shot} >= {12, 13}


@settings(max_examples=60, deadline=None)
@given(
    cols=st.integers(3, 25),
    rows=st.integers(3, 15),
    k=st.sampled_from([1, 2, 5]),
    data=st.data(),
)
def test_the_cue_rows_are_never_more_than_the_returns_rows(cols: int, rows: int, k: int, data):
    window = _window(cols, rows, k)
    one = first_pass(window)
    assert one is not None
    pan, tilt = np.meshgrid(one.pan_values(), one.tilt_values())
    n = pan.size
    hit = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    depth = np.array(data.draw(st.lists(st.floats(0.3, 3.0), min_size=n, max_size=n)))
    rng = np.where(hit, depth, np.nan)
    first = _cloud(window, pan.ravel(), tilt.ravel(), rng)
    wanted = _cue_rows(window, first)
    grid = fill_grid(window)
    poses = {tuple(p) for p in grid.cells(wanted)} if wanted else set()
    returns = fill_rows(window, STEP, pan.ravel(), tilt.ravel(), hit)
    assert poses <= ({tuple(p) for p in grid.cells(returns)} if returns else set())
    assert poses <= {tuple(p) for p in grid.cells([every_row_between(window)])}
    assert sum(w.n_points for w in wanted) == len(poses)  # each pose once
    for w in wanted:
        assert w.n_rows == 1
        assert np.isclose(w.pan_step_deg, window.pan_step_deg)
    assert _cue_rows(window, first) == wanted  # a resume plans the same rows


def test_the_cells_lie_on_the_first_pass_rows_only():
    window = _window(20, 9)
    cells = first_pass_cells(
        window, STEP, _first(window, _inside(_wall(0.6), -3, 3, -1, 1)), FillCues()
    )
    assert cells.shape == (9, 20)
    assert not cells[1::2].any()
    assert cells[::2].any()


def test_an_edge_rule_lends_its_thresholds_and_other_rules_read_every_row():
    cues = fill_cues_for(make_strategy("refine_edges", {"crease_deg": 20.0, "max_scale": 2}))
    assert cues is not None
    assert cues.params.crease_deg == 20.0
    assert cues.max_scale == 2
    assert fill_cues_for(make_strategy("refine_edges", {})) == FillCues()
    edges = fill_cues_for(make_strategy("range_edges", {"jump_factor": 5.0}))
    assert edges is not None
    assert edges.params == RangeCueParams(jump_factor=5.0)
    assert fill_cues_for(make_strategy("refine_bands", {"curvature": False})) is not None
    # A curvature cue reads 5 x 5 cells of the whole grid, a map rule a map of every return.
    for name in ("refine_curvature", "refine_bands", "gng_curvature", "gng_edges", "paper"):
        assert fill_cues_for(make_strategy(name, {})) is None, name


def test_bad_inputs_are_refused():
    window = _window(10, 5)
    first = _first(window, _wall(0.6))
    with pytest.raises(ValueError, match="whole multiple"):
        cue_rows(window, STEP * 0.7, first, FillCues())
    pan = first.pan_deg.copy()
    pan[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        cue_rows(window, STEP, dataclasses.replace(first, pan_deg=pan), FillCues())
    with pytest.raises(ValueError, match="max_scale"):
        FillCues(max_scale=0)
    empty = np.zeros(0)
    assert _cue_rows(window, _cloud(window, empty, empty, empty)) == []


def _columns_by_row(rows: list[ScanWindow], window: ScanWindow) -> dict[int, set[int]]:
    out: dict[int, set[int]] = {}
    for r, c in _shot_cells(rows, window):
        out.setdefault(r, set()).add(c)
    return out


def test_a_step_wants_its_two_cells_and_one_column_each_side_in_every_row_between():
    # A depth step between coarse columns 12 and 13 flags both (the pair's cells); the rows
    # between take them and one column each way, no more.
    window = _window(30, 11)
    at = window.pan_min_deg + 12.5 * STEP

    def step(pan: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        return np.where(pan > at, _wall(0.7)(pan, tilt), _wall(0.6)(pan, tilt))

    columns = _columns_by_row(_cue_rows(window, _first(window, step)), window)
    assert set(columns) == set(range(1, window.n_rows, 2))
    for r, cols in columns.items():
        assert cols == {11, 12, 13, 14}, r


def test_a_panels_top_edge_wants_the_rows_above_and_below_it():
    # The panel's top first-pass row holds its silhouette (a return under a miss): the row
    # between above it and the one below both cross the whole edge.
    window = _window(30, 21)
    top = window.tilt_min_deg + 12 * STEP  # first-pass row 12 is the panel's top row
    scene = _inside(_wall(0.6), -4.0, 4.0, -20.0, top + 0.3 * STEP)
    columns = _columns_by_row(_cue_rows(window, _first(window, scene)), window)
    left = int(np.ceil((-4.0 - window.pan_min_deg) / STEP))
    right = int(np.floor((4.0 - window.pan_min_deg) / STEP))
    for r in (11, 13):
        assert set(range(left, right + 1)) <= columns.get(r, set()), r


def test_a_crease_along_the_rows_between_two_first_pass_rows_is_read_at_half_its_angle(
    monkeypatch: pytest.MonkeyPatch,
):
    # A horizontal ridge (two planes meeting at 50 deg of bend) midway between two first-pass
    # rows bends each of them by about 25 deg: under the rule's 35, over half of it.
    window = _window(20, 21)
    ridge_tilt = window.tilt_min_deg + 11 * STEP  # between first-pass rows 10 and 12
    slope = np.tan(np.radians(25.0))
    y0 = 0.6 * np.tan(np.radians(ridge_tilt))

    def ridge(pan: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        ct, st_, cp = np.cos(np.radians(tilt)), np.sin(np.radians(tilt)), np.cos(np.radians(pan))
        above = (0.6 + slope * y0) / (ct * cp + slope * st_)
        below = (0.6 - slope * y0) / (ct * cp - slope * st_)
        return np.where(above * st_ >= y0, above, below)

    first = _first(window, ridge)
    rows = {r for r, _ in _shot_cells(_cue_rows(window, first), window)}
    assert {9, 11, 13} <= rows
    monkeypatch.setattr(fill_cues, "CREASE_SHARE", 1.0)
    assert not {r for r, _ in _shot_cells(_cue_rows(window, first), window)} & {11}
