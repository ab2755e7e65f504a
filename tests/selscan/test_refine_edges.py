"""``refine_edges``: noise-safe crease baselines, the same cells as ``range_edges`` on a coarse
scan, creases still found on a fine level's cloud, and a two-level plan on one real scan."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from selscan.geometry import beam_directions
from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization
from selscan.planning import GridOrigin
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.base import MapModel, SelectionRequest
from selscan.strategies.range_cues import RangeCueParams, range_cues
from selscan.strategies.range_image import range_image
from selscan.strategies.refine_edges import RefineEdgesStrategy
from selscan.strategies.scaled_creases import baseline_scale, scaled_crease_cells

RangeOf = Callable[[np.ndarray], np.ndarray]


def grid_scan(range_of: RangeOf, step: float, half: float = 6.0) -> ScanCloud:
    """A raster of ``step`` over +-``half`` deg of a world given as ray -> range."""
    v = np.arange(-half, half + step / 2, step)
    pp, tt = np.meshgrid(v, v)
    d = beam_directions(pp.ravel(), tt.ravel())
    r = range_of(d)
    return ScanCloud(step, pp.ravel(), tt.ravel(), r, r[:, None] * d)


def roof(slope: float = 0.8, seed: int = 0, sigma: float = 0.0005) -> RangeOf:
    """Two faces meeting in a vertical crease at x = 0, 0.6 m ahead, with range noise."""
    rng = np.random.default_rng(seed)
    return lambda d: 0.6 / (d[:, 2] - slope * np.abs(d[:, 0])) + rng.normal(0, sigma, len(d))


def wall(seed: int = 0, sigma: float = 0.0005) -> RangeOf:
    rng = np.random.default_rng(seed)
    return lambda d: 0.6 / d[:, 2] + rng.normal(0, sigma, len(d))


def no_map(scan: ScanCloud) -> MapModel:
    nm = NeuralMap(np.zeros((0, 3)), np.zeros((0, 2), np.int64), np.zeros(0, np.int64),
                   np.zeros(0), 0, 0.0, 0.0, "none")  # fmt: skip
    return MapModel(nm, Normalization(np.zeros(3), np.ones(3)), np.zeros(0, np.int64))


def request(scan: ScanCloud, fine: float) -> SelectionRequest:
    origin = GridOrigin(float(scan.pan_deg.min()), float(scan.tilt_deg.min()))
    return SelectionRequest(origin, None, fine, margin_deg=scan.step_deg / 2)


def test_registered_and_bad_options_are_named():
    assert make_strategy("refine_edges").name == "refine_edges"
    with pytest.raises(ValueError, match="max_scale"):
        make_strategy("refine_edges", {"max_scale": 0})
    with pytest.raises(ValueError, match="crease_deg"):
        make_strategy("refine_edges", {"crease_deg": 0})
    with pytest.raises(ValueError, match="bad options"):
        make_strategy("refine_edges", {"bogus": 1})


def test_the_baseline_is_one_cell_on_a_coarse_scan_and_longer_on_a_fine_one():
    params = RangeCueParams()
    coarse = range_image(grid_scan(wall(), 0.5))
    fine = range_image(grid_scan(wall(), 0.1, half=2.0))
    assert set(np.unique(baseline_scale(coarse, params, 0, 1, 8))) == {1}
    k = baseline_scale(fine, params, 0, 1, 8)
    assert k.min() >= 3
    # the chosen baseline brings the noise's bend (x noise_factor) under crease_deg
    spacing = fine.range_m * fine.offset_rad(0, 1) * k
    bend = np.degrees(params.noise_factor * math.sqrt(6) * params.range_noise_m / spacing)
    assert bend.max() <= params.crease_deg + 1e-9
    assert set(np.unique(baseline_scale(fine, params, 0, 1, 2))) == {2}  # capped


def test_on_a_coarse_scan_it_flags_what_range_edges_flags():
    scan = grid_scan(roof(), 0.5)
    req = request(scan, 0.1)
    mine = RefineEdgesStrategy().select(scan, no_map(scan), req)
    theirs = make_strategy("range_edges").select(scan, no_map(scan), req)
    assert mine.plan.windows == theirs.plan.windows
    assert mine.info["crease_baseline_cells"] == 1


def test_on_a_fine_level_it_still_finds_the_crease_and_only_near_it():
    scan = grid_scan(roof(), 0.1, half=2.0)
    image = range_image(scan)
    plain = range_cues(image)
    assert not plain.crease.any()  # the noise threshold blinds the plain cue at 1 mm spacing
    cells, k = scaled_crease_cells(image, RangeCueParams(), max_scale=8)
    assert k >= 3
    centre = int(np.argmin(np.abs(np.unique(scan.pan_deg))))  # column of pan 0
    assert cells[:, centre].mean() > 0.9, "the crease is missed"
    far = np.abs(np.arange(cells.shape[1]) - centre) > k  # outside a band of the baseline
    assert cells[:, far].sum() <= 0.02 * cells.sum(), np.flatnonzero(cells.any(axis=0))
    assert cells.mean() < 0.5


def test_a_noisy_flat_wall_on_a_fine_level_gets_almost_nothing():
    scan = grid_scan(wall(seed=3), 0.1, half=2.0)
    cells, _ = scaled_crease_cells(range_image(scan), RangeCueParams(), max_scale=8)
    assert cells.mean() < 0.01


# --------------------------------------------------------------------------- one real scan


def test_two_levels_beat_uniform_at_equal_points_on_the_figurine():
    """Coarse 0.51 deg, then ``refine_edges`` twice (0.21 deg on the coarse cells, 0.10 deg on
    the first level's cells), on the emulated figurine, against the smallest uniform raster of
    the same window with at least as many points, scored on the figurine's ground truth.
    Measured: 7,073 points at 76.2 % feature completeness (tau = 0.25 % D) against 8,676 at
    69.1 %, with 54 % of the dense raster's points."""
    from drivers.registry import create_driver
    from selscan.evaluation import GroundTruth, evaluate_cloud
    from selscan.geometry import points_from_polar, polar_from_points
    from selscan.merge import merge_clouds
    from selscan.windows import ScanWindow
    from sim_device.scenes import build_scene
    from sim_device.urlhandler import register_url_handler

    register_url_handler()
    res = 185.1428 / 3600  # the emulated head's axis resolution: steps of whole positions
    coarse_step, steps, margins = 10 * res, (4 * res, 2 * res), (5 * res, 4 * res)
    mesh = build_scene("figurine")
    pan, tilt, _ = polar_from_points(np.asarray(mesh.vertices, dtype=np.float64))
    box = [coarse_step * (math.floor(a.min() / coarse_step) - 2) for a in (pan, tilt)]
    top = [coarse_step * (math.ceil(a.max() / coarse_step) + 2) for a in (pan, tilt)]
    driver = create_driver("serial", "scansim://?scene=figurine&seed=7&noise=0.2,0")
    driver.open()

    def raster(window: ScanWindow) -> ScanCloud:
        blocks = list(driver.raster(window))
        p, t, r = (np.concatenate([getattr(b, k) for b in blocks]).astype(np.float64)
                   for k in ("pan_deg", "tilt_deg", "range_m"))  # fmt: skip
        return ScanCloud(window.pan_step_deg, p, t, r, points_from_polar(p, t, r).reshape(-1, 3))

    try:
        whole = ScanWindow.square((box[0], top[0]), (box[1], top[1]), coarse_step)
        source = raster(whole)
        parts = [source.at_level(0, -1, ())]
        origin = GridOrigin(float(source.pan_deg.min()), float(source.tilt_deg.min()))
        rule = RefineEdgesStrategy()
        for level, (step, margin) in enumerate(zip(steps, margins, strict=True), start=1):
            req = SelectionRequest(origin, None, step, margin, 4)
            windows = [w.window for w in rule.select(source, no_map(source), req).plan.windows]
            clouds = [raster(w) for w in windows]
            parts += [c.at_level(level, 0, (w,))
                      for c, w in zip(clouds, windows, strict=True)]  # fmt: skip
            source = ScanCloud(step, *(np.concatenate([getattr(c, k) for c in clouds])
                               for k in ("pan_deg", "tilt_deg", "range_m", "points")))  # fmt: skip
        selective = merge_clouds(parts, "replace").points

        def uniform(k_pan: int, k_tilt: int) -> np.ndarray:
            w = ScanWindow(box[0], top[0], box[1], top[1], k_pan * res, k_tilt * res)
            c = raster(w)
            return c.points[c.valid]

        dense = uniform(2, 2)
        # the uniform raster of whole-position steps with the fewest points above the model's
        # (the harder comparison: counts come in quanta of 20-50 % at these steps)
        tries = [uniform(a, b) for a, b in ((3, 3), (2, 3), (3, 2))]
        same = min((c for c in tries if c.shape[0] >= selective.shape[0]), key=len)
    finally:
        driver.close()
    assert selective.shape[0] <= 0.6 * dense.shape[0]

    truth = GroundTruth(mesh.vertices, mesh.triangles, max_samples=200_000)
    fc_sel = evaluate_cloud(selective, truth).at(0.0025).feature_completeness
    fc_uni = evaluate_cloud(same, truth).at(0.0025).feature_completeness
    print(f"figurine: two-level {selective.shape[0]} pts FC {fc_sel:.3f}, uniform "
          f"{same.shape[0]} pts FC {fc_uni:.3f}, dense {dense.shape[0]} pts")  # fmt: skip
    assert fc_sel >= fc_uni + 0.05
