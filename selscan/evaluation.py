"""Ground-truth evaluation of a scanned cloud against the mesh it was scanned from.

With the emulator the true surface is known, so a cloud can be scored on how close its points
lie to the surface (accuracy, precision), how much of the surface the scanner could see that it
covers (completeness) and how well it covers the geometric features (feature completeness and
the feature density ratio). Every distance is reported in metres and as a fraction of the mesh's
bounding-box diagonal ``D``, so that objects of any size compare. ``docs/architecture.md``
(section "Evaluation") defines each figure; the constants below are those definitions.

Build a :class:`GroundTruth` once per mesh and scanner origin (it holds the dense surface
sample, its visibility and feature labels), then score any number of clouds against it with
:func:`evaluate_cloud`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import sparse
from scipy.spatial import cKDTree

from selscan.o3d import open3d

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Distance thresholds tau as fractions of ``D``; the first tells fine features apart.
TAU_FRACTIONS: tuple[float, ...] = (0.0025, 0.005, 0.01)
#: Spacing of the dense surface sample, ``sqrt(area / count)``, as a fraction of ``D``: half the
#: smallest tau, so the mean nearest-neighbour gap of the sample is about a quarter of it.
SAMPLE_SPACING_FRACTION = 0.00125
#: Upper bound on the dense sample count (memory and time); the spacing actually reached is
#: reported in :attr:`Evaluation.sample_spacing_m`.
MAX_SAMPLES = 3_000_000
#: A sample is visible only where the surface is seen at most this far from head-on.
MAX_INCIDENCE_DEG = 80.0
#: Radius of the PCA neighbourhood of the surface variation, as a fraction of ``D``.
FEATURE_RADIUS_FRACTION = 0.015
#: Share of the mesh's samples, highest surface variation first, that are features.
FEATURE_TOP_FRACTION = 0.10
#: Mean number of probes inside one PCA neighbourhood: the variation is computed on a uniform
#: subsample (the probes) because a neighbourhood holds hundreds of dense samples, far more than
#: a stable covariance needs; every location takes the label of its nearest probe.
PROBES_PER_NEIGHBOURHOOD = 50
#: Cap on the probe count: beyond it the neighbourhoods just hold fewer probes.
MAX_PROBES = 500_000
#: Occlusion test tolerance, as a fraction of ``D``: a first hit on another triangle this much
#: nearer than the sample still counts as the sample itself (float32 ray casting, samples on a
#: shared edge). About ten times the float32 rounding of coordinates near 1 m for D = 0.5 m.
VISIBILITY_TOLERANCE_FRACTION = 2e-5
#: Surface variation at or below this is flat (rounding noise is near 1e-12): a flat sample is
#: never a feature, even where more than 90 % of the mesh is flat, as on a box.
FLAT_VARIATION = 1e-9


def _as_points(points: npt.ArrayLike, what: str) -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{what} must be an (n, 3) array of xyz points, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr).all(axis=1)).sum())
        raise ValueError(f"{what} has {bad} points with NaN or infinite coordinates; drop them")
    return arr


def _validate_mesh(
    vertices: npt.ArrayLike, triangles: npt.ArrayLike
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    verts = _as_points(vertices, "mesh vertices")
    tris = np.asarray(triangles)
    if tris.ndim != 2 or tris.shape[1] != 3 or tris.shape[0] == 0:
        raise ValueError(f"mesh triangles must be a non-empty (f, 3) array, got {tris.shape}")
    if not np.issubdtype(tris.dtype, np.integer):
        raise ValueError(f"mesh triangles must hold integer vertex indices, got {tris.dtype}")
    tris = tris.astype(np.int64)
    if tris.min() < 0 or tris.max() >= verts.shape[0]:
        raise ValueError(
            f"mesh triangles index vertices outside 0..{verts.shape[0] - 1}; the mesh is corrupt"
        )
    return verts, tris


def _face_geometry(verts: FloatArray, tris: npt.NDArray[np.int64]) -> tuple[FloatArray, FloatArray]:
    """Per-face areas and unit normals (zero normals for degenerate faces)."""
    a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
    cross = np.cross(b - a, c - a)
    norm = np.linalg.norm(cross, axis=1)
    normals = np.divide(cross, norm[:, None], out=np.zeros_like(cross), where=norm[:, None] > 0)
    return 0.5 * norm, normals


def sample_surface(
    vertices: FloatArray,
    triangles: npt.NDArray[np.int64],
    count: int,
    rng: np.random.Generator,
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """Draw ``count`` points uniformly by area on the mesh surface.

    Returns
    -------
    points : (count, 3) float
        The sample.
    faces : (count,) int
        The triangle each point lies on.
    """
    areas, _ = _face_geometry(vertices, triangles)
    cdf = np.cumsum(areas)
    faces = np.searchsorted(cdf, rng.random(count) * cdf[-1], side="right")
    faces = np.minimum(faces, triangles.shape[0] - 1)  # a draw of exactly cdf[-1]
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    a, b, c = (vertices[triangles[faces, k]] for k in range(3))
    points = a + u[:, None] * (b - a) + v[:, None] * (c - a)
    return points, faces.astype(np.int64)


def surface_variation(points: FloatArray, radius: float) -> FloatArray:
    """PCA surface variation ``l0 / (l0 + l1 + l2)`` of each point's neighbourhood.

    The neighbourhood of a point is every point within ``radius``, itself included; ``l0`` is
    the smallest eigenvalue of its covariance.

    Parameters
    ----------
    points : (m, 3) float
        An area-uniform surface sample (the probes).
    radius : float
        Neighbourhood radius, metres.

    Returns
    -------
    (m,) float
        Surface variation in ``[0, 1/3]``; 0 for a flat neighbourhood.
    """
    m = points.shape[0]
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    # Raw first and second moments of every neighbourhood as one sparse product; coordinates
    # are centred first so the moments lose no precision to a far-away origin.
    x = points - points.mean(axis=0)
    upper = [(r, c) for r in range(3) for c in range(r, 3)]
    moments = np.column_stack([np.ones(m), x, *(x[:, r] * x[:, c] for r, c in upper)])
    adjacency = sparse.csr_matrix(
        (np.ones(pairs.shape[0]), (pairs[:, 0], pairs[:, 1])), shape=(m, m)
    )
    sums = adjacency @ moments + adjacency.T @ moments + moments  # each point is its own neighbour
    count = sums[:, 0]
    mean = sums[:, 1:4] / count[:, None]
    cov = np.zeros((m, 3, 3))
    for k, (r, c) in enumerate(upper):
        cov[:, r, c] = sums[:, 4 + k] / count - mean[:, r] * mean[:, c]
        cov[:, c, r] = cov[:, r, c]
    eig = np.linalg.eigvalsh(cov)
    total = eig.sum(axis=1)
    variation = np.divide(eig[:, 0], total, out=np.zeros(m), where=total > 0)
    return np.asarray(np.clip(variation, 0.0, None), dtype=np.float64)


def _top_share(values: FloatArray, share: float, floor: float) -> BoolArray:
    """Mark the top ``share`` of ``values`` (ties broken by position) that exceed ``floor``."""
    k = max(1, round(share * values.shape[0]))
    order = np.argsort(-values, kind="stable")
    flags = np.zeros(values.shape[0], dtype=bool)
    flags[order[:k]] = True
    return flags & (values > floor)


class GroundTruth:
    """A mesh prepared for scoring clouds seen from one scanner origin.

    Holds an open3d ray-casting scene of the mesh (exact point-to-mesh distances, occlusion),
    and a dense, seeded, area-uniform surface sample labelled visible / feature.

    The sample count is ``ceil(area / (SAMPLE_SPACING_FRACTION * D) ** 2)`` (at least 1000, at
    most ``max_samples``): for a cube about 1.3 million samples, independent of its size.

    Visibility: a sample is visible when the ray from ``origin`` to it first hits the sample's own
    triangle, or no nearer than the sample (within ``VISIBILITY_TOLERANCE_FRACTION * D``, for
    samples on an edge shared by two triangles), and the angle
    between its face normal and the direction back to the scanner is at most
    ``MAX_INCIDENCE_DEG``. The angle uses ``|cos|`` so that meshes with inconsistent winding work;
    back faces of a closed object are rejected by the occlusion test, not by the normal.

    Features: the top ``FEATURE_TOP_FRACTION`` of the whole mesh (visible or not) by PCA surface
    variation within ``FEATURE_RADIUS_FRACTION * D``, less any that are flat
    (``FLAT_VARIATION``): on a box, fewer than 10 % of the surface is feature. The variation is
    computed at the probes, the first ``probe_count`` samples (a uniform subsample, since the
    sample is random), with ``PROBES_PER_NEIGHBOURHOOD`` probes per neighbourhood on average;
    any location (a visible sample, a cloud point) is a feature when its nearest probe is.

    Parameters
    ----------
    vertices : (v, 3) float
        Mesh vertices in the scanner frame, metres.
    triangles : (f, 3) int
        Vertex indices per triangle.
    origin : (3,) float
        The scanner origin the cloud was acquired from.
    seed : int
        Seed of the surface sample; the same seed gives the same figures.
    max_samples : int
        Cap on the dense sample count.

    Attributes
    ----------
    diagonal, area : float
        ``D`` (metres) and the surface area (square metres).
    samples : (n, 3) float
        The dense sample, in random order.
    sample_spacing : float
        ``sqrt(area / n)``, metres.
    visible : (n,) bool
        Which samples the scanner can see.
    probe_count : int
        The first ``probe_count`` samples are the probes.
    probe_variation, probe_feature : (probe_count,) float, bool
        Surface variation and feature label of each probe.
    visible_feature : (visible.sum(),) bool
        Feature labels of the visible samples, in order.

    Raises
    ------
    ValueError
        The mesh is empty, has NaN vertices, bad indices or zero area, or none of it is
        visible from ``origin``.
    """

    def __init__(
        self,
        vertices: npt.ArrayLike,
        triangles: npt.ArrayLike,
        *,
        origin: Sequence[float] = (0.0, 0.0, 0.0),
        seed: int = 0,
        max_samples: int = MAX_SAMPLES,
    ) -> None:
        verts, tris = _validate_mesh(vertices, triangles)
        areas, face_normals = _face_geometry(verts, tris)
        self.area = float(areas.sum())
        lo, hi = verts[tris].reshape(-1, 3).min(axis=0), verts[tris].reshape(-1, 3).max(axis=0)
        self.diagonal = float(np.linalg.norm(hi - lo))
        if not self.area > 0 or not self.diagonal > 0:
            raise ValueError("the mesh has zero surface area; nothing to evaluate against")
        self.origin = _as_points(np.reshape(origin, (1, 3)), "scanner origin")[0]
        # Work in a frame centred on the mesh: float32 ray casting is then most precise.
        self._centre = 0.5 * (lo + hi)
        self._scene = _raycasting_scene(verts - self._centre, tris)

        count = math.ceil(self.area / (SAMPLE_SPACING_FRACTION * self.diagonal) ** 2)
        count = max(1000, min(count, max_samples))
        rng = np.random.default_rng(seed)
        self.samples, faces = sample_surface(verts, tris, count, rng)
        self.sample_spacing = math.sqrt(self.area / count)
        self.visible = self._visibility(self.samples, faces, face_normals[faces])
        if not self.visible.any():
            raise ValueError(
                f"no part of the mesh is visible from the scanner origin {tuple(self.origin)}: "
                "is the mesh in the scanner frame (metres, +Z ahead), as given to sim-device?"
            )
        radius = FEATURE_RADIUS_FRACTION * self.diagonal
        probes = math.ceil(PROBES_PER_NEIGHBOURHOOD * self.area / (math.pi * radius**2))
        self.probe_count = max(1, min(probes, count, MAX_PROBES))
        self.probe_variation = surface_variation(self.samples[: self.probe_count], radius)
        self.probe_feature = _top_share(self.probe_variation, FEATURE_TOP_FRACTION, FLAT_VARIATION)
        self._probe_tree = cKDTree(self.samples[: self.probe_count])
        self.visible_feature = self.is_feature(self.samples[self.visible])

    def is_feature(self, points: FloatArray) -> BoolArray:
        """Whether each point's nearest probe is a feature: the label of a surface location."""
        _, idx = self._probe_tree.query(points, workers=-1)
        return np.asarray(self.probe_feature[idx], dtype=bool)

    def _visibility(
        self, points: FloatArray, faces: npt.NDArray[np.int64], normals: FloatArray
    ) -> BoolArray:
        to_scanner = self.origin - points
        dist = np.linalg.norm(to_scanner, axis=1)
        safe = np.where(dist > 0, dist, 1.0)
        cos_incidence = np.abs(np.einsum("ij,ij->i", normals, to_scanner)) / safe
        facing = (cos_incidence >= math.cos(math.radians(MAX_INCIDENCE_DEG))) & (dist > 0)
        # Rays with the unnormalised direction (sample - origin): the sample sits at t = 1.
        o = np.broadcast_to(self.origin - self._centre, points.shape)
        rays = np.hstack([o, -to_scanner]).astype(np.float32)
        o3d = open3d()
        ans = self._scene.cast_rays(o3d.core.Tensor(rays))
        t_hit = ans["t_hit"].numpy().astype(np.float64)
        own_face = ans["primitive_ids"].numpy().astype(np.int64) == faces
        tolerance = VISIBILITY_TOLERANCE_FRACTION * self.diagonal / safe
        return np.asarray(facing & (own_face | (t_hit >= 1.0 - tolerance)), dtype=bool)

    def distance_to_mesh(self, points: FloatArray) -> FloatArray:
        """Exact unsigned distance of each point to the mesh surface, metres."""
        o3d = open3d()
        query = o3d.core.Tensor((points - self._centre).astype(np.float32))
        return np.asarray(self._scene.compute_distance(query).numpy(), dtype=np.float64)


def _raycasting_scene(verts: FloatArray, tris: npt.NDArray[np.int64]) -> Any:
    o3d = open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(tris.astype(np.uint32))
    )
    return scene


@dataclass(frozen=True)
class AcquisitionCost:
    """What acquiring the cloud cost; ``None`` where the source does not say."""

    points_acquired: int
    rays_fired: int | None = None
    device_seconds: float | None = None


@dataclass(frozen=True)
class TauScores:
    """Coverage figures at one distance threshold ``tau``."""

    tau_fraction: float
    tau_m: float
    completeness: float
    precision: float
    fscore: float
    feature_completeness: float

    def to_dict(self) -> dict[str, float | None]:
        """JSON-ready figures (``None`` for a share of nothing, e.g. no visible features)."""
        return {
            "tau_fraction": self.tau_fraction,
            "tau_m": self.tau_m,
            "completeness": _finite_or_none(self.completeness),
            "precision": _finite_or_none(self.precision),
            "fscore": _finite_or_none(self.fscore),
            "feature_completeness": _finite_or_none(self.feature_completeness),
        }


def _finite_or_none(value: float) -> float | None:
    """JSON has no NaN: an undefined figure is ``null``."""
    return value if math.isfinite(value) else None


def tau_key(tau_fraction: float) -> str:
    """The key of a tau in :meth:`Evaluation.to_dict`, e.g. ``"0.25%"``."""
    return f"{100 * tau_fraction:g}%"


@dataclass(frozen=True)
class Evaluation:
    """The figures of one cloud against one :class:`GroundTruth`.

    Shares are in ``[0, 1]``; ``*_m`` are metres, ``*_rel`` fractions of ``diagonal_m``.
    """

    diagonal_m: float
    cloud_points: int
    accuracy_mean_m: float
    accuracy_p95_m: float
    taus: tuple[TauScores, ...]
    feature_density_ratio: float
    samples: int
    visible_samples: int
    visible_feature_samples: int
    sample_spacing_m: float
    origin: tuple[float, float, float]
    cost: AcquisitionCost = field(default_factory=lambda: AcquisitionCost(0))

    @property
    def accuracy_mean_rel(self) -> float:
        """Mean point-to-mesh distance over ``D``."""
        return self.accuracy_mean_m / self.diagonal_m

    @property
    def accuracy_p95_rel(self) -> float:
        """95th percentile point-to-mesh distance over ``D``."""
        return self.accuracy_p95_m / self.diagonal_m

    def at(self, tau_fraction: float) -> TauScores:
        """The scores at ``tau_fraction`` (one of :data:`TAU_FRACTIONS` by default)."""
        for scores in self.taus:
            if math.isclose(scores.tau_fraction, tau_fraction):
                return scores
        raise KeyError(f"no scores at tau = {tau_key(tau_fraction)} of D")

    def to_dict(self) -> dict[str, Any]:
        """One JSON-ready object, nested by tau (keys like ``"0.25%"``)."""
        return {
            "diagonal_m": self.diagonal_m,
            "cloud_points": self.cloud_points,
            "accuracy": {
                "mean_m": self.accuracy_mean_m,
                "mean_rel": self.accuracy_mean_rel,
                "p95_m": self.accuracy_p95_m,
                "p95_rel": self.accuracy_p95_rel,
            },
            "tau": {tau_key(s.tau_fraction): s.to_dict() for s in self.taus},
            "feature_density_ratio": _finite_or_none(self.feature_density_ratio),
            "ground_truth": {
                "samples": self.samples,
                "visible_samples": self.visible_samples,
                "visible_feature_samples": self.visible_feature_samples,
                "sample_spacing_m": self.sample_spacing_m,
                "sample_spacing_rel": self.sample_spacing_m / self.diagonal_m,
                "origin": list(self.origin),
            },
            "cost": {
                "points_acquired": self.cost.points_acquired,
                "rays_fired": self.cost.rays_fired,
                "device_seconds": self.cost.device_seconds,
            },
        }


def _share(flags: BoolArray) -> float:
    return float(flags.mean()) if flags.size else float("nan")


def evaluate_cloud(
    points: npt.ArrayLike,
    truth: GroundTruth,
    *,
    cost: AcquisitionCost | None = None,
    tau_fractions: Sequence[float] = TAU_FRACTIONS,
) -> Evaluation:
    """Score a cloud against the ground truth.

    Parameters
    ----------
    points : (n, 3) float
        The cloud in the scanner frame, metres.
    truth : GroundTruth
        The prepared mesh.
    cost : AcquisitionCost, optional
        Passed through; by default only the point count is known.
    tau_fractions : sequence of float
        Thresholds as fractions of ``D``.

    Raises
    ------
    ValueError
        The cloud is empty or has NaN/infinite coordinates.
    """
    cloud = _as_points(points, "the cloud")
    if cloud.shape[0] == 0:
        raise ValueError("the cloud is empty: there is nothing to evaluate")
    diag = truth.diagonal
    taus = [float(t) * diag for t in tau_fractions]
    to_mesh = truth.distance_to_mesh(cloud)
    visible = truth.samples[truth.visible]
    visible_feature = truth.visible_feature
    to_cloud, _ = cKDTree(cloud).query(visible, distance_upper_bound=max(taus), workers=-1)

    scores = []
    for frac, tau in zip(tau_fractions, taus, strict=True):
        covered = to_cloud <= tau
        completeness = _share(covered)
        precision = _share(to_mesh <= tau)
        denom = completeness + precision
        fscore = 2 * completeness * precision / denom if denom > 0 else denom
        scores.append(
            TauScores(
                tau_fraction=float(frac),
                tau_m=tau,
                completeness=completeness,
                precision=precision,
                fscore=fscore,
                feature_completeness=_share(covered[visible_feature]),
            )
        )

    feature_share_visible = _share(visible_feature)
    cloud_on_feature = _share(truth.is_feature(cloud))
    ratio = cloud_on_feature / feature_share_visible if feature_share_visible > 0 else float("nan")
    o = truth.origin
    return Evaluation(
        diagonal_m=diag,
        cloud_points=int(cloud.shape[0]),
        accuracy_mean_m=float(to_mesh.mean()),
        accuracy_p95_m=float(np.percentile(to_mesh, 95)),
        taus=tuple(scores),
        feature_density_ratio=ratio,
        samples=int(truth.samples.shape[0]),
        visible_samples=int(truth.visible.sum()),
        visible_feature_samples=int(visible_feature.sum()),
        sample_spacing_m=truth.sample_spacing,
        origin=(float(o[0]), float(o[1]), float(o[2])),
        cost=cost if cost is not None else AcquisitionCost(int(cloud.shape[0])),
    )
