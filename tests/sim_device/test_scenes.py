"""Built-in scenes: they build, are closed, sit 1-1.5 m ahead and show their features."""

from __future__ import annotations

import numpy as np
import pytest

from selscan.geometry import beam_directions, points_from_polar, polar_from_points
from selscan.o3d import open3d
from sim_device.rangefinder import NoiseModel, Rangefinder, RangefinderConfig
from sim_device.scene import Mesh, MeshScene
from sim_device.scenes import SCENES, build_scene, list_scenes
from sim_device.shapes import ellipsoid, heightfield_slab, rounded_box, signed_volume, tube

NAMES = list(SCENES)


def _closed_and_oriented(mesh: Mesh) -> bool:
    """Every directed edge appears once and its reverse once: closed, consistently wound."""
    t = mesh.triangles.astype(np.int64)
    edges = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    n = len(mesh.vertices)
    forward = edges[:, 0] * n + edges[:, 1]
    backward = edges[:, 1] * n + edges[:, 0]
    forward.sort()
    backward.sort()
    return bool((np.diff(forward) > 0).all() and np.array_equal(forward, backward))


@pytest.fixture(scope="module")
def mesh_scenes() -> dict[str, MeshScene]:
    return {name: MeshScene.from_mesh(build_scene(name)) for name in NAMES}


@pytest.fixture(params=NAMES)
def scene(
    request: pytest.FixtureRequest, mesh_scenes: dict[str, MeshScene]
) -> tuple[str, MeshScene]:
    return request.param, mesh_scenes[request.param]


def _raster(scene: MeshScene, step_deg: float = 0.1) -> dict[str, np.ndarray]:
    """A raster over the mesh's angular extent, as a (rows, cols) grid per quantity."""
    pan, tilt, _ = polar_from_points(scene.mesh.vertices)
    gp, gt = np.meshgrid(
        np.arange(pan.min(), pan.max(), step_deg), np.arange(tilt.min(), tilt.max(), step_deg)
    )
    directions = beam_directions(gp, gt)
    hits = scene.hits(np.zeros(3), directions.reshape(-1, 3))
    normal = hits.normal.reshape(directions.shape)
    facing = np.sign(np.einsum("ijk,ijk->ij", normal, directions))
    return {
        "range": hits.range_m.reshape(gp.shape),
        "hit": hits.hit.reshape(gp.shape),
        "normal": -normal * facing[..., None],  # oriented towards the scanner
    }


def _crease_fraction(raster: dict[str, np.ndarray], angle_deg: float) -> float:
    """Share of neighbouring hits on one surface whose normals differ by over ``angle_deg``."""
    r, n, hit = raster["range"], raster["normal"], raster["hit"]
    both = hit[:, 1:] & hit[:, :-1]
    with np.errstate(invalid="ignore"):
        same_surface = both & (np.abs(r[:, 1:] - r[:, :-1]) < 0.01)
    cos = np.einsum("ijk,ijk->ij", n[:, 1:], n[:, :-1])
    return float((cos[same_surface] < np.cos(np.radians(angle_deg))).mean())


@pytest.fixture(scope="module")
def rasters(mesh_scenes: dict[str, MeshScene]) -> dict[str, dict[str, np.ndarray]]:
    return {name: _raster(mesh_scenes[name]) for name in NAMES}


def test_registry_lists_every_scene_with_a_one_line_description() -> None:
    listed = list_scenes()
    assert [name for name, _ in listed] == ["door", "chair", "figurine"]
    for _, description in listed:
        assert 10 < len(description) < 100
        assert "\n" not in description


def test_unknown_scene_names_the_known_ones() -> None:
    with pytest.raises(ValueError, match="door, chair, figurine"):
        build_scene("sofa")


def test_scenes_are_built_once_and_shared_read_only() -> None:
    mesh = build_scene("figurine")
    assert build_scene("figurine") is mesh
    with pytest.raises(ValueError, match="read-only"):
        mesh.vertices[0, 0] = 0.0


@pytest.mark.parametrize("name", NAMES)
def test_scene_is_non_empty_closed_and_outward(name: str) -> None:
    mesh = build_scene(name)
    assert len(mesh.triangles) > 10_000
    assert _closed_and_oriented(mesh)
    assert signed_volume(mesh) > 0
    assert mesh.name == name


@pytest.mark.parametrize("name", NAMES)
def test_scene_sits_one_to_one_and_a_half_metres_ahead(name: str) -> None:
    mesh = build_scene(name)
    lo, hi = mesh.bounds
    centre = (lo + hi) / 2
    assert 1.0 <= float(np.linalg.norm(centre)) <= 1.5
    assert abs(centre[0]) < 0.05
    assert abs(centre[1]) < 0.05
    assert np.linalg.norm(mesh.vertices, axis=1).min() > 0.85
    assert (mesh.vertices[:, 2] > 0.5).all()


def test_noise_free_scene_ranges_lie_on_the_mesh(scene: tuple[str, MeshScene]) -> None:
    name, mesh_scene = scene
    res = 360.0  # arc-seconds per position: a 0.1 degree raster
    pan, tilt, _ = polar_from_points(mesh_scene.mesh.vertices)
    pp, tt = np.meshgrid(
        np.arange(int(pan.min() * 10), int(pan.max() * 10), 3),
        np.arange(int(tilt.min() * 10), int(tilt.max() * 10), 3),
    )
    rf = Rangefinder(mesh_scene, RangefinderConfig(noise=NoiseModel(0, 0)))
    shots = rf.measure(pp.ravel(), tt.ravel(), res, res)
    valid = np.isfinite(shots.range_m)
    assert valid.mean() > 0.2, name
    points = points_from_polar(pp.ravel()[valid] / 10, tt.ravel()[valid] / 10, shots.range_m[valid])
    # An independent query: Open3D's distance from each point to the triangles.
    o3d = open3d()
    reference = o3d.t.geometry.RaycastingScene()
    reference.add_triangles(
        o3d.core.Tensor(mesh_scene.mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(mesh_scene.mesh.triangles.astype(np.uint32)),
    )
    distance = reference.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()
    assert distance.max() < 2e-5


def test_door_has_sharp_creases_and_chair_has_almost_none(
    rasters: dict[str, dict[str, np.ndarray]],
) -> None:
    door = _crease_fraction(rasters["door"], 30.0)
    chair = _crease_fraction(rasters["chair"], 30.0)
    assert door > 0.005
    assert chair < 0.005
    assert door > 4 * chair


def test_figurine_is_organic_and_chair_is_smooth(rasters: dict[str, dict[str, np.ndarray]]) -> None:
    # Curved detail everywhere: normals turn by more than 10 degrees between 0.1 deg samples.
    assert _crease_fraction(rasters["figurine"], 10.0) > 0.05
    assert _crease_fraction(rasters["chair"], 10.0) < 0.01


def test_door_window_is_an_opening_the_beam_passes_through(
    rasters: dict[str, dict[str, np.ndarray]],
) -> None:
    hit = rasters["door"]["hit"]
    # Misses with door on both sides along their row: the window opening.
    hit_left = np.maximum.accumulate(hit, axis=1)
    hit_right = np.maximum.accumulate(hit[:, ::-1], axis=1)[:, ::-1]
    enclosed = ~hit & hit_left & hit_right
    assert enclosed.sum() > 5000


def test_figurine_has_thin_parts_in_front_of_others(
    rasters: dict[str, dict[str, np.ndarray]],
) -> None:
    r = rasters["figurine"]["range"]
    with np.errstate(invalid="ignore"):
        jumps = np.abs(np.diff(r, axis=1)) > 0.02
    assert jumps.sum() > 50  # legs and horns against the body behind them


def test_primitives_are_closed_with_the_right_volume() -> None:
    box = rounded_box((0.3, 0.2, 0.1), 0.05, 0.01)
    a, b, c = 0.5, 0.3, 0.1  # the inner box, then add faces, quarter cylinders and the sphere
    r = 0.05
    expected = a * b * c + 2 * r * (a * b + a * c + b * c) + np.pi * r * r * (a + b + c)
    expected += 4 / 3 * np.pi * r**3
    assert signed_volume(box) == pytest.approx(expected, rel=2e-3)
    egg = ellipsoid((0, 0, 1), (1, 0, 0), (0.1, 0.05, 0.03), 60, 64, "egg")
    assert signed_volume(egg) == pytest.approx(4 / 3 * np.pi * 0.1 * 0.05 * 0.03, rel=5e-3)
    horn = tube([[0, 0, 0], [0, 0.1, 0], [0, 0.2, 0.05]], [0.02, 0.02, 0.0], 24, "horn")
    u, v = np.linspace(-0.5, 0.5, 51), np.linspace(-0.4, 0.4, 41)
    cells = np.ones((40, 50), dtype=bool)
    cells[10:20, 10:20] = False  # a hole
    slab = heightfield_slab(u, v, np.zeros((41, 51)), cells, 0.05, "slab")
    assert signed_volume(slab) == pytest.approx(0.05 * (0.8 * 1.0 - 0.2 * 0.2), rel=1e-9)
    for mesh in (box, egg, horn, slab):
        assert _closed_and_oriented(mesh), mesh.name
        assert signed_volume(mesh) > 0
