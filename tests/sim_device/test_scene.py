"""MeshScene: rays hit box meshes where the geometry says; bad meshes give clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from selscan.o3d import open3d
from sim_device.scene import Mesh, MeshError, MeshScene, read_mesh

SHARED_MESHES = Path(__file__).resolve().parents[3] / "shared" / "meshes"

# The box [-0.5, 0.5] x [-0.5, 0.5] x [1, 2]: one metre in front of the scanner.
BOX_LO = np.array([-0.5, -0.5, 1.0])
BOX_HI = np.array([0.5, 0.5, 2.0])


def _box_mesh() -> Mesh:
    o3d = open3d()
    box = o3d.geometry.TriangleMesh.create_box(1.0, 1.0, 1.0)
    box.translate(BOX_LO)
    return Mesh.from_open3d(box, name="box")


@pytest.fixture(scope="module")
def box_scene() -> MeshScene:
    return MeshScene.from_mesh(_box_mesh())


def _slab(origin: np.ndarray, direction: np.ndarray) -> tuple[float, float]:
    """Entry and exit parameters of a ray through the box (slab method), as a reference."""
    with np.errstate(all="ignore"):
        t1 = (BOX_LO - origin) / direction
        t2 = (BOX_HI - origin) / direction
    lo = np.where(
        direction == 0,
        np.where((origin >= BOX_LO) & (origin <= BOX_HI), -np.inf, np.inf),
        np.minimum(t1, t2),
    )
    hi = np.where(
        direction == 0,
        np.where((origin >= BOX_LO) & (origin <= BOX_HI), np.inf, -np.inf),
        np.maximum(t1, t2),
    )
    return float(lo.max()), float(hi.min())


unit = st.floats(-1.0, 1.0, allow_nan=False)
coordinate = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.tuples(unit, unit, unit), st.tuples(coordinate, coordinate, coordinate))
def test_ray_hits_the_box_where_the_slab_method_says(
    box_scene: MeshScene, d: tuple[float, float, float], o: tuple[float, float, float]
) -> None:
    direction = np.array(d)
    length = np.linalg.norm(direction)
    assume(length > 0.1)
    direction /= length
    origin = np.array(o)
    # Origins on a face plane are ambiguous once rounded to float32.
    assume(np.minimum(abs(origin - BOX_LO), abs(origin - BOX_HI)).min() > 1e-4)
    t_in, t_out = _slab(origin, direction)
    # Keep away from edges and corners, where float32 may decide either way.
    assume(abs(t_out - t_in) > 1e-3 and abs(t_in) > 1e-3 and abs(t_out) > 1e-3)
    inside = t_in < 0 < t_out
    expected = (t_out if inside else t_in) if t_in <= t_out and t_out > 0 else np.inf
    got = box_scene.cast(origin, direction[None, :] * 3.0)
    assert got.shape == (1,)
    if np.isinf(expected):
        assert np.isinf(got[0])
    else:
        assert got[0] == pytest.approx(expected, abs=2e-5)


@settings(max_examples=100, deadline=None)
@given(st.floats(-0.45, 0.45), st.floats(-0.45, 0.45))
def test_front_face_hit_point_normal_and_incidence(
    box_scene: MeshScene, x: float, y: float
) -> None:
    direction = np.array([[x, y, 1.0]])
    hits = box_scene.hits(np.zeros(3), direction)
    unit_dir = direction[0] / np.linalg.norm(direction[0])
    point = hits.range_m[0] * unit_dir
    assert point[2] == pytest.approx(1.0, abs=1e-6)
    assert point[:2] == pytest.approx([x, y], abs=1e-6)
    assert abs(hits.normal[0] @ [0, 0, 1.0]) == pytest.approx(1.0)
    assert hits.cos_incidence[0] == pytest.approx(unit_dir[2], abs=1e-6)
    assert hits.triangle[0] >= 0


def test_misses_are_inf_and_batches_agree(box_scene: MeshScene) -> None:
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(5000, 3))
    whole = box_scene.hits(np.zeros(3), directions)
    pieces = box_scene.hits(np.zeros(3), directions, batch=777)
    np.testing.assert_array_equal(whole.range_m, pieces.range_m)
    np.testing.assert_array_equal(whole.triangle, pieces.triangle)
    missed = ~whole.hit
    assert missed.any()
    assert whole.hit.any()
    assert np.isinf(whole.range_m[missed]).all()
    assert (whole.triangle[missed] == -1).all()
    assert (whole.cos_incidence[missed] == 0).all()
    assert whole.range_m.dtype == np.float64
    # Backwards rays (z <= 0) from the origin can never reach a box in front.
    assert np.isinf(whole.range_m[directions[:, 2] <= 0]).all()


def test_per_ray_origins(box_scene: MeshScene) -> None:
    origins = np.array([[0.0, 0.0, 0.0], [0.2, 0.1, 0.5], [0.0, 0.0, 1.5]])
    directions = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(box_scene.cast(origins, directions), [1.0, 0.5, 0.5], atol=1e-6)


@pytest.mark.parametrize(
    ("origins", "directions", "message"),
    [
        (np.zeros(3), np.zeros((2, 2)), "directions must have shape"),
        (np.zeros((3, 3)), np.ones((2, 3)), "origins must have shape"),
        (np.zeros(3), [[0.0, 0.0, 0.0]], "non-zero"),
        (np.zeros(3), [[np.nan, 0.0, 1.0]], "finite"),
    ],
)
def test_bad_rays_are_rejected(
    box_scene: MeshScene, origins: object, directions: object, message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        box_scene.cast(origins, directions)  # type: ignore[arg-type]


def test_from_mesh_accepts_legacy_and_tensor_meshes() -> None:
    o3d = open3d()
    legacy = o3d.geometry.TriangleMesh.create_box()
    legacy.translate((-0.5, -0.5, 1.0))
    tensor = o3d.t.geometry.TriangleMesh.from_legacy(legacy)
    for mesh in (legacy, tensor):
        scene = MeshScene.from_mesh(mesh)
        assert scene.cast(np.zeros(3), [[0.0, 0.0, 1.0]])[0] == pytest.approx(1.0, abs=1e-6)
    with pytest.raises(MeshError, match="expected an Open3D TriangleMesh"):
        MeshScene.from_mesh("not a mesh")


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".stl", ".off", ".gltf"])
def test_from_file_reads_every_format_open3d_writes(tmp_path: Path, suffix: str) -> None:
    o3d = open3d()
    path = tmp_path / f"box{suffix}"
    legacy = _box_mesh().to_open3d()
    assert o3d.io.write_triangle_mesh(str(path), legacy)
    scene = MeshScene.from_file(path)
    assert len(scene.mesh.triangles) == 12
    rays = np.array([[0.0, 0.0, 1.0], [0.3, -0.2, 1.0], [0.0, 1.0, 0.0]])
    expected = MeshScene.from_mesh(_box_mesh()).cast(np.zeros(3), rays)
    np.testing.assert_allclose(scene.cast(np.zeros(3), rays), expected, atol=1e-6)


def _write(path: Path, content: bytes) -> Path:
    path.write_bytes(content)
    return path


POINT_CLOUD_PLY = b"""ply
format ascii 1.0
element vertex 3
property float x
property float y
property float z
end_header
0 0 0
1 0 0
0 1 0
"""


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("garbage.ply", b"\x00\x01 not a ply", "corrupt"),
        ("empty.obj", b"", "empty, corrupt"),
        ("cloud.ply", POINT_CLOUD_PLY, "no triangles"),
        ("mesh.xyz", b"0 0 0\n", "unknown mesh format"),
    ],
)
def test_bad_files_raise_mesh_error_naming_file_and_problem(
    tmp_path: Path, name: str, content: bytes, message: str
) -> None:
    path = _write(tmp_path / name, content)
    with pytest.raises(MeshError, match=message) as info:
        MeshScene.from_file(path)
    assert name in str(info.value)
    assert isinstance(info.value, ValueError)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(MeshError, match="no such mesh file"):
        read_mesh(tmp_path / "nope.ply")
    with pytest.raises(MeshError, match="not a regular file"):
        read_mesh(tmp_path)


def test_bad_reads_print_nothing_on_stdout(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    # The emulator's first stdout line is its URL: Open3D's warnings must not reach stdout.
    path = _write(tmp_path / "garbage.ply", b"junk")
    with pytest.raises(MeshError):
        read_mesh(path)
    assert capfd.readouterr().out == ""


@pytest.mark.parametrize(
    ("vertices", "triangles", "message"),
    [
        (np.zeros((0, 3)), np.zeros((0, 3)), "empty"),
        (np.zeros((3, 3)), np.zeros((0, 3)), "no triangles"),
        ([[0, 0, 0], [1, 0, np.nan], [0, 1, 0]], [[0, 1, 2]], "NaN"),
        (np.eye(3), [[0, 1, 3]], "indices must lie"),
        (np.zeros((3, 2)), [[0, 1, 2]], r"shape \(n, 3\)"),
    ],
)
def test_malformed_arrays_raise(vertices: object, triangles: object, message: str) -> None:
    with pytest.raises(MeshError, match=message):
        Mesh(np.asarray(vertices, dtype=float), np.asarray(triangles, dtype=np.int32))


def test_transformed_keeps_outward_winding_under_a_mirror() -> None:
    mesh = _box_mesh()
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    flipped = mesh.transformed(mirror)
    a = mesh.to_open3d()
    b = flipped.to_open3d()
    assert a.is_watertight()
    assert b.is_watertight()
    a.compute_triangle_normals()
    b.compute_triangle_normals()
    # Outward normals: the face with the largest z centroid points along +z in both.
    for m in (a, b):
        tri = np.asarray(m.triangles)
        centroid_z = np.asarray(m.vertices)[tri].mean(axis=1)[:, 2]
        assert np.asarray(m.triangle_normals)[centroid_z.argmax(), 2] > 0.99


@pytest.mark.skipif(not SHARED_MESHES.is_dir(), reason="../shared/meshes is not available")
@pytest.mark.parametrize(
    "name",
    ["triceratops.obj", "fandisk.obj", "rocker-arm.obj", "sofa-03.ply", "stanford-bunny.obj"],
)
def test_shared_meshes_load(name: str) -> None:
    path = SHARED_MESHES / name
    if not path.exists():
        pytest.skip(f"{path} is missing")
    scene = MeshScene.from_file(path)
    assert len(scene.mesh.triangles) > 1000
    lo, hi = scene.mesh.bounds
    # A grid of parallel rays from in front of the box: many hit, all inside the bounds.
    xs = np.linspace(lo[0], hi[0], 21)
    ys = np.linspace(lo[1], hi[1], 21)
    gx, gy = np.meshgrid(xs, ys)
    z0 = lo[2] - scene.mesh.diagonal_m
    origins = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z0)])
    ranges = scene.cast(origins, np.tile([0.0, 0.0, 1.0], (gx.size, 1)))
    hit = np.isfinite(ranges)
    assert hit.mean() > 0.2
    z = z0 + ranges[hit]
    assert (z >= lo[2] - 1e-4 * scene.mesh.diagonal_m).all()
    assert (z <= hi[2] + 1e-4 * scene.mesh.diagonal_m).all()
