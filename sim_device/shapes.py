"""Closed triangle-mesh primitives for the built-in scenes, generated with numpy.

Each primitive returns a watertight :class:`~sim_device.scene.Mesh` with outward normals:
a height-field slab (a panel with a relief on its front and a flat back, any outline), a
rounded box (a box with its edges and corners rounded by a given radius) and a swept tube
(rings along a centre line, closed by poles, e.g. an ellipsoid, a horn or a leg).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from sim_device.scene import FloatArray, IndexArray, Mesh

BoolArray = npt.NDArray[np.bool_]
#: ``bump(along (k, 1) in [0, 1], theta (1, m) radians) -> radius factor (k, m)``.
RadialBump = Callable[[FloatArray, FloatArray], FloatArray]


def merge(meshes: Sequence[Mesh], name: str) -> Mesh:
    """One mesh holding all the parts (they may overlap; ray casting sees the outer hull)."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    vertices = np.concatenate([m.vertices for m in meshes])
    triangles = np.concatenate([m.triangles + off for m, off in zip(meshes, offsets, strict=True)])
    return Mesh(vertices, triangles, name)


def signed_volume(mesh: Mesh) -> float:
    """Volume enclosed by a closed mesh; positive when its normals point outwards."""
    a, b, c = (mesh.vertices[mesh.triangles[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _outward(vertices: FloatArray, triangles: IndexArray, name: str) -> Mesh:
    mesh = Mesh(vertices, triangles, name)
    if signed_volume(mesh) < 0:
        mesh = Mesh(vertices, triangles[:, ::-1], name)
    return mesh


def _compact(vertices: FloatArray, triangles: IndexArray) -> tuple[FloatArray, IndexArray]:
    """Drop vertices no triangle uses and renumber the rest."""
    used, inverse = np.unique(triangles.ravel(), return_inverse=True)
    return vertices[used], inverse.reshape(-1, 3).astype(np.int32)


def _grid_triangles(rows: int, cols: int, cells: BoolArray) -> IndexArray:
    """Two triangles per selected cell of a rows x cols vertex grid (row-major indices)."""
    i, j = np.nonzero(cells)
    a = i * cols + j
    b, c, d = a + 1, a + cols + 1, a + cols
    return np.concatenate([np.stack([a, c, b], 1), np.stack([a, d, c], 1)]).astype(np.int32)


def heightfield_slab(
    u: FloatArray, v: FloatArray, height: FloatArray, cells: BoolArray, depth: float, name: str
) -> Mesh:
    """A panel whose front ``z = -height(u, v)`` faces -Z, with a flat back at ``z = depth``.

    Parameters
    ----------
    u, v : (nu,), (nv,) float
        Grid coordinates (x and y), metres.
    height : (nv, nu) float
        Relief towards the viewer (-Z), metres; must stay above ``-depth``.
    cells : (nv - 1, nu - 1) bool
        The grid cells that belong to the panel: its outline, holes included.
    depth : float
        Z of the flat back.
    """
    nv, nu = height.shape
    if not (height > -depth).all():
        raise ValueError("the relief reaches through the back of the slab")
    gu, gv = np.meshgrid(u, v)
    front = np.column_stack([gu.ravel(), gv.ravel(), -height.ravel()])
    back = front.copy()
    back[:, 2] = depth
    front_tris = _grid_triangles(nv, nu, cells)
    back_tris = front_tris[:, ::-1] + nv * nu
    walls = _walls(front_tris, nv * nu)
    vertices, triangles = _compact(
        np.concatenate([front, back]), np.concatenate([front_tris, back_tris, walls])
    )
    return _outward(vertices, triangles, name)


def _walls(front: IndexArray, back_offset: int) -> IndexArray:
    """Side walls joining every boundary edge of the front to its copy on the back."""
    edges = np.concatenate([front[:, [0, 1]], front[:, [1, 2]], front[:, [2, 0]]])
    low, high = np.minimum(edges[:, 0], edges[:, 1]), np.maximum(edges[:, 0], edges[:, 1])
    key = low.astype(np.int64) * (int(high.max()) + 1) + high
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    boundary = edges[counts[inverse] == 1]
    p, q = boundary[:, 0], boundary[:, 1]
    pb, qb = p + back_offset, q + back_offset
    return np.concatenate([np.stack([q, p, pb], 1), np.stack([q, pb, qb], 1)]).astype(np.int32)


def rounded_box(
    half_extents: Sequence[float], radius: float, spacing: float, name: str = "rounded box"
) -> Mesh:
    """A box centred on the origin with edges and corners rounded by ``radius``.

    The surface of the plain box is sampled on a lattice of about ``spacing`` metres; points
    near an edge or corner are pushed onto the rounding (the box's Minkowski sum with a
    sphere), so the flat faces stay exactly flat and the mesh stays closed.
    """
    half = np.asarray(half_extents, dtype=np.float64)
    if not 0 < radius < half.min():
        raise ValueError(f"the rounding radius must lie in (0, {half.min()}), got {radius}")
    counts = np.maximum(2, np.ceil(2 * half / spacing).astype(int))
    keys, triangles = _box_lattice(counts)
    surface = -half + keys * (2 * half / counts)
    inner = np.clip(surface, -(half - radius), half - radius)
    offset = surface - inner
    length = np.linalg.norm(offset, axis=1, keepdims=True)
    vertices = inner + radius * offset / np.maximum(length, 1e-300)
    return _outward(vertices, triangles, name)


def _box_lattice(counts: npt.NDArray[np.int_]) -> tuple[npt.NDArray[np.int_], IndexArray]:
    """Integer lattice points on the surface of a box and its triangles (shared vertices)."""
    keys: list[npt.NDArray[np.int_]] = []
    tris: list[IndexArray] = []
    start = 0
    for axis in range(3):
        b, c = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, counts[axis]):
            ib, ic = np.meshgrid(np.arange(counts[b] + 1), np.arange(counts[c] + 1), indexing="ij")
            face = np.zeros((ib.size, 3), dtype=int)
            face[:, axis], face[:, b], face[:, c] = side, ib.ravel(), ic.ravel()
            t = _face_triangles(counts[b] + 1, counts[c] + 1) + start
            if side == 0:
                t = t[:, ::-1]
            keys.append(face)
            tris.append(t)
            start += ib.size
    all_keys = np.concatenate(keys)
    unique, inverse = np.unique(all_keys, axis=0, return_inverse=True)
    triangles = inverse.ravel()[np.concatenate(tris)].astype(np.int32)
    return unique, triangles


def _face_triangles(rows: int, cols: int) -> IndexArray:
    """Triangles of a full rows x cols grid, wound so the normal is ``e_row x e_col``."""
    return _grid_triangles(rows, cols, np.ones((rows - 1, cols - 1), dtype=bool))


def tube(
    centres: npt.ArrayLike,
    radii: npt.ArrayLike,
    around: int,
    name: str,
    bump: RadialBump | None = None,
    up: Sequence[float] = (0.0, 1.0, 0.0),
) -> Mesh:
    """A closed tube swept along a centre line, with elliptical rings.

    Parameters
    ----------
    centres : (k, 3) float
        The centre line. The first and last points become poles: an end whose radii are 0
        ends in a point (a horn tip, an ellipsoid's pole), otherwise a flat cap closes it.
    radii : (k,) or (k, 2) float
        Ring radii along the two ring axes (the second axis is the one nearest ``up``).
    around : int
        Vertices per ring.
    bump : callable, optional
        Radius factor from ``(along, theta)``, for organic relief.
    """
    c = np.asarray(centres, dtype=np.float64)
    r = np.asarray(radii, dtype=np.float64)
    r = np.column_stack([r, r]) if r.ndim == 1 else r
    normal, binormal = _frames(c, np.asarray(up, dtype=np.float64))
    theta = np.linspace(0.0, 2 * np.pi, around, endpoint=False)[None, :]
    along = np.linspace(0.0, 1.0, len(c))[:, None]
    factor = np.ones((len(c), around)) if bump is None else bump(along, theta)
    ring_a = (r[:, :1] * factor * np.cos(theta))[..., None]
    ring_b = (r[:, 1:] * factor * np.sin(theta))[..., None]
    rings = c[:, None, :] + ring_a * binormal[:, None, :] + ring_b * normal[:, None, :]
    keep = np.ones(len(c), dtype=bool)
    keep[[0, -1]] = r[[0, -1]].max(axis=1) > 0
    ring_vertices = rings[keep].reshape(-1, 3)
    k = int(keep.sum())
    vertices = np.concatenate([ring_vertices, c[[0, -1]]])
    triangles = _tube_triangles(k, around, first_pole=k * around, last_pole=k * around + 1)
    return _outward(vertices, triangles, name)


def _tube_triangles(rings: int, around: int, first_pole: int, last_pole: int) -> IndexArray:
    j = np.arange(around)
    jn = (j + 1) % around
    i = np.arange(rings - 1)[:, None]
    a, b = i * around + j, i * around + jn
    c, d = a + around, b + around
    side = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)]).reshape(-1, 3)
    start = np.stack([np.full(around, first_pole), jn, j], -1)
    last = (rings - 1) * around
    end = np.stack([np.full(around, last_pole), last + j, last + jn], -1)
    return np.concatenate([side, start, end]).astype(np.int32)


def _frames(centres: FloatArray, up: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rotation-minimising ring frames (normal, binormal) along a centre line."""
    tangent = np.gradient(centres, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    first = up - (up @ tangent[0]) * tangent[0]
    if np.linalg.norm(first) < 1e-6:
        first = np.array([1.0, 0.0, 0.0]) - tangent[0, 0] * tangent[0]
    normals = np.zeros_like(centres)
    normals[0] = first / np.linalg.norm(first)
    for i in range(1, len(centres)):
        n = normals[i - 1] - (normals[i - 1] @ tangent[i]) * tangent[i]
        normals[i] = n / np.linalg.norm(n)
    return normals, np.cross(tangent, normals)


def ellipsoid(
    centre: Sequence[float],
    axis: Sequence[float],
    semi_axes: Sequence[float],
    rings: int,
    around: int,
    name: str,
    bump: RadialBump | None = None,
    up: Sequence[float] = (0.0, 1.0, 0.0),
) -> Mesh:
    """An ellipsoid: ``semi_axes[0]`` along ``axis``, the other two across it (see :func:`tube`).

    Rings are spaced evenly in angle, so the poles are sampled as finely as the equator.
    """
    direction = np.asarray(axis, dtype=np.float64)
    direction /= np.linalg.norm(direction)
    phi = np.linspace(0.0, np.pi, rings)
    along = -np.cos(phi)[:, None] * semi_axes[0] * direction + np.asarray(centre)
    profile = np.sin(phi)
    profile[[0, -1]] = 0.0
    radii = np.column_stack([profile * semi_axes[1], profile * semi_axes[2]])
    return tube(along, radii, around, name, bump=bump, up=up)
