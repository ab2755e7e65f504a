"""Generated scenes: closed meshes of the right size and kind, one per seed, and scannable."""

from __future__ import annotations

import math

import numpy as np
import pytest

from selscan.geometry import beam_directions, polar_from_points
from sim_device.generated_scenes import GENERATED, relief_bumps
from sim_device.options import EmulatorOptions
from sim_device.scene import Mesh, MeshScene
from sim_device.scenes import SCENES, build_scene, list_generated, list_scenes
from sim_device.shapes import signed_volume

from test_scenes import _closed_and_oriented  # isort: skip

FAMILIES = list(GENERATED)
SEEDS = (0, 1, 2)


def _range_grid(mesh: Mesh, step_deg: float) -> np.ndarray:
    """Noise-free ranges (NaN for a miss) of a raster over the mesh's angular extent."""
    pan, tilt, _ = polar_from_points(np.asarray(mesh.vertices, dtype=np.float64))
    gp, gt = np.meshgrid(
        np.arange(pan.min() - 1, pan.max() + 1, step_deg),
        np.arange(tilt.min() - 1, tilt.max() + 1, step_deg),
    )
    hits = MeshScene.from_mesh(mesh).hits(np.zeros(3), beam_directions(gp, gt).reshape(-1, 3))
    r = np.where(hits.hit, hits.range_m, np.nan)
    return np.asarray(r.reshape(gp.shape), dtype=np.float64)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("family", FAMILIES)
def test_generated_scene_is_closed_outward_sized_and_placed(family: str, seed: int) -> None:
    mesh = build_scene(f"{family}:{seed}")
    assert mesh.name == f"{family}:{seed}"
    assert _closed_and_oriented(mesh)
    assert signed_volume(mesh) > 0
    assert np.isfinite(mesh.vertices).all()
    assert 0.3 <= mesh.diagonal_m <= 0.56
    lo, hi = mesh.bounds
    centre = (lo + hi) / 2
    assert 1.05 <= float(np.linalg.norm(centre)) <= 1.45
    assert (mesh.vertices[:, 2] > 0.7).all()


@pytest.mark.parametrize("family", FAMILIES)
def test_the_same_seed_gives_the_same_mesh_and_another_seed_another(family: str) -> None:
    first, again, other = GENERATED[family](3), GENERATED[family](3), GENERATED[family](4)
    np.testing.assert_array_equal(first.vertices, again.vertices)
    np.testing.assert_array_equal(first.triangles, again.triangles)
    assert first.vertices.shape != other.vertices.shape or not np.allclose(
        first.vertices, other.vertices, atol=1e-3
    )
    sizes = {tuple(np.round(GENERATED[family](s).bounds[1] - GENERATED[family](s).bounds[0], 3))
             for s in range(4)}  # fmt: skip
    assert len(sizes) == 4  # the seed varies the size, not only the placement


@pytest.mark.parametrize("family", FAMILIES)
def test_a_bare_family_name_is_seed_zero_and_is_found_by_lookup(family: str) -> None:
    assert build_scene(family) is build_scene(f"{family}:0")
    assert family in SCENES
    assert f"{family}:12" in SCENES
    assert family not in list(SCENES)  # listing stays the fixed built-ins
    EmulatorOptions(scene=f"{family}:5")  # accepted wherever a scene name goes


@pytest.mark.parametrize("name", ["keys:x", "keys:-1", "keys:1.5", "cube:3", "keys:"])
def test_a_malformed_generated_name_is_refused_with_the_syntax(name: str) -> None:
    assert name not in SCENES
    with pytest.raises(ValueError, match=r"keys:SEED.*whole number"):
        build_scene(name)


def test_generated_families_are_listed_apart_from_the_built_ins() -> None:
    assert [name for name, _ in list_generated()] == [f"{f}:SEED" for f in FAMILIES]
    assert [name for name, _ in list_scenes()] == ["door", "chair", "figurine"]
    assert all(10 < len(text) < 100 for _, text in list_generated())


def test_keys_have_steps_between_neighbouring_coarse_rays() -> None:
    r = _range_grid(build_scene("keys:1"), 0.5)
    with np.errstate(invalid="ignore"):
        steps = (np.abs(np.diff(r, axis=1)) > 0.006).sum() + (
            np.abs(np.diff(r, axis=0)) > 0.006
        ).sum()
    assert steps > 100  # dozens of keys, each with walls on several sides


def test_relief_bumps_are_low_and_smooth() -> None:
    mesh = GENERATED["relief"](2)
    # Relief height: spread of the front face along the plate's normal (its thinnest axis).
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    normal = np.linalg.svd(centred, full_matrices=False)[2][2]
    height = centred @ normal
    thickness = height.max() - height.min()
    assert 0.02 < thickness < 0.02 + 0.0081  # the plate plus bumps of at most 8 mm


def test_wire_bars_are_about_one_coarse_ray_spacing_thick() -> None:
    hit = np.isfinite(_range_grid(build_scene("wire:0"), 0.1))
    padded = np.pad(hit, ((0, 0), (1, 1))).astype(np.int8)
    edges = np.diff(padded, axis=1)
    lengths = np.nonzero(edges < 0)[1] - np.nonzero(edges > 0)[1]  # runs of hits along rows
    assert lengths.size > 100
    # Across an upright or a spindle a run spans a few 0.1 deg rays: 0.5 deg is ~10 mm.
    assert np.median(lengths) <= 7
    assert hit.mean() < 0.2  # mostly background: a frame, not a panel


def _bends(name: str) -> np.ndarray:
    """Second differences of range along rows at 0.5 deg, over the ray spacing."""
    r = _range_grid(build_scene(name), 0.5)
    bend = np.abs(r[:, 2:] - 2 * r[:, 1:-1] + r[:, :-2]) / (r[:, 1:-1] * math.radians(0.5))
    return np.asarray(bend[np.isfinite(bend)])


def test_dome_is_smooth_where_keys_are_not() -> None:
    dome, keys = _bends("dome:1"), _bends("keys:1")
    assert dome.size > 300
    assert keys.size > 300
    assert (dome > 0.5).mean() < 0.1  # a few near the outline, seen at grazing incidence
    assert (keys > 0.5).mean() > 0.25


@pytest.mark.parametrize("family", FAMILIES)
def test_the_emulator_scans_each_family_through_a_scansim_url(family: str) -> None:
    from drivers.registry import create_driver
    from selscan.windows import ScanWindow
    from sim_device.urlhandler import register_url_handler

    register_url_handler()
    mesh = build_scene(f"{family}:1")
    pan, tilt, _ = polar_from_points(np.asarray(mesh.vertices, dtype=np.float64))
    window = ScanWindow.square((pan.min(), pan.max()), (tilt.min(), tilt.max()), 1.0)
    driver = create_driver("serial", f"scansim://?scene={family}:1&seed=3&noise=0.2,0")
    driver.open()
    try:
        blocks = list(driver.raster(window))
    finally:
        driver.close()
    r = np.concatenate([b.range_m for b in blocks])
    assert r.size > 100
    hit = r[np.isfinite(r)]
    assert hit.size > 10
    lo, hi = mesh.bounds
    assert (hit > np.linalg.norm(lo + hi) / 2 - 0.4).all()
    assert (hit < np.linalg.norm(lo + hi) / 2 + 0.4).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_relief_bumps_name_crowns_that_lie_on_the_mesh(seed: int) -> None:
    from selscan.o3d import open3d

    mesh = build_scene(f"relief:{seed}")
    bumps = relief_bumps(seed)
    assert 3 <= len(bumps) <= 5
    o3d = open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(mesh.triangles.astype(np.uint32)),
    )
    crowns = np.array([b.crown for b in bumps], dtype=np.float32)
    assert scene.compute_distance(o3d.core.Tensor(crowns)).numpy().max() < 5e-4
    assert all(0.0025 <= b.height_m <= 0.008 and 0.012 <= b.sigma_m <= 0.025 for b in bumps)
