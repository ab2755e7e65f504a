"""ROI strategies: range-image cues, map cues, cell regions, planning invariants, one real scan."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from selscan.geometry import beam_directions
from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization
from selscan.planning import AngularLimits, GridOrigin, check_limits
from selscan.scan_cloud import ScanCloud
from selscan.selection import available_strategies, make_strategy
from selscan.strategies.base import MapModel, SelectionRequest
from selscan.strategies.map_cues import edge_ratios, node_variation
from selscan.strategies.range_cues import RangeCueParams, range_cues
from selscan.strategies.range_image import range_image

STEP = 1.0
FINE = 0.25
RULES = ["range_edges", "gng_edges", "refine_edges"]
RangeOf = Callable[[np.ndarray], np.ndarray]  # beam directions (n, 3) -> ranges (n,)


def grid_scan(range_of: RangeOf, pan=(-15.0, 15.0), tilt=(-10.0, 10.0), step=STEP) -> ScanCloud:
    """A raster of ``step`` over a world given as a ray -> range function (NaN: no return)."""
    p = np.arange(pan[0], pan[1] + step / 2, step)
    t = np.arange(tilt[0], tilt[1] + step / 2, step)
    pp, tt = np.meshgrid(p, t)
    pan_deg, tilt_deg = pp.ravel(), tt.ravel()
    d = beam_directions(pan_deg, tilt_deg)
    r = range_of(d)
    return ScanCloud(step, pan_deg, tilt_deg, r, r[:, None] * d)


def plane(z: float = 1.2) -> RangeOf:
    """A wall facing the scanner at depth ``z``, filling the whole window."""
    return lambda d: z / d[:, 2]


def depth_step(near: float = 1.0, far: float = 1.3) -> RangeOf:
    """Two walls: left of pan 0 at ``near``, right at ``far`` (a step at pan 0)."""
    return lambda d: np.where(d[:, 0] < 0, near / d[:, 2], far / d[:, 2])


def roof(slope: float = 0.8) -> RangeOf:
    """Two faces meeting in a vertical crease at x = 0: z = 1.2 + slope |x|."""
    return lambda d: 1.2 / (d[:, 2] - slope * np.abs(d[:, 0]))


def plate(half_width: float = 0.1) -> RangeOf:
    """A square plate of half width ``half_width`` at 1.2 m; nothing behind it."""

    def r(d: np.ndarray) -> np.ndarray:
        rng = 1.2 / d[:, 2]
        pts = rng[:, None] * d
        inside = (np.abs(pts[:, 0]) < half_width) & (np.abs(pts[:, 1]) < half_width)
        return np.where(inside, rng, np.nan)

    return r


def noisy(range_of: RangeOf, sigma_m: float, seed: int = 0) -> RangeOf:
    rng = np.random.default_rng(seed)
    return lambda d: range_of(d) + rng.normal(0.0, sigma_m, d.shape[0])


def map_of(scan: ScanCloud, every: int = 4) -> MapModel:
    """A crude map: every ``every``-th valid point a node, row/column neighbours linked."""
    valid = np.flatnonzero(scan.valid).astype(np.int64)
    nodes = scan.points[valid[::every]]
    n = nodes.shape[0]
    d = np.linalg.norm(nodes[:, None] - nodes[None], axis=2)
    np.fill_diagonal(d, np.inf)
    nearest = np.argsort(d, axis=1)[:, :4]
    edges = np.unique(np.sort(np.stack([np.repeat(np.arange(n), 4), nearest.ravel()], 1)), axis=0)
    nm = NeuralMap(nodes, edges, np.zeros(len(edges), np.int64), np.zeros(n), 0, 0.0, 0.0, "test")
    return MapModel(nm, Normalization(np.zeros(3), np.ones(3)), valid)


def request(scan: ScanCloud, limits: AngularLimits | None = None) -> SelectionRequest:
    origin = GridOrigin(float(scan.pan_deg.min()), float(scan.tilt_deg.min()))
    return SelectionRequest(origin, limits, FINE, margin_deg=0.5, min_window_points=1)


def select(rule: str, scan: ScanCloud, limits: AngularLimits | None = None):
    return make_strategy(rule).select(scan, map_of(scan), request(scan, limits))


def fine_poses(selection) -> np.ndarray:
    out = []
    for pw in selection.plan.windows:
        w = pw.window
        pp, tt = np.meshgrid(w.pan_values(), w.tilt_values())
        out.append(np.stack([pp.ravel(), tt.ravel()], 1))
    return np.concatenate(out) if out else np.zeros((0, 2))


# --------------------------------------------------------------------------- registry


def test_rules_are_registered_and_paper_stays():
    assert {"paper", "range_edges", "gng_edges"} <= set(available_strategies())
    assert make_strategy("paper").name == "paper"


@pytest.mark.parametrize("rule", RULES)
def test_bad_options_are_named(rule: str):
    with pytest.raises(ValueError, match="bad options"):
        make_strategy(rule, {"no_such_option": 1})
    with pytest.raises(ValueError, match="jump_factor"):
        make_strategy(rule, {"jump_factor": 0.5})


def test_default_config_strategy_is_a_cell_rule():
    from controller.config import SessionConfig

    assert SessionConfig().roi.strategy == "refine_edges"


@pytest.mark.parametrize(
    ("options", "named"), [({"bogus": 1}, "bogus"), ({"crease_deg": 200}, "crease_deg")]
)
def test_the_config_rejects_bad_strategy_options_before_any_scan(options, named):
    from controller.config import validate_config
    from controller.errors import ConfigError

    with pytest.raises(ConfigError, match=named):
        validate_config({"roi": {"strategy": "range_edges", "options": options}})


# --------------------------------------------------------------------------- the cues


def test_range_image_lays_samples_on_their_cells():
    scan = grid_scan(plane())
    image = range_image(scan)
    assert image.shape == (21, 31)
    ids = image.sample_id[image.rows, image.cols]
    np.testing.assert_array_equal(ids, np.arange(scan.pan_deg.size))


def test_a_step_rounded_by_the_head_leaves_no_skipped_columns():
    # 0.5 deg asked, 10 positions of 0.0514 deg reached: the poses are 0.514 deg apart
    scan = grid_scan(roof(), pan=(-15.0, 15.0), tilt=(-5.0, 5.0), step=0.5 * 1.0285714)
    nominal = ScanCloud(0.5, scan.pan_deg, scan.tilt_deg, scan.range_m, scan.points)
    image = range_image(nominal)
    assert image.measured.all()
    assert image.pan_step_deg == pytest.approx(0.5142857)
    cues = range_cues(image)
    assert not cues.depth_step.any()  # neighbours are where the true spacing says
    assert np.flatnonzero(cues.crease.any(axis=0)).size <= 3


@pytest.mark.parametrize("rule", RULES)
def test_featureless_flat_wall_gets_almost_nothing(rule: str):
    scan = grid_scan(noisy(plane(), 0.0005))
    sel = select(rule, scan)
    dense = ((30 / FINE) + 1) * ((20 / FINE) + 1)
    assert sel.plan.n_points <= 0.01 * dense


def test_the_crease_threshold_follows_the_rangefinder_noise():
    scan = grid_scan(noisy(plane(), 0.002), step=0.25)
    image = range_image(scan)
    blind = range_cues(image, RangeCueParams(range_noise_m=0.0))
    told = range_cues(image, RangeCueParams(range_noise_m=0.002))
    assert blind.crease_threshold_deg == pytest.approx(RangeCueParams().crease_deg)
    assert told.crease_threshold_deg > 2 * blind.crease_threshold_deg
    assert blind.crease.mean() > 0.05  # 2 mm noise on 5 mm spacing looks like creases ...
    assert told.crease.mean() < 0.01  # ... unless the strategy knows the rangefinder's noise


@pytest.mark.parametrize("rule", RULES)
def test_a_depth_step_is_caught_along_its_whole_length(rule: str):
    scan = grid_scan(noisy(depth_step(), 0.0005))
    sel = select(rule, scan)
    poses = fine_poses(sel)
    for t in np.arange(-10.0, 10.0 + 1e-9, FINE):
        row = poses[np.isclose(poses[:, 1], t)]
        assert (np.abs(row[:, 0]) <= 0.5).any(), f"tilt {t}: the step is missed"
    # ... and little else: the two walls are flat.
    assert np.abs(poses[:, 0]).max() <= 2.5


def test_a_crease_is_caught():
    scan = grid_scan(roof())
    cues = range_cues(range_image(scan))
    cols = np.flatnonzero(cues.crease.any(axis=0))
    assert cols.size, "no crease found"
    assert np.all(np.abs(cols - 15) <= 1), cols  # column 15 is pan 0
    assert cues.crease[:, 15].mean() > 0.9


@pytest.mark.parametrize("rule", RULES)
def test_a_silhouette_is_caught_and_the_plate_inside_is_left(rule: str):
    scan = grid_scan(plate())
    cues = range_cues(range_image(scan))
    image = range_image(scan)
    interior = image.hit.copy()
    for dr, dc in [(0, 1), (1, 0), (0, -1), (-1, 0), (1, 1), (-1, -1), (1, -1), (-1, 1)]:
        interior &= np.roll(image.hit, (dr, dc), axis=(0, 1))
    border = image.hit & ~interior
    assert cues.silhouette[border].all()
    assert not cues.any[interior].any()
    assert select(rule, scan).rois


# --------------------------------------------------------------------------- map cues


def test_edge_ratio_is_one_on_a_facing_wall_and_large_across_a_step():
    a = 1.2 * beam_directions([0.0, 1.0], [0.0, 0.0])
    step = np.vstack([a[0], 1.5 * a[1]])
    edges = np.array([[0, 1]])
    assert edge_ratios(a, edges)[0] == pytest.approx(1.0, abs=0.01)
    assert edge_ratios(step, edges)[0] > 10


def test_node_variation_flat_vs_corner():
    flat = np.array([[0, 0, 1.0], [0.01, 0, 1], [-0.01, 0, 1], [0, 0.01, 1], [0, -0.01, 1]])
    corner = np.array([[0, 0, 1.0], [0.01, 0, 1], [0, 0.01, 1], [0, 0, 1.01], [0, 0, 0.99]])
    star = np.array([[0, 1], [0, 2], [0, 3], [0, 4]])
    assert node_variation(flat, star)[0] < 1e-9
    assert node_variation(corner, star)[0] > 0.05


def test_gng_edges_adds_the_cells_under_a_long_map_edge():
    scan = grid_scan(depth_step())
    at = [int(np.flatnonzero(np.isclose(scan.pan_deg, p) & np.isclose(scan.tilt_deg, 0))[0])
          for p in (-3.0, 3.0, -6.0)]  # fmt: skip
    nodes = scan.points[at]
    edges = np.array([[0, 1], [0, 2]])  # one across the step, one along the near wall
    nm = NeuralMap(nodes, edges, np.zeros(2, np.int64), np.zeros(3), 0, 0.0, 0.0, "test")
    model = MapModel(nm, Normalization(np.zeros(3), np.ones(3)), np.flatnonzero(scan.valid))
    strategy = make_strategy("gng_edges", {"range_cues": False})
    sel = strategy.select(scan, model, request(scan))
    assert sel.info["long_edges"] == 1
    poses = fine_poses(sel)
    # the cells along the edge, pan -3 .. 3 at tilt 0, and nothing else
    assert poses[:, 0].min() <= -3
    assert poses[:, 0].max() >= 3
    assert np.abs(poses[:, 1]).max() <= 1.0


# --------------------------------------------------------------------------- planning invariants


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("world", [depth_step(), roof(), plate()])
def test_windows_stay_inside_the_limits_and_on_the_cells(rule: str, world: RangeOf):
    scan = grid_scan(world)
    limits = AngularLimits(-12.0, 9.0, -8.0, 7.5)
    sel = select(rule, scan, limits)
    windows = [w.window for w in sel.plan.windows]
    check_limits(windows, limits)
    poses = fine_poses(sel)
    assert poses.size
    assert poses[:, 0].min() >= -12 - 1e-9
    assert poses[:, 0].max() <= 9 + 1e-9
    assert poses[:, 1].min() >= -8 - 1e-9
    assert poses[:, 1].max() <= 7.5 + 1e-9
    # every pose is on the fine grid and within margin + half a cell of a selected sample
    off = (poses - [-15.0, -10.0]) / FINE
    np.testing.assert_allclose(off, np.rint(off), atol=1e-6)
    ids = np.concatenate([r.sample_ids for r in sel.rois])
    cells = np.stack([scan.pan_deg[ids], scan.tilt_deg[ids]], 1)
    reach = 0.5 + STEP / 2 + 1e-9
    for p in poses:
        assert (np.abs(cells - p) <= reach).all(axis=1).any(), p
    # no pose twice
    assert len({(round(a, 6), round(b, 6)) for a, b in poses}) == len(poses)


@pytest.mark.parametrize("rule", RULES)
def test_nothing_to_see_gives_no_regions(rule: str):
    scan = grid_scan(lambda d: np.full(d.shape[0], np.nan))
    strategy = make_strategy(rule)
    nm = NeuralMap(np.zeros((0, 3)), np.zeros((0, 2), np.int64), np.zeros(0, np.int64),
                   np.zeros(0), 0, 0.0, 0.0, "test")  # fmt: skip
    model = MapModel(nm, Normalization(np.zeros(3), np.ones(3)), np.zeros(0, np.int64))
    sel = strategy.select(scan, model, request(scan))
    assert sel.rois == ()
    assert sel.plan.n_points == 0


def test_regions_are_ordered_by_value_and_numbered_from_first_roi_id():
    scan = grid_scan(lambda d: np.where(np.abs(d[:, 0]) < math.sin(math.radians(5)),
                                        np.nan, 1.2 / d[:, 2]))  # fmt: skip
    origin = GridOrigin(-15.0, -10.0)
    req = SelectionRequest(origin, None, FINE, 0.5, 1, first_roi_id=7)
    sel = make_strategy("range_edges").select(scan, map_of(scan), req)
    assert [r.roi_id for r in sel.rois] == list(range(7, 7 + len(sel.rois)))
    values = [r.value for r in sel.rois]
    assert values == sorted(values, reverse=True)


# --------------------------------------------------------------------------- one real scan


def test_default_rule_beats_uniform_at_equal_points_on_the_door(tmp_path):
    """A whole session on the emulated door (coarse 1.03 deg, fine 0.26 deg) against the
    uniform raster of the same window with the nearest point count, scored on the door's
    ground truth."""
    from controller.config import validate_config
    from controller.session import start_session
    from drivers.registry import create_driver
    from selscan.cloud_io import read_cloud
    from selscan.evaluation import GroundTruth, evaluate_cloud
    from selscan.geometry import points_from_polar
    from selscan.windows import ScanWindow
    from sim_device.scenes import build_scene
    from sim_device.urlhandler import register_url_handler

    register_url_handler()
    url = "scansim://?scene=door&seed=2&noise=0.2,0"
    res = 185.1428 / 3600  # the emulated head's axis resolution: steps of whole positions
    coarse, fine = 20 * res, 5 * res
    pan, tilt = (-24 * coarse, 24 * coarse), (-21 * coarse, 21 * coarse)
    config = validate_config(
        {
            "driver": {"url": url},
            "coarse": {"pan_deg": list(pan), "tilt_deg": list(tilt), "step_deg": coarse},
            "fine": {"step_deg": fine},
            "roi": {"margin_deg": coarse / 2},
            "output": {"dir": str(tmp_path / "s")},
        }
    )
    assert config.roi.strategy == "refine_edges"
    outcome = start_session(config)
    assert outcome.error is None, outcome.error
    selective = read_cloud(tmp_path / "s" / "merged.ply").points

    driver = create_driver("serial", url)
    driver.open()
    try:

        def uniform(step: float) -> np.ndarray:
            blocks = list(driver.raster(ScanWindow.square(pan, tilt, step)))
            cols = [np.concatenate([getattr(b, k) for b in blocks]) for k in
                    ("pan_deg", "tilt_deg", "range_m")]  # fmt: skip
            pts = points_from_polar(*cols)
            return pts[np.isfinite(pts).all(axis=1)]

        # whole positions per step: the count nearest the selective model's (a uniform raster
        # at the coarse step says how the count scales; the session's coarse rows hold more)
        k = 20 * math.sqrt(uniform(coarse).shape[0] / selective.shape[0])
        tries = [uniform(n * res) for n in {math.floor(k), math.ceil(k)}]
        same = min(tries, key=lambda c: abs(math.log(c.shape[0] / selective.shape[0])))
    finally:
        driver.close()
    assert abs(same.shape[0] / selective.shape[0] - 1) < 0.25

    mesh = build_scene("door")
    truth = GroundTruth(mesh.vertices, mesh.triangles, max_samples=200_000)
    fc_sel = evaluate_cloud(selective, truth).at(0.0025).feature_completeness
    fc_uni = evaluate_cloud(same, truth).at(0.0025).feature_completeness
    print(f"door: selective {selective.shape[0]} pts FC {fc_sel:.3f}, uniform "
          f"{same.shape[0]} pts FC {fc_uni:.3f}")  # fmt: skip
    assert fc_sel >= fc_uni + 0.10
