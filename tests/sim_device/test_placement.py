"""Auto placement gives the requested diagonal and distance; PLY export round-trips."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_device.placement import auto_place, auto_transform, export_ply
from sim_device.scene import Mesh, MeshError, MeshScene, read_mesh
from sim_device.scenes import build_scene

SHARED_MESHES = Path(__file__).resolve().parents[3] / "shared" / "meshes"


def _tetra(scale: float, offset: tuple[float, float, float]) -> Mesh:
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]], dtype=float) * scale
    triangles = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return Mesh(vertices + np.asarray(offset), triangles, name="tetra")


@settings(max_examples=60, deadline=None)
@given(
    st.floats(1e-3, 1e4),
    st.tuples(*[st.floats(-1e3, 1e3)] * 3),
    st.floats(0.05, 2.0),
    st.floats(0.1, 5.0),
)
def test_auto_place_gives_the_requested_diagonal_and_distance(
    scale: float, offset: tuple[float, float, float], size: float, extra: float
) -> None:
    distance = size / 2 + extra
    placed = auto_place(_tetra(scale, offset), size, distance)
    lo, hi = placed.mesh.bounds
    assert placed.mesh.diagonal_m == pytest.approx(size, rel=1e-9)
    np.testing.assert_allclose((lo + hi) / 2, [0.0, 0.0, distance], atol=1e-9 * (1 + distance))
    assert placed.scale == pytest.approx(size / (scale * np.sqrt(14)), rel=1e-9)
    # The transform maps the original vertices onto the placed ones.
    original = np.column_stack([_tetra(scale, offset).vertices, np.ones(4)])
    np.testing.assert_allclose((original @ placed.transform.T)[:, :3], placed.mesh.vertices)


def test_placement_is_recorded_and_printable() -> None:
    placed = auto_place(_tetra(10.0, (5.0, 5.0, 5.0)), 0.3, 1.2)
    record = json.loads(json.dumps(placed.as_record()))
    np.testing.assert_allclose(record["transform"], placed.transform)
    assert record["diagonal_m"] == pytest.approx(0.3)
    text = placed.describe()
    assert "scale" in text
    assert "1.2000" in text
    assert "transform [" in text


@pytest.mark.parametrize(
    ("size", "distance", "message"),
    [
        (0.0, 1.0, "--size must be a positive"),
        (float("nan"), 1.0, "--size must be a positive"),
        (0.3, -1.0, "--distance must be a positive"),
        (3.0, 1.0, "too close"),
    ],
)
def test_bad_placement_arguments(size: float, distance: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        auto_transform(_tetra(1.0, (0, 0, 0)), size, distance)


def test_a_mesh_without_extent_cannot_be_scaled() -> None:
    point = Mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), name="dot")
    with pytest.raises(MeshError, match="dot: all vertices coincide"):
        auto_place(point, 0.3, 1.0)


def test_export_ply_round_trips_a_scene(tmp_path: Path) -> None:
    mesh = build_scene("figurine")
    path = export_ply(mesh, tmp_path / "figurine.ply")
    back = read_mesh(path)
    assert len(back.triangles) == len(mesh.triangles)
    np.testing.assert_allclose(back.vertices, mesh.vertices, atol=1e-6)
    assert list(tmp_path.iterdir()) == [path]  # no scratch file left behind


def test_export_refuses_other_formats_and_missing_directories(tmp_path: Path) -> None:
    mesh = _tetra(1.0, (0, 0, 1))
    with pytest.raises(ValueError, match=r"ending in \.ply"):
        export_ply(mesh, tmp_path / "mesh.obj")
    with pytest.raises(OSError, match="does not exist"):
        export_ply(mesh, tmp_path / "no" / "mesh.ply")


@pytest.mark.skipif(not SHARED_MESHES.is_dir(), reason="../shared/meshes is not available")
def test_placed_shared_mesh_is_hit_straight_ahead() -> None:
    path = SHARED_MESHES / "triceratops.obj"
    if not path.exists():
        pytest.skip(f"{path} is missing")
    placed = auto_place(read_mesh(path), 0.3, 1.2)
    scene = MeshScene.from_mesh(placed.mesh)
    lo, hi = placed.mesh.bounds
    rng_ = scene.cast(np.zeros(3), [[0.0, 0.0, 1.0]])[0]
    assert lo[2] <= rng_ <= hi[2]
