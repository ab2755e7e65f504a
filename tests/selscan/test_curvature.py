"""The curvature cue and ``refine_curvature``: flat and gently curved surfaces flag nothing, a low
bump flags its cells, the noise bound holds on a fine step, the isolation rule drops cells
next to an edge cue, and the vectorised PCA matches a per-cell reference."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from selscan.planning import GridOrigin
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.base import SelectionRequest
from selscan.strategies.curvature import RefineCurvatureStrategy
from selscan.strategies.curvature_cues import CurvatureParams, curvature_cells, surface_variation
from selscan.strategies.range_image import range_image

from test_refine_edges import grid_scan, no_map  # isort: skip

RangeOf = Callable[[np.ndarray], np.ndarray]
COARSE = 0.514  # the benchmark's coarse step, degrees
DISTANCE = 1.2


def bumpy_wall(
    bumps: list[tuple[float, float, float, float]], sigma_noise: float, seed: int = 0
) -> RangeOf:
    """A wall facing the scanner at DISTANCE with Gaussian bumps ``(x, y, height, sigma)``."""
    rng = np.random.default_rng(seed)

    def relief(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        h = np.zeros_like(x)
        for bx, by, height, sigma in bumps:
            h += height * np.exp(-((x - bx) ** 2 + (y - by) ** 2) / (2 * sigma**2))
        return h

    def range_of(d: np.ndarray) -> np.ndarray:
        t = DISTANCE / d[:, 2]
        for _ in range(20):  # fixed point: the bump's slope is small
            t = (DISTANCE - relief(t * d[:, 0], t * d[:, 1])) / d[:, 2]
        return t + rng.normal(0, sigma_noise, len(d))

    return range_of


def sphere(radius: float, sigma_noise: float, seed: int = 0, cap: float | None = None) -> RangeOf:
    """A ball of ``radius`` whose front is at DISTANCE; ``cap``: only its part within that
    distance of its axis (a dome). Misses are NaN."""
    rng = np.random.default_rng(seed)
    centre = np.array([0.0, 0.0, DISTANCE + radius])

    def range_of(d: np.ndarray) -> np.ndarray:
        along = d @ centre
        disc = along**2 - (centre @ centre - radius**2)
        with np.errstate(invalid="ignore"):
            t = along - np.sqrt(disc)
        on = disc > 0
        if cap is not None:
            on &= np.hypot(t * d[:, 0], t * d[:, 1]) < cap
        return np.where(on, t, np.nan) + rng.normal(0, sigma_noise, len(d))

    return range_of


def request(scan: ScanCloud) -> SelectionRequest:
    origin = GridOrigin(float(scan.pan_deg.min()), float(scan.tilt_deg.min()))
    return SelectionRequest(origin, None, scan.step_deg / 5, margin_deg=scan.step_deg / 2)


def cell_xy(scan: ScanCloud) -> tuple[np.ndarray, np.ndarray]:
    """x and y (metres) of every cell of the scan's range image."""
    points = range_image(scan).points
    return points[..., 0], points[..., 1]


@pytest.mark.parametrize("noise", [0.0, 0.0002, 0.0005])
def test_a_flat_plane_flags_nothing(noise: float) -> None:
    scan = grid_scan(bumpy_wall([], noise, seed=1), COARSE, half=8.0)
    cells = curvature_cells(range_image(scan), CurvatureParams(range_noise_m=max(noise, 1e-4)))
    assert cells.size > 900
    assert not cells.any()


@pytest.mark.parametrize("noise", [0.0002, 0.0005])
def test_a_low_bump_on_a_plane_flags_the_bump_cells_and_only_those(noise: float) -> None:
    bump = (0.03, -0.02, 0.006, 0.015)  # 6 mm high, 15 mm sigma: no edge cue sees it
    scan = grid_scan(bumpy_wall([bump], noise, seed=2), COARSE, half=8.0)
    cells = curvature_cells(range_image(scan), CurvatureParams(range_noise_m=noise))
    x, y = cell_xy(scan)
    distance = np.hypot(x - bump[0], y - bump[1])
    assert cells[distance < 0.75 * bump[3]].all()  # every cell on the bump's crown
    assert cells.sum() >= 9
    assert (distance[cells] < 4 * bump[3]).all()  # nothing far from it


@pytest.mark.parametrize(
    ("radius", "seed", "noise"), [(0.2, 3, 0.0002), (0.3, 4, 0.0002), (0.2, 5, 0.0005)]
)
def test_a_featureless_dome_flags_nothing(radius: float, seed: int, noise: float) -> None:
    scan = grid_scan(sphere(radius, noise, seed, cap=0.15), COARSE, half=10.0)
    image = range_image(scan)
    assert image.hit.sum() > 500
    assert not curvature_cells(image, CurvatureParams(range_noise_m=noise)).any()
    rule = RefineCurvatureStrategy(range_noise_m=noise)
    assert rule.select(scan, no_map(scan), request(scan)).info["cues"]["curvature"] == 0


def test_the_locality_test_is_what_keeps_a_whole_ball_clean() -> None:
    """Towards a ball's outline the rays graze it and a patch's variation grows past what a
    3 mm bump gives; only its growth with the neighbourhood (about 4x, as on any sphere) tells
    it from a bump. Measured at 0.514 deg and 1.2 m, R = 0.2 m (804 cells with a return): without
    the test the rule adds 432 cells, with it none."""
    scan = grid_scan(sphere(0.2, 0.0002, 9), COARSE, half=12.0)
    plain = RefineCurvatureStrategy(range_noise_m=0.0002, max_growth=float("inf"))
    assert plain.select(scan, no_map(scan), request(scan)).info["cues"]["curvature"] > 20
    rule = RefineCurvatureStrategy(range_noise_m=0.0002)
    assert rule.select(scan, no_map(scan), request(scan)).info["cues"]["curvature"] == 0


def test_the_noise_bound_keeps_a_fine_step_plane_clean() -> None:
    """At 0.1 deg the ray spacing is 2 mm and 0.5 mm noise alone bends a 5 x 5 patch past
    ``min_variation``: the noise bound keeps those cells unflagged."""
    scan = grid_scan(bumpy_wall([], 0.0005, seed=5), 0.1, half=2.0)
    image = range_image(scan)
    floor_only = curvature_cells(
        image, CurvatureParams(noise_factor=0.0, range_noise_m=0.0005, max_growth=float("inf"))
    )
    assert floor_only.mean() > 0.5
    assert not curvature_cells(image, CurvatureParams(range_noise_m=0.0005)).any()


def test_the_vectorised_pca_matches_a_per_cell_reference() -> None:
    rng = np.random.default_rng(6)
    bump = (0.0, 0.0, 0.01, 0.03)
    scan = grid_scan(bumpy_wall([bump], 0.001, seed=6), COARSE, half=3.0)
    points = scan.points.copy()
    points[rng.uniform(size=len(points)) < 0.1] = np.nan  # some misses
    scan = ScanCloud(scan.step_deg, scan.pan_deg, scan.tilt_deg, scan.range_m, points)
    image = range_image(scan)
    sv = surface_variation(image, radius=2, min_points=12)
    h, w = image.shape
    checked = 0
    for i in range(h):
        for j in range(w):
            patch = image.points[max(0, i - 2) : i + 3, max(0, j - 2) : j + 3].reshape(-1, 3)
            patch = patch[np.isfinite(patch).all(axis=1)]
            if not np.isfinite(image.points[i, j]).all() or len(patch) < 12:
                assert np.isnan(sv.variation[i, j])
                continue
            eig = np.linalg.eigvalsh(np.cov(patch.T, bias=True))
            assert sv.normal_var[i, j] == pytest.approx(eig[0], rel=1e-6, abs=1e-14)
            assert sv.variation[i, j] == pytest.approx(eig[0] / eig.sum(), rel=1e-6, abs=1e-12)
            checked += 1
    assert checked > 100


def test_the_strategy_adds_an_isolated_bump_but_not_one_beside_a_step() -> None:
    far = (0.06, 0.0, 0.006, 0.015)
    step_x = -0.06
    beside = (step_x + 0.012, 0.04, 0.006, 0.015)  # its crown 1 cell from the step

    def world(d: np.ndarray) -> np.ndarray:
        r = bumpy_wall([far, beside], 0.0002, seed=7)(d)
        return np.where(r * d[:, 0] < step_x, r - 0.03, r)  # a 30 mm step at x = step_x

    scan = grid_scan(world, COARSE, half=8.0)
    req = request(scan)
    mine = RefineCurvatureStrategy(range_noise_m=0.0002).select(scan, no_map(scan), req)
    theirs = make_strategy("refine_edges", {"range_noise_m": 0.0002}).select(
        scan, no_map(scan), req
    )
    cues = mine.info["cues"]
    assert cues["depth_step"] > 0
    assert cues["curvature"] >= 5  # the far bump
    assert cues["curvature_near_edges"] > 0  # the bump beside the step, dropped

    def near_far_bump(selection_ids: np.ndarray) -> int:
        p = scan.points[selection_ids]
        return int((np.hypot(p[:, 0] - far[0], p[:, 1] - far[1]) < far[3]).sum())

    assert near_far_bump(np.concatenate([r.sample_ids for r in mine.rois])) >= 5
    assert near_far_bump(np.concatenate([r.sample_ids for r in theirs.rois])) == 0
    # Every cell the curvature cue added lies more than 2 cells from every edge cell.
    image = range_image(scan)
    mine_ids = np.concatenate([r.sample_ids for r in mine.rois])
    edge_ids = np.concatenate([r.sample_ids for r in theirs.rois])
    added = np.setdiff1d(mine_ids, edge_ids)
    assert added.size >= 5
    gap = np.max(
        np.abs(
            np.stack([image.rows[added], image.cols[added]], 1)[:, None, :]
            - np.stack([image.rows[edge_ids], image.cols[edge_ids]], 1)[None, :, :]
        ),
        axis=2,
    )
    assert gap.min() > 2


def test_on_planar_faces_it_plans_what_refine_edges_plans() -> None:
    def roof(d: np.ndarray) -> np.ndarray:
        return DISTANCE / (d[:, 2] - 0.8 * np.abs(d[:, 0])) + np.random.default_rng(8).normal(
            0, 0.0002, len(d)
        )

    scan = grid_scan(roof, COARSE, half=8.0)
    mine = RefineCurvatureStrategy(range_noise_m=0.0002).select(scan, no_map(scan), request(scan))
    edges = make_strategy("refine_edges", {"range_noise_m": 0.0002})
    assert mine.plan.windows == edges.select(scan, no_map(scan), request(scan)).plan.windows
    assert mine.info["cues"]["curvature"] == 0


def test_registered_and_bad_options_are_named() -> None:
    assert make_strategy("refine_curvature").name == "refine_curvature"
    for options, word in (
        ({"min_variation": 0.5}, "min_variation"),
        ({"curvature_noise_factor": -1}, "noise_factor"),
        ({"curvature_radius": 0}, "radius_cells"),
        ({"curvature_min_points": 30}, "min_points"),
        ({"isolation_cells": -1}, "isolation_cells"),
        ({"max_scale": 0}, "max_scale"),
    ):
        with pytest.raises(ValueError, match=word):
            make_strategy("refine_curvature", options)


def test_an_empty_scan_flags_nothing() -> None:
    empty = np.zeros(0)
    scan = ScanCloud(COARSE, empty, empty, empty, np.zeros((0, 3)))
    assert not curvature_cells(range_image(scan)).any()


def test_on_an_emulated_relief_it_selects_every_bump_crown_and_refine_edges_does_not() -> None:
    """relief:0 through ``scansim://`` at the benchmark's coarse step and 0.2 mm noise."""
    from drivers.registry import create_driver
    from selscan.geometry import points_from_polar, polar_from_points
    from selscan.windows import ScanWindow
    from sim_device.generated_scenes import relief_bumps
    from sim_device.scenes import build_scene
    from sim_device.urlhandler import register_url_handler

    register_url_handler()
    mesh = build_scene("relief:0")
    pan, tilt, _ = polar_from_points(np.asarray(mesh.vertices, dtype=np.float64))
    step = 10 * 185.1428 / 3600
    window = ScanWindow.square(
        (pan.min() - 2 * step, pan.max() + 2 * step),
        (tilt.min() - 2 * step, tilt.max() + 2 * step),
        step,
    )
    driver = create_driver("serial", "scansim://?scene=relief:0&seed=7&noise=0.2,0")
    driver.open()
    try:
        blocks = list(driver.raster(window))
    finally:
        driver.close()
    p, t, r = (np.concatenate([getattr(b, k) for b in blocks]).astype(np.float64)
               for k in ("pan_deg", "tilt_deg", "range_m"))  # fmt: skip
    scan = ScanCloud(step, p, t, r, points_from_polar(p, t, r).reshape(-1, 3))
    req = request(scan)
    options = {"range_noise_m": 0.0002}
    picked = {
        name: np.concatenate([roi.sample_ids for roi in rule.select(scan, no_map(scan), req).rois])
        for name, rule in (
            ("curvature", RefineCurvatureStrategy(**options)),
            ("edges", make_strategy("refine_edges", options)),
        )
    }
    crowns = [
        int(np.nanargmin(np.linalg.norm(scan.points - bump.crown, axis=1)))
        for bump in relief_bumps(0)
    ]
    assert all(c in picked["curvature"] for c in crowns)
    assert not all(c in picked["edges"] for c in crowns)
