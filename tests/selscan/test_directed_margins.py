"""Directed margins: an edge cell is widened by the margin only toward the neighbour its cue
points at (a silhouette toward the miss, a lone crease along its bend, the near cell of a
one-sided crease pair toward the far ray), so a step is still covered with fewer fine rays."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.directed_margins import OFFSETS, crease_widening, directed_selection
from selscan.strategies.range_cues import RangeCueParams
from selscan.strategies.range_image import range_image
from selscan.strategies.scaled_creases import crease_directions

from test_refine_bands import half_wall  # isort: skip
from test_refine_edges import grid_scan, no_map, roof  # isort: skip
from test_refine_peaks import FINE, STEP, planned_pan, raised, request  # isort: skip

NOISE = {"range_noise_m": 0.0002}
ROW = st.lists(st.booleans(), min_size=12, max_size=12)
MARGIN = STEP / 2


def middle_row_pan(rule, scan: ScanCloud) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Planned fine pan angles on the windows that hold the middle tilt (0 deg)."""
    windows = rule.select(scan, no_map(scan), request(scan)).plan.windows
    middle = [w.window for w in windows if w.window.tilt_min_deg <= 0 <= w.window.tilt_max_deg]
    rows = [w.pan_values() for w in middle]
    return np.unique(np.round(np.concatenate(rows), 9))


def test_a_one_sided_step_crease_reaches_the_far_ray_and_no_further() -> None:
    scan = grid_scan(raised(0.008), STEP)  # near side right of pan 0.2: cells at 0 and 0.5
    rule = make_strategy("refine_edges", {**NOISE, "peak_creases": True, "directed_margin": True})
    pan = middle_row_pan(rule, scan)
    assert pan.min() == pytest.approx(0.0)  # the near cell (0.5) widened to the far ray
    # away from the step only the slack: 0.5 + 0.25 + one fine step, on the 0.1 deg grid
    assert pan.max() == pytest.approx(0.8)
    omni = make_strategy("refine_edges", {**NOISE, "peak_creases": True})
    assert pan.size < middle_row_pan(omni, scan).size


def test_a_two_sided_step_crease_keeps_both_cells_without_a_margin_between_them() -> None:
    scan = grid_scan(raised(0.008), STEP)
    rule = make_strategy("refine_edges", {**NOISE, "directed_margin": True})
    pan = middle_row_pan(rule, scan)
    # both cells (0 and 0.5), each widened by one fine step of slack: nothing beyond
    assert set(np.round(np.arange(0.0, STEP + 1e-9, FINE), 9)) <= set(pan)
    assert pan.min() >= -STEP / 2 - FINE - 1e-9
    assert pan.max() <= STEP + STEP / 2 + FINE + 1e-9
    assert pan.size < middle_row_pan(make_strategy("refine_edges", NOISE), scan).size


def test_a_lone_ridge_is_widened_along_its_bend_by_the_whole_margin() -> None:
    scan = grid_scan(roof(sigma=0.0002), STEP)  # ridge on the pan-0 rays: one column bends
    rule = make_strategy("refine_edges", {**NOISE, "directed_margin": True})
    pan = middle_row_pan(rule, scan)
    assert pan.min() == pytest.approx(-STEP / 2 - MARGIN)
    assert pan.max() == pytest.approx(STEP / 2 + MARGIN)


def test_a_silhouette_is_widened_toward_the_miss_only() -> None:
    scan = grid_scan(half_wall, STEP)
    rule = make_strategy("refine_edges", {**NOISE, "directed_margin": True})
    selection = rule.select(scan, no_map(scan), request(scan))
    pan = np.unique(np.round(planned_pan(selection), 9))
    last_hit = scan.pan_deg[np.isfinite(scan.range_m)].max()
    first_miss = scan.pan_deg[~np.isfinite(scan.range_m)].min()
    assert pan.max() == pytest.approx(first_miss)  # half a cell plus the margin
    # inward half a cell plus one fine step of slack, not the margin
    assert last_hit - STEP / 2 - FINE - 1e-9 <= pan.min() <= last_hit - STEP / 2 + 1e-9


def test_the_option_is_checked_and_refine_bands_refuses_it() -> None:
    with pytest.raises(ValueError, match="slack_steps"):
        make_strategy("refine_edges", {"directed_margin": True, "slack_steps": -1})
    with pytest.raises(ValueError, match="directed_margin"):
        make_strategy("refine_bands", {"directed_margin": True})


def test_off_by_default_the_plan_is_the_planners() -> None:
    scan = grid_scan(raised(0.008), STEP)
    plain = make_strategy("refine_edges", NOISE).select(scan, no_map(scan), request(scan))
    again = make_strategy("refine_edges", {**NOISE, "directed_margin": False})
    same = again.select(scan, no_map(scan), request(scan))
    assert [w.window for w in plain.plan.windows] == [w.window for w in same.plan.windows]


# --------------------------------------------------------------------------- properties


@st.composite
def block_worlds(draw: st.DrawFn) -> ScanCloud:
    """A 0.5 deg raster of a plate 0.6-0.7 m ahead with raised blocks and holes (misses)."""
    n = 13
    heights = draw(st.lists(st.sampled_from([0.0, 0.0, 0.004, 0.01, 0.03, np.nan]),
                            min_size=16, max_size=16))  # fmt: skip
    tilt_m = draw(st.floats(0.0, 0.4))
    noise = draw(st.sampled_from([0.0, 0.0002]))
    seed = draw(st.integers(0, 2**16))
    blocks = np.asarray(heights).reshape(4, 4)
    rng = np.random.default_rng(seed)

    def range_of(d: np.ndarray) -> np.ndarray:
        base = 0.6 / d[:, 2]
        x, y = base * d[:, 0], base * d[:, 1]
        i = np.clip(((y + 0.035) / 0.07 * 4).astype(int), 0, 3)
        j = np.clip(((x + 0.035) / 0.07 * 4).astype(int), 0, 3)
        h = blocks[i, j]
        r = (0.6 + tilt_m * y - np.nan_to_num(h)) / d[:, 2]
        return np.where(np.isnan(h), np.nan, r + rng.normal(0, noise, len(d)))

    return grid_scan(range_of, STEP, half=STEP * (n // 2))


def fine_positions(selection) -> set[tuple[float, float]]:  # type: ignore[no-untyped-def]
    out: set[tuple[float, float]] = set()
    for w in selection.plan.windows:
        for t in w.window.tilt_values():
            out |= {(round(float(p), 6), round(float(t), 6)) for p in w.window.pan_values()}
    return out


@settings(max_examples=40, deadline=None)
@given(block_worlds())
def test_one_sided_creases_are_a_subset_of_two_sided_ones(scan: ScanCloud) -> None:
    image = range_image(scan)
    params = RangeCueParams(range_noise_m=0.0002)
    both, _ = crease_directions(image, params)
    one, _ = crease_directions(image, params, peak_only=True)
    for d in both:
        assert not (one[d] & ~both[d]).any()
    one_rule = make_strategy("refine_edges", {**NOISE, "peak_creases": True})
    two_rule = make_strategy("refine_edges", NOISE)
    one_cells, _ = one_rule.edge_cells(image)  # type: ignore[attr-defined]
    two_cells, _ = two_rule.edge_cells(image)  # type: ignore[attr-defined]
    assert not (one_cells & ~two_cells).any()


@settings(max_examples=40, deadline=None)
@given(block_worlds(), st.booleans())
def test_directed_windows_hold_every_flagged_cell_and_lie_inside_the_all_round_ones(
    scan: ScanCloud, peak: bool
) -> None:
    image = range_image(scan)
    rule = make_strategy("refine_edges", {**NOISE, "peak_creases": peak, "directed_margin": True})
    flagged, info = rule.edge_cells(image)  # type: ignore[attr-defined]
    edge, _ = rule.edge_widening(image)  # type: ignore[attr-defined]
    assert np.array_equal(flagged, edge)  # the same edge cells, planned another way
    req = request(scan)
    directed = fine_positions(rule.select(scan, no_map(scan), req))
    everywhere = {o: np.ones(image.shape, dtype=bool) for o in OFFSETS}
    all_round = directed_selection(scan, image, flagged, edge, everywhere, req, info)
    assert directed <= fine_positions(all_round)
    ids = image.sample_id[flagged & image.measured]
    poses = zip(scan.pan_deg[ids], scan.tilt_deg[ids], strict=True)
    assert {(round(float(p), 6), round(float(t), 6)) for p, t in poses} <= directed


@settings(max_examples=60, deadline=None)
@given(ROW, ROW)
def test_crease_widening_points_only_at_dropped_partners_or_along_a_lone_bend(
    creased_row: list[bool], kept_share: list[bool]
) -> None:
    creased = np.asarray(creased_row)[None, :].repeat(3, axis=0)
    kept = creased & np.asarray(kept_share)[None, :]
    zero = np.zeros_like(creased)
    raw = {(0, 1): creased, (1, 0): zero, (1, 1): zero, (1, -1): zero}
    keep = {(0, 1): kept, (1, 0): zero, (1, 1): zero, (1, -1): zero}
    widen = crease_widening(raw, keep)
    for o in OFFSETS:
        if o not in ((0, 1), (0, -1)):
            assert not widen[o].any()  # no crease along other directions: no widening there
    for o in ((0, 1), (0, -1)):
        assert not (widen[o] & ~kept).any()  # only kept cells widen
        ahead = np.roll(creased, -o[1], axis=1)
        if o[1] > 0:
            ahead[:, -1] = False
        else:
            ahead[:, 0] = False
        ahead_kept = np.roll(kept, -o[1], axis=1)
        partner_kept = ahead & ahead_kept
        # never toward a partner that is itself flagged (the two cells already meet)
        assert not (widen[o] & partner_kept).any()
