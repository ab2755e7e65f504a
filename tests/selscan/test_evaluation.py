"""Ground-truth evaluation on meshes built in code: a box, a sphere and a block with a groove.

Every expected figure is derived from the geometry (face planes, incidence angles, shadow lines),
not read back from the implementation.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selscan.evaluation import (
    FEATURE_RADIUS_FRACTION,
    MAX_INCIDENCE_DEG,
    TAU_FRACTIONS,
    AcquisitionCost,
    GroundTruth,
    evaluate_cloud,
    sample_surface,
)
from selscan.o3d import open3d

SAMPLES = 100_000  # small enough for fast tests; the default count is documented in the module


def box_mesh(
    size: float = 0.3, x0: float = -0.15, z0: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """An axis-aligned cube with its front face at z = z0, facing the scanner at the origin."""
    box = open3d().geometry.TriangleMesh.create_box(size, size, size)
    box.translate((x0, -size / 2, z0))
    return np.asarray(box.vertices).copy(), np.asarray(box.triangles).copy()


def sphere_mesh(radius: float = 0.2, centre_z: float = 1.2) -> tuple[np.ndarray, np.ndarray]:
    sphere = open3d().geometry.TriangleMesh.create_sphere(radius=radius, resolution=40)
    sphere.translate((0.0, 0.0, centre_z))
    return np.asarray(sphere.vertices).copy(), np.asarray(sphere.triangles).copy()


def on_plane(coordinate: np.ndarray, value: float) -> np.ndarray:
    """Samples lying on an axis-aligned plane (exactly, up to rounding)."""
    return np.asarray(np.abs(coordinate - value) < 1e-9)


def _quad(verts: list[list[float]], tris: list[list[int]], corners: list[list[float]]) -> None:
    base = len(verts)
    verts.extend(corners)
    tris.extend([[base, base + 1, base + 2], [base, base + 2, base + 3]])


# Grooved block: x in [X0, X0 + W], y in [-H/2, H/2], z in [Z0, Z0 + T], with a groove of
# width G and depth GD cut into its front face (z = Z0) around x = X0 + W/2, running along y.
X0, W, H, Z0, T, G, GD = 0.1, 0.3, 0.3, 1.0, 0.15, 0.06, 0.05
GROOVE_LEFT = X0 + W / 2 - G / 2  # the rim nearer the scanner's axis


PROFILE = [
    (X0, Z0), (GROOVE_LEFT, Z0), (GROOVE_LEFT, Z0 + GD), (GROOVE_LEFT + G, Z0 + GD),
    (GROOVE_LEFT + G, Z0), (X0 + W, Z0), (X0 + W, Z0 + T), (X0, Z0 + T),
]  # fmt: skip


def grooved_block() -> tuple[np.ndarray, np.ndarray]:
    """The U-profile in the xz plane, extruded along y; caps made of three rectangles."""
    profile = PROFILE
    verts: list[list[float]] = []
    tris: list[list[int]] = []
    lo, hi = -H / 2, H / 2
    for (xa, za), (xb, zb) in zip(profile, profile[1:] + profile[:1], strict=True):
        _quad(verts, tris, [[xa, lo, za], [xb, lo, zb], [xb, hi, zb], [xa, hi, za]])
    rects = [(X0, GROOVE_LEFT, Z0), (GROOVE_LEFT, GROOVE_LEFT + G, Z0 + GD),
             (GROOVE_LEFT + G, X0 + W, Z0)]  # fmt: skip
    for xa, xb, za in rects:
        for y in (lo, hi):
            _quad(verts, tris, [[xa, y, za], [xb, y, za], [xb, y, Z0 + T], [xa, y, Z0 + T]])
    return np.asarray(verts), np.asarray(tris)


@pytest.fixture(scope="module")
def box_truth() -> GroundTruth:
    return GroundTruth(*box_mesh(), max_samples=SAMPLES)


@pytest.fixture(scope="module")
def front_face_cloud() -> np.ndarray:
    """An independent, dense, uniform sample of the box's visible surface (its front face).

    300k points on 0.09 m2 leave a hole wider than tau = 0.25 % D with odds near 1e-8.
    """
    verts = np.array([[-0.15, -0.15, 1.0], [0.15, -0.15, 1.0], [0.15, 0.15, 1.0],
                      [-0.15, 0.15, 1.0]])  # fmt: skip
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    points, _ = sample_surface(verts, tris, 300_000, np.random.default_rng(99))
    return points


# ----------------------------------------------------------------------------- visibility


def test_diagonal_is_the_bounding_box_diagonal() -> None:
    verts = np.array([[0, 0, 1], [0.3, 0, 1], [0, 0.4, 1.5]], dtype=float)
    truth = GroundTruth(verts, np.array([[0, 1, 2]]), max_samples=2000)
    assert truth.diagonal == pytest.approx(math.sqrt(0.3**2 + 0.4**2 + 0.5**2))
    assert truth.area == pytest.approx(0.5 * np.linalg.norm(np.cross([0.3, 0, 0], [0, 0.4, 0.5])))


def test_sample_is_area_uniform() -> None:
    box = open3d().geometry.TriangleMesh.create_box(0.1, 0.2, 0.4)
    verts, tris = np.asarray(box.vertices), np.asarray(box.triangles)
    points, _ = sample_surface(verts, tris, 200_000, np.random.default_rng(0))
    on_xy = on_plane(points[:, 2], 0.0) | on_plane(points[:, 2], 0.4)  # 0.1 x 0.2 faces
    on_yz = on_plane(points[:, 0], 0.0) | on_plane(points[:, 0], 0.1)  # 0.2 x 0.4 faces
    total = 2 * (0.1 * 0.2 + 0.2 * 0.4 + 0.1 * 0.4)
    assert on_xy.mean() == pytest.approx(2 * 0.02 / total, abs=0.005)
    assert on_yz.mean() == pytest.approx(2 * 0.08 / total, abs=0.005)


def test_only_the_front_face_of_a_box_ahead_is_visible(box_truth: GroundTruth) -> None:
    s = box_truth.samples
    front = on_plane(s[:, 2], 1.0)
    assert box_truth.visible[front].all()
    assert not box_truth.visible[~front].any()  # back and side faces: occluded by the front
    assert box_truth.visible.mean() == pytest.approx(1 / 6, abs=0.01)


@pytest.mark.parametrize("winding", ["consistent", "inconsistent"])
def test_incidence_limit_on_an_oblique_side_face(winding: str) -> None:
    # Box at x in [0.2, 0.5]: its x = 0.2 face is seen at 77-82 degrees, straddling the limit.
    # With every other triangle flipped, half the face normals point inwards: |cos| copes.
    verts, tris = box_mesh(x0=0.2)
    if winding == "inconsistent":
        tris[::2] = tris[::2, ::-1].copy()
    truth = GroundTruth(verts, tris, max_samples=SAMPLES)
    s = truth.samples
    side = on_plane(s[:, 0], 0.2)
    angle = np.degrees(np.arccos(s[side, 0] / np.linalg.norm(s[side], axis=1)))
    clear = np.abs(angle - MAX_INCIDENCE_DEG) > 0.05
    assert (angle < MAX_INCIDENCE_DEG).any()
    assert (angle > MAX_INCIDENCE_DEG).any()
    np.testing.assert_array_equal(truth.visible[side][clear], angle[clear] <= MAX_INCIDENCE_DEG)
    assert truth.visible[on_plane(s[:, 2], 1.0)].all()
    # The far faces are hidden, but for a hair's breadth behind the silhouette edges.
    far_side = on_plane(s[:, 0], 0.5) | on_plane(s[:, 2], 1.3)
    far_side &= (s[:, 0] > 0.2 + 1e-4) & (s[:, 2] > 1.0 + 1e-4)
    assert not truth.visible[far_side].any()


def test_sphere_visible_cap_follows_incidence_and_occlusion() -> None:
    centre = np.array([0.0, 0.0, 1.2])
    truth = GroundTruth(*sphere_mesh(), max_samples=SAMPLES)
    s = truth.samples
    to_scanner = -s / np.linalg.norm(s, axis=1, keepdims=True)
    outward = (s - centre) / np.linalg.norm(s - centre, axis=1, keepdims=True)
    cos_signed = np.einsum("ij,ij->i", outward, to_scanner)
    angle = np.degrees(np.arccos(np.clip(cos_signed, -1, 1)))
    near_clear = angle < MAX_INCIDENCE_DEG - 3  # faceting moves face normals by < 3 degrees
    grazing = (angle > MAX_INCIDENCE_DEG + 3) & (angle < 90)
    far = cos_signed < -0.05  # |cos| passes the incidence test here: only occlusion rejects it
    assert truth.visible[near_clear].all()
    assert not truth.visible[grazing].any()
    assert not truth.visible[far].any()


@pytest.fixture(scope="module")
def groove_truth() -> GroundTruth:
    return GroundTruth(*grooved_block(), max_samples=SAMPLES)


def test_groove_floor_is_shadowed_by_its_near_rim(groove_truth: GroundTruth) -> None:
    truth = groove_truth
    s = truth.samples
    floor = on_plane(s[:, 2], Z0 + GD) & (s[:, 0] > GROOVE_LEFT) & (s[:, 0] < GROOVE_LEFT + G)
    x_at_rim = s[floor, 0] * Z0 / s[floor, 2]  # where the ray to the sample crosses z = Z0
    clear = np.abs(x_at_rim - GROOVE_LEFT) > 1e-4
    expected = x_at_rim >= GROOVE_LEFT
    assert 0.05 < 1 - expected.mean() < 0.5  # a real shadow, not all or nothing
    np.testing.assert_array_equal(truth.visible[floor][clear], expected[clear])
    # The wall facing the scanner is visible; the one facing away is not.
    far_wall = on_plane(s[:, 0], GROOVE_LEFT + G) & (s[:, 2] < Z0 + GD)
    near_wall = on_plane(s[:, 0], GROOVE_LEFT) & (s[:, 2] < Z0 + GD) & (s[:, 2] > Z0 + 1e-4)
    assert truth.visible[far_wall].mean() > 0.95
    assert not truth.visible[near_wall].any()


def test_a_given_scanner_origin_is_used() -> None:
    # Seen from behind (z = 2.5), the box's back face is the visible one.
    truth = GroundTruth(*box_mesh(), origin=(0.0, 0.0, 2.5), max_samples=50_000)
    back = on_plane(truth.samples[:, 2], 1.3)
    assert truth.visible[back].all()
    assert not truth.visible[~back].any()


# ------------------------------------------------------------------------- accuracy and coverage


def test_cloud_on_the_visible_surface_scores_perfectly(
    box_truth: GroundTruth, front_face_cloud: np.ndarray
) -> None:
    result = evaluate_cloud(front_face_cloud, box_truth)
    assert result.accuracy_mean_m < 1e-6
    assert result.accuracy_p95_m < 1e-6
    for scores in result.taus:
        assert scores.completeness > 0.999
        assert scores.precision == 1.0
        assert scores.fscore > 0.999
        assert scores.feature_completeness > 0.99


def test_offset_cloud_has_exactly_that_accuracy(
    box_truth: GroundTruth, front_face_cloud: np.ndarray
) -> None:
    delta = 0.003  # between 0.5 % and 1 % of D (0.52 m)
    result = evaluate_cloud(front_face_cloud - [0.0, 0.0, delta], box_truth)
    assert result.accuracy_mean_m == pytest.approx(delta, abs=1e-6)
    assert result.accuracy_p95_m == pytest.approx(delta, abs=1e-6)
    assert result.accuracy_mean_rel == pytest.approx(delta / box_truth.diagonal, rel=1e-3)
    precision = [s.precision for s in result.taus]
    assert precision == [0.0, 0.0, 1.0]
    assert result.at(0.0025).completeness == 0.0
    assert result.at(0.01).completeness > 0.999


def test_offset_along_face_normals_of_a_sphere() -> None:
    verts, tris = sphere_mesh()
    truth = GroundTruth(verts, tris, max_samples=SAMPLES)
    points, faces = sample_surface(verts, tris, 100_000, np.random.default_rng(5))
    a, b, c = (verts[tris[faces, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    normal *= np.sign(np.einsum("ij,ij->i", normal, points - [0.0, 0.0, 1.2]))[:, None]
    delta = 0.002  # on a convex mesh, moving along an outward normal keeps the foot point
    result = evaluate_cloud(points + delta * normal, truth)
    assert result.accuracy_mean_m == pytest.approx(delta, abs=1e-6)
    assert result.accuracy_p95_m == pytest.approx(delta, abs=1e-6)


def test_half_a_cloud_gives_about_half_the_completeness(
    box_truth: GroundTruth, front_face_cloud: np.ndarray
) -> None:
    result = evaluate_cloud(front_face_cloud[front_face_cloud[:, 0] < 0.0], box_truth)
    completeness = [s.completeness for s in result.taus]
    for frac, c in zip(TAU_FRACTIONS, completeness, strict=True):
        band = frac * box_truth.diagonal / 0.3  # the strip of width tau beyond the cut
        assert c == pytest.approx(0.5 + band, abs=0.01)
    assert completeness == sorted(completeness)
    assert result.at(0.0025).precision == 1.0


# ----------------------------------------------------------------------------- features


def _distance_to_box_edge(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """For points on a box surface: the distance to the nearest edge (second-nearest face)."""
    gaps = np.sort(np.minimum(points - lo, hi - points), axis=1)
    return np.asarray(gaps[:, 1])


def test_feature_samples_lie_on_the_box_edges_and_corners(box_truth: GroundTruth) -> None:
    lo, hi = np.array([-0.15, -0.15, 1.0]), np.array([0.15, 0.15, 1.3])
    probes, feature = box_truth.samples[: box_truth.probe_count], box_truth.probe_feature
    radius = FEATURE_RADIUS_FRACTION * box_truth.diagonal
    to_edge = _distance_to_box_edge(probes, lo, hi)
    assert 0.08 < feature.mean() <= 0.10  # the top 10 %, less flat samples
    assert (to_edge[feature] < radius).all()  # nothing farther than the PCA radius from an edge
    assert feature[to_edge < radius / 2].all()  # and the edges themselves are all features
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])  # fmt: skip
    for corner in corners:
        near = np.linalg.norm(probes - corner, axis=1) < radius
        assert near.sum() > 20
        assert feature[near].mean() > 0.95
    # Visible samples carry their location's label: on the front face, near its rim.
    front = box_truth.samples[box_truth.visible]
    rim = 0.15 - np.abs(front[:, :2]).max(axis=1)
    assert box_truth.visible_feature[rim < radius / 2].all()
    assert not box_truth.visible_feature[rim > 1.25 * radius].any()  # a probe spacing beyond


def test_groove_rims_and_creases_are_features(groove_truth: GroundTruth) -> None:
    probes, feature = groove_truth.samples[: groove_truth.probe_count], groove_truth.probe_feature
    radius = FEATURE_RADIUS_FRACTION * groove_truth.diagonal
    # Distance (in xz) to the nearest of the 8 lines the profile's corners sweep along y:
    # four convex (outer corners, groove rims) and two concave (the groove floor's creases).
    corners = np.asarray(PROFILE)
    to_line = np.min(
        np.hypot(probes[:, 0, None] - corners[:, 0], probes[:, 2, None] - corners[:, 1]), axis=1
    )
    away_from_caps = np.abs(probes[:, 1]) < H / 2 - 2 * radius
    creases = [(GROOVE_LEFT, Z0 + GD), (GROOVE_LEFT + G, Z0 + GD)]
    for x, z in [*creases, (GROOVE_LEFT, Z0), (X0, Z0)]:
        on_line = away_from_caps & (np.hypot(probes[:, 0] - x, probes[:, 2] - z) < radius / 2)
        assert on_line.sum() > 10
        assert feature[on_line].mean() > 0.97  # edges fill more than 10 %: the cut bites
    flat = away_from_caps & (to_line > 2 * radius)
    assert flat.sum() > 1000
    assert not feature[flat].any()


def test_feature_density_ratio_is_one_for_uniform_sampling(
    box_truth: GroundTruth, front_face_cloud: np.ndarray
) -> None:
    result = evaluate_cloud(front_face_cloud[::4], box_truth)
    assert result.feature_density_ratio == pytest.approx(1.0, abs=0.05)


def test_feature_density_ratio_rises_for_a_cloud_on_the_edges(
    box_truth: GroundTruth, front_face_cloud: np.ndarray
) -> None:
    radius = FEATURE_RADIUS_FRACTION * box_truth.diagonal
    rim = 0.15 - np.abs(front_face_cloud[:, :2]).max(axis=1) < radius / 2
    cloud = np.vstack([front_face_cloud[rim], front_face_cloud[~rim][::20]])
    result = evaluate_cloud(cloud, box_truth)
    assert result.feature_density_ratio > 3.0
    assert result.at(0.0025).feature_completeness > result.at(0.0025).completeness


# ------------------------------------------------------------------------- results and errors


def test_result_is_json_ready_and_nested_by_tau(
    box_truth: GroundTruth, front_face_cloud: np.ndarray
) -> None:
    cost = AcquisitionCost(points_acquired=1234, rays_fired=2000, device_seconds=12.5)
    result = evaluate_cloud(front_face_cloud[::10], box_truth, cost=cost)
    d = json.loads(json.dumps(result.to_dict()))
    assert set(d["tau"]) == {"0.25%", "0.5%", "1%"}
    assert d["tau"]["0.5%"]["completeness"] == result.at(0.005).completeness
    assert d["tau"]["1%"]["tau_m"] == pytest.approx(0.01 * box_truth.diagonal)
    assert d["cost"] == {"points_acquired": 1234, "rays_fired": 2000, "device_seconds": 12.5}
    assert d["cloud_points"] == front_face_cloud[::10].shape[0]
    assert d["ground_truth"]["visible_samples"] == int(box_truth.visible.sum())
    with pytest.raises(KeyError, match="tau"):
        result.at(0.02)


def test_default_cost_is_the_point_count(box_truth: GroundTruth) -> None:
    result = evaluate_cloud([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0]], box_truth)
    assert result.cost == AcquisitionCost(points_acquired=2)


def test_same_seed_same_figures() -> None:
    verts, tris = box_mesh(x0=0.2)
    cloud = np.random.default_rng(3).uniform([0.2, -0.15, 1.0], [0.5, 0.15, 1.0], (5000, 3))
    a = evaluate_cloud(cloud, GroundTruth(verts, tris, seed=7, max_samples=30_000))
    b = evaluate_cloud(cloud, GroundTruth(verts, tris, seed=7, max_samples=30_000))
    assert a.to_dict() == b.to_dict()


@pytest.mark.parametrize(
    ("cloud", "match"),
    [
        (np.zeros((0, 3)), "empty"),
        ([[0.0, 0.0, 1.0], [np.nan, 0.0, 1.0]], "NaN"),
        (np.zeros((4, 2)), "shape"),
    ],
)
def test_bad_clouds_are_refused(box_truth: GroundTruth, cloud: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        evaluate_cloud(cloud, box_truth)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("verts", "tris", "match"),
    [
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], "outside"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.zeros((0, 3), dtype=int), "non-empty"),
        ([[1, 1, 1], [1, 1, 1], [1, 1, 1]], [[0, 1, 2]], "zero surface area"),
        ([[0, 0, 0], [1, 0, np.inf], [0, 1, 0]], [[0, 1, 2]], "NaN or infinite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0.0, 1.0, 2.0]], "integer"),
    ],
)
def test_bad_meshes_are_refused(verts: object, tris: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        GroundTruth(verts, tris)  # type: ignore[arg-type]


def test_a_mesh_without_features_reports_none_for_them() -> None:
    square = np.array([[-0.2, -0.2, 1.0], [0.2, -0.2, 1.0], [0.2, 0.2, 1.0], [-0.2, 0.2, 1.0]])
    truth = GroundTruth(square, np.array([[0, 1, 2], [0, 2, 3]]), max_samples=20_000)
    assert not truth.probe_feature.any()  # a plane is flat everywhere
    cloud, _ = sample_surface(
        square, np.array([[0, 1, 2], [0, 2, 3]]), 100_000, np.random.default_rng(1)
    )
    result = evaluate_cloud(cloud, truth)
    d = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert d["tau"]["1%"]["completeness"] > 0.99
    assert d["tau"]["1%"]["feature_completeness"] is None
    assert d["feature_density_ratio"] is None


def test_a_mesh_the_scanner_cannot_see_is_refused() -> None:
    # A square in the plane y = 0, edge-on to the scanner: seen at 90 degrees everywhere.
    edge_on = np.array([[-0.2, 0.0, 1.0], [0.2, 0.0, 1.0], [0.2, 0.0, 1.4], [-0.2, 0.0, 1.4]])
    with pytest.raises(ValueError, match="no part of the mesh is visible"):
        GroundTruth(edge_on, np.array([[0, 1, 2], [0, 2, 3]]), max_samples=5_000)


@settings(max_examples=5, deadline=None)
@given(
    scale=st.floats(0.05, 20.0),
    shift=st.tuples(*(st.floats(-5.0, 5.0) for _ in range(3))),
)
def test_figures_relative_to_d_do_not_depend_on_size_or_place(
    scale: float, shift: tuple[float, float, float]
) -> None:
    verts, tris = box_mesh(x0=0.2)
    rng = np.random.default_rng(4)
    points, _ = sample_surface(verts, tris, 20_000, rng)
    cloud = points[(points[:, 2] < 1.0 + 1e-9) | (points[:, 1] > 0.0)]  # front face, top half
    cloud = cloud + rng.normal(0.0, 5e-4, cloud.shape)
    t = np.asarray(shift)
    base = evaluate_cloud(cloud, GroundTruth(verts, tris, max_samples=20_000))
    moved_truth = GroundTruth(scale * verts + t, tris, origin=t, max_samples=20_000)
    moved = evaluate_cloud(scale * cloud + t, moved_truth)
    assert moved.diagonal_m == pytest.approx(scale * base.diagonal_m)
    assert moved.accuracy_mean_rel == pytest.approx(base.accuracy_mean_rel, rel=1e-3)
    assert moved.visible_samples == pytest.approx(base.visible_samples, abs=5)
    for a, b in zip(base.taus, moved.taus, strict=True):
        assert b.completeness == pytest.approx(a.completeness, abs=2e-3)
        assert b.precision == pytest.approx(a.precision, abs=2e-3)
        assert b.feature_completeness == pytest.approx(a.feature_completeness, abs=5e-3)
    assert moved.feature_density_ratio == pytest.approx(base.feature_density_ratio, rel=1e-2)
