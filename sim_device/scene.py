"""The emulator's world: a triangle mesh and batch ray casting against it.

The device answers every laser shot by casting a ray into a :class:`MeshScene`, Open3D's
``RaycastingScene`` (Embree) underneath. Rays go in as float32 batches, so a whole raster row
costs one call; ranges come back as float64 with ``inf`` for a miss. Meshes are plain
:class:`Mesh` arrays in scanner-frame metres, read from any format Open3D reads or built in
code (:mod:`sim_device.scenes`). Open3D is imported only through :mod:`selscan.o3d`.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from selscan.o3d import open3d

FloatArray = npt.NDArray[np.float64]
IndexArray = npt.NDArray[np.int32]

#: File extensions ``open3d.io.read_triangle_mesh`` understands.
MESH_EXTENSIONS = (".ply", ".obj", ".stl", ".off", ".gltf", ".glb", ".fbx")

#: Rays per Open3D call; bounds the float32 staging buffers to about 100 MB.
DEFAULT_BATCH = 1 << 21

_WARM_UP_RAY = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]], dtype=np.float32)


def _writeable(array: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """``array`` itself if it is writeable, else a copy: what Open3D's vector types accept."""
    return array if array.flags.writeable else array.copy()


class MeshError(ValueError):
    """A mesh that cannot be used: missing, unreadable, empty, no triangles, bad numbers."""


@dataclass(frozen=True)
class Mesh:
    """An indexed triangle mesh in scanner-frame metres.

    Attributes
    ----------
    vertices : (n, 3) float64
        Vertex positions.
    triangles : (m, 3) int32
        Vertex indices per triangle, counter-clockwise seen from outside.
    name : str
        Where the mesh came from (a file path or a scene name), for messages.
    """

    vertices: FloatArray
    triangles: IndexArray
    name: str = "mesh"

    def __post_init__(self) -> None:
        vertices = np.ascontiguousarray(self.vertices, dtype=np.float64)
        triangles = np.ascontiguousarray(self.triangles, dtype=np.int32)
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "triangles", triangles)
        _validate(vertices, triangles, self.name)

    @property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """Axis-aligned bounding box ``(min (3,), max (3,))`` of the vertices."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    @property
    def diagonal_m(self) -> float:
        """Length of the bounding-box diagonal in metres."""
        lo, hi = self.bounds
        return float(np.linalg.norm(hi - lo))

    def transformed(self, transform: npt.ArrayLike, name: str | None = None) -> Mesh:
        """A copy with a 4x4 homogeneous transform applied to the vertices.

        Triangles are re-wound if the transform mirrors, so normals keep pointing outwards.
        """
        matrix = np.asarray(transform, dtype=np.float64).reshape(4, 4)
        vertices = self.vertices @ matrix[:3, :3].T + matrix[:3, 3]
        triangles = self.triangles
        if np.linalg.det(matrix[:3, :3]) < 0:
            triangles = triangles[:, ::-1]
        return Mesh(vertices, triangles, self.name if name is None else name)

    def to_open3d(self) -> Any:
        """The mesh as a legacy ``open3d.geometry.TriangleMesh`` (e.g. to write it).

        Works on read-only arrays (the cached built-in scenes): Open3D's vectors copy the data
        in any case, but their constructors refuse a buffer that is not writeable.
        """
        o3d = open3d()
        mesh = o3d.geometry.TriangleMesh(
            o3d.utility.Vector3dVector(_writeable(self.vertices)),
            o3d.utility.Vector3iVector(_writeable(self.triangles)),
        )
        mesh.compute_vertex_normals()
        return mesh

    @classmethod
    def from_open3d(cls, mesh: Any, name: str = "mesh") -> Mesh:
        """Wrap a legacy or tensor Open3D triangle mesh (copies the arrays).

        Raises
        ------
        MeshError
            The object is not a triangle mesh, or it is empty or malformed.
        """
        o3d = open3d()
        if isinstance(mesh, o3d.t.geometry.TriangleMesh):
            if "indices" not in mesh.triangle or "positions" not in mesh.vertex:
                raise MeshError(f"{name}: the tensor mesh has no triangles")
            vertices = mesh.vertex.positions.numpy()
            triangles = mesh.triangle.indices.numpy()
        elif isinstance(mesh, o3d.geometry.TriangleMesh):
            vertices = np.asarray(mesh.vertices)
            triangles = np.asarray(mesh.triangles)
        else:
            raise MeshError(
                f"{name}: expected an Open3D TriangleMesh (legacy or tensor) or a Mesh, "
                f"got {type(mesh).__name__}"
            )
        return cls(np.array(vertices, dtype=np.float64), np.array(triangles), name)


def _validate(vertices: FloatArray, triangles: IndexArray, name: str) -> None:
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise MeshError(f"{name}: vertices must have shape (n, 3), got {vertices.shape}")
    if triangles.ndim != 2 or triangles.shape[1] != 3:
        raise MeshError(f"{name}: triangles must have shape (m, 3), got {triangles.shape}")
    if vertices.shape[0] == 0:
        raise MeshError(f"{name}: the mesh is empty (no vertices)")
    if triangles.shape[0] == 0:
        raise MeshError(
            f"{name}: the mesh has {vertices.shape[0]} vertices but no triangles "
            "(a point cloud?); the emulator needs a surface"
        )
    if not np.isfinite(vertices).all():
        raise MeshError(f"{name}: some vertex coordinates are NaN or infinite")
    if triangles.min() < 0 or triangles.max() >= vertices.shape[0]:
        raise MeshError(
            f"{name}: triangle indices must lie in [0, {vertices.shape[0] - 1}], "
            f"found [{triangles.min()}, {triangles.max()}]"
        )


def read_mesh(path: str | os.PathLike[str]) -> Mesh:
    """Read a triangle mesh from any file Open3D reads (PLY, OBJ, STL, OFF, glTF/GLB, FBX).

    Coordinates are taken as scanner-frame metres, as given.

    Raises
    ------
    MeshError
        The file is missing, unreadable, of an unknown format, empty or has no triangles.
    """
    file = Path(path)
    if not file.exists():
        raise MeshError(f"{file}: no such mesh file; check the path")
    if not file.is_file():
        raise MeshError(f"{file}: not a regular file")
    if not os.access(file, os.R_OK):
        raise MeshError(f"{file}: the mesh file is not readable (permissions)")
    if file.suffix.lower() not in MESH_EXTENSIONS:
        raise MeshError(
            f"{file}: unknown mesh format {file.suffix!r}; use one of {', '.join(MESH_EXTENSIONS)}"
        )
    o3d = open3d()
    # Open3D reports read failures as warnings on stdout, which is the emulator's
    # announcement channel, and its readers (RPly) print to the C stderr ahead of our own
    # message: silence both, and say what went wrong ourselves, quoting the reader.
    with (
        o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error),
        _captured_native_stderr() as native,
    ):
        legacy = o3d.io.read_triangle_mesh(str(file))
    if len(legacy.vertices) == 0:
        said = " ".join(native.text.split())
        raise MeshError(
            f"{file}: Open3D read no vertices; the file is empty, corrupt or not a mesh in "
            f"{file.suffix[1:].upper()} format" + (f" (the reader said: {said})" if said else "")
        )
    return Mesh.from_open3d(legacy, name=str(file))


@dataclass
class _NativeOutput:
    text: str = ""


@contextlib.contextmanager
def _captured_native_stderr() -> Iterator[_NativeOutput]:
    """Catch what native code writes to file descriptor 2 while the block runs.

    Open3D's C readers write straight to the process's stderr, below Python's ``sys.stderr``,
    so only swapping the descriptor itself keeps them quiet. The text is kept for the error.
    """
    out = _NativeOutput()
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as sink:
            os.dup2(sink.fileno(), 2)
            try:
                yield out
            finally:
                os.dup2(saved, 2)
                sink.seek(0)
                out.text = sink.read(4096).decode("utf-8", "replace")
    finally:
        os.close(saved)


@dataclass(frozen=True)
class RayHits:
    """What a batch of rays hit; every array has one row per ray.

    Attributes
    ----------
    range_m : (n,) float64
        Distance along each (unit) direction to the first hit; ``inf`` for a miss.
    normal : (n, 3) float64
        Unit normal of the hit triangle (as wound in the mesh); zeros for a miss.
    cos_incidence : (n,) float64
        ``|cos|`` of the angle between the ray and the surface normal, in [0, 1]; 0 for a miss.
    triangle : (n,) int64
        Index of the hit triangle; -1 for a miss.
    """

    range_m: FloatArray
    normal: FloatArray
    cos_incidence: FloatArray
    triangle: npt.NDArray[np.int64]

    @property
    def hit(self) -> npt.NDArray[np.bool_]:
        """(n,) bool, True where the ray hit the mesh."""
        return np.isfinite(self.range_m)


class MeshScene:
    """A mesh ready for batch ray casting.

    Build it with :meth:`from_file` or :meth:`from_mesh`; it is immutable afterwards and safe
    to cast into from one thread at a time.
    """

    def __init__(self, mesh: Mesh, *, nthreads: int = 0) -> None:
        o3d = open3d()
        self.mesh = mesh
        self.nthreads = nthreads
        tensor_mesh = o3d.t.geometry.TriangleMesh()
        tensor_mesh.vertex.positions = o3d.core.Tensor(mesh.vertices.astype(np.float32))
        tensor_mesh.triangle.indices = o3d.core.Tensor(mesh.triangles)
        self._scene = o3d.t.geometry.RaycastingScene(nthreads=nthreads)
        self._scene.add_triangles(tensor_mesh)
        self._o3d = o3d
        # Embree builds its tree lazily on the first cast; do it now, so that the first
        # raster row is not the one that pays for it.
        self._scene.cast_rays(
            o3d.core.Tensor(np.zeros((1, 6), dtype=np.float32)), nthreads=nthreads
        )

    @classmethod
    def from_file(cls, path: str | os.PathLike[str], *, nthreads: int = 0) -> MeshScene:
        """Read a mesh file (see :func:`read_mesh`) and build its scene.

        Raises
        ------
        MeshError
            The file is missing, unreadable, empty or has no triangles.
        """
        return cls(read_mesh(path), nthreads=nthreads)

    @classmethod
    def from_mesh(cls, mesh: Mesh | Any, *, nthreads: int = 0) -> MeshScene:
        """Build a scene from a :class:`Mesh` or a legacy/tensor Open3D triangle mesh."""
        if not isinstance(mesh, Mesh):
            mesh = Mesh.from_open3d(mesh)
        return cls(mesh, nthreads=nthreads)

    def cast(
        self, origins: npt.ArrayLike, directions: npt.ArrayLike, *, batch: int = DEFAULT_BATCH
    ) -> FloatArray:
        """Ranges to the first hit along each ray.

        Parameters
        ----------
        origins, directions : (n, 3) float
            Ray origins in metres and directions; the directions are normalised here, so the
            range is in metres whatever their length. An origin of shape (3,) is shared.
        batch : int
            Rays per Open3D call.

        Returns
        -------
        (n,) float64
            Range in metres, ``inf`` where the ray misses the mesh.
        """
        rays = _rays(origins, directions)
        range_m = np.full(rays.shape[0], np.inf)
        for start, answer in self._batches(rays, batch):
            range_m[start : start + len(answer["t_hit"])] = answer["t_hit"].numpy()
        range_m[~np.isfinite(range_m)] = np.inf
        return range_m

    def hits(
        self, origins: npt.ArrayLike, directions: npt.ArrayLike, *, batch: int = DEFAULT_BATCH
    ) -> RayHits:
        """Ranges, hit normals and incidence cosines of a batch of rays (see :meth:`cast`)."""
        rays = _rays(origins, directions)
        n = rays.shape[0]
        range_m = np.full(n, np.inf)
        normal = np.zeros((n, 3))
        triangle = np.full(n, -1, dtype=np.int64)
        for start, answer in self._batches(rays, batch):
            stop = start + len(answer["t_hit"])
            range_m[start:stop] = answer["t_hit"].numpy()
            normal[start:stop] = answer["primitive_normals"].numpy()
            triangle[start:stop] = answer["primitive_ids"].numpy()
        missed = ~np.isfinite(range_m)
        range_m[missed] = np.inf
        normal[missed] = 0.0
        triangle[missed] = -1
        cos_incidence = np.abs(np.einsum("ij,ij->i", normal, rays[:, 3:]))
        return RayHits(range_m, normal, np.minimum(cos_incidence, 1.0), triangle)

    def _batches(
        self, rays: npt.NDArray[np.float32], batch: int
    ) -> Iterator[tuple[int, dict[str, Any]]]:
        """Open3D's answers for consecutive slices of at most ``batch`` rays."""
        step = max(1, int(batch))
        for start in range(0, rays.shape[0], step):
            chunk = self._o3d.core.Tensor(rays[start : start + step])
            yield start, self._scene.cast_rays(chunk, nthreads=self.nthreads)


def _rays(origins: npt.ArrayLike, directions: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """Pack origins and unit directions into Open3D's (n, 6) float32 ray layout."""
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim == 1:
        d = d.reshape(1, -1)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"directions must have shape (n, 3), got {np.shape(directions)}")
    o = np.asarray(origins, dtype=np.float64)
    if o.shape not in ((3,), d.shape):
        raise ValueError(
            f"origins must have shape (3,) or {d.shape} like the directions, got {o.shape}"
        )
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    if not (np.isfinite(length).all() and np.isfinite(o).all()):
        raise ValueError("ray origins and directions must be finite numbers")
    if (length == 0).any():
        raise ValueError("ray directions must be non-zero vectors")
    rays = np.zeros((d.shape[0], 6), dtype=np.float32)
    rays[:, :3] = o
    rays[:, 3:] = d / length[:, None]
    return rays
