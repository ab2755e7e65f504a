"""Generated point clouds for tests, benchmarks and the demo.

Every cloud is in metres in the scanner frame (+Z along the beam, +Y up) about 1.2 m in front of
the scanner, as a coarse scan would see it: surfaces are sampled uniformly by area and, for closed
shapes, only the side facing the scanner is kept (the normal points back towards the origin; self
occlusion is ignored). Randomness comes only from the ``rng`` passed in, so a seed fixes the cloud.

- `panel_with_handle`: a bumpy 200 x 150 mm panel with a raised arched handle (the notes' benchmark
  cloud, standing in for the paper's mock-up car door).
- `planted_patch`: a sparse plane with a square patch ``density_factor`` times denser (ROI tests).
- `figurine`: an ellipsoid body with a head, three horns, a frill and legs (the triceratops).
- `cushion`: a bulging pillow with button dents (the foam chair's seat).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
# A surface sampler returns m candidate points uniform by area and their outward unit normals.
SurfaceSampler = Callable[[int, np.random.Generator], tuple[FloatArray, FloatArray]]

DEFAULT_DISTANCE_M = 1.2
DEFAULT_NOISE_M = 5e-5


def _check_count(n: int, what: str = "n") -> None:
    if int(n) != n or n < 1:
        raise ValueError(f"{what} must be a positive integer; got {n!r}")


def _visible(points: FloatArray, normals: FloatArray) -> BoolArray:
    """Points whose outward normal faces the scanner at the origin."""
    facing: BoolArray = np.einsum("ij,ij->i", normals, -points) > 0.0
    return facing


def _sample_parts(
    parts: list[tuple[float, SurfaceSampler]],
    n: int,
    rng: np.random.Generator,
    noise_m: float,
    visible_only: bool,
) -> FloatArray:
    """Draw n points over several surfaces, each chosen with probability proportional to area."""
    areas = np.array([a for a, _ in parts], dtype=np.float64)
    chunks: list[FloatArray] = []
    have = 0
    while have < n:
        want = max(64, 2 * (n - have))
        counts = rng.multinomial(want, areas / areas.sum())
        for (_, sampler), m in zip(parts, counts, strict=True):
            if m == 0:
                continue
            pts, nrm = sampler(int(m), rng)
            if visible_only:
                pts = pts[_visible(pts, nrm)]
            chunks.append(pts)
            have += pts.shape[0]
    cloud = np.concatenate(chunks)
    cloud = cloud[rng.permutation(cloud.shape[0])[:n]]
    if noise_m > 0.0:
        cloud = cloud + rng.normal(0.0, noise_m, size=cloud.shape)
    return cloud


def _height_field(
    half_x: float,
    half_y: float,
    height: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray, FloatArray]],
    z0: float,
) -> SurfaceSampler:
    """Sampler of z = z0 - h(x, y) over a rectangle, uniform by area (rejection on the slope)."""

    def sample(m: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        out_p: list[FloatArray] = []
        out_n: list[FloatArray] = []
        got = 0
        while got < m:
            x = rng.uniform(-half_x, half_x, 2 * m)
            y = rng.uniform(-half_y, half_y, 2 * m)
            h, hx, hy = height(x, y)
            stretch = np.sqrt(1.0 + hx**2 + hy**2)
            keep = rng.uniform(0.0, stretch.max(), x.size) < stretch
            pts = np.stack([x, y, z0 - h], axis=1)[keep]
            # z = z0 - h(x, y) faces the scanner (-Z): its outward normal is -(hx, hy, 1).
            nrm = -np.stack([hx, hy, np.ones_like(x)], axis=1)[keep]
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
            out_p.append(pts)
            out_n.append(nrm)
            got += pts.shape[0]
        return np.concatenate(out_p)[:m], np.concatenate(out_n)[:m]

    return sample


def _bumps(
    centres: list[tuple[float, float, float, float]],
) -> Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray, FloatArray]]:
    """Sum of Gaussian bumps (cx, cy, amplitude, width), with its gradient."""

    def height(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        h = np.zeros_like(x)
        hx = np.zeros_like(x)
        hy = np.zeros_like(x)
        for cx, cy, amp, width in centres:
            g = amp * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2.0 * width**2))
            h += g
            hx += -g * (x - cx) / width**2
            hy += -g * (y - cy) / width**2
        return h, hx, hy

    return height


def _tube_on_arch(
    x0: float, x1: float, rise: float, radius: float, z_base: float
) -> tuple[float, SurfaceSampler]:
    """A tube whose centre line arches from x0 to x1, ``rise`` towards the scanner."""
    span = x1 - x0

    def centre(u: FloatArray) -> tuple[FloatArray, FloatArray]:
        c = np.stack([x0 + span * u, np.zeros_like(u), z_base - rise * np.sin(np.pi * u)], axis=1)
        d = np.stack(
            [np.full_like(u, span), np.zeros_like(u), -rise * np.pi * np.cos(np.pi * u)], axis=1
        )
        return c, d

    uu = np.linspace(0.0, 1.0, 2001)
    _, dd = centre(uu)
    speed = np.linalg.norm(dd, axis=1)
    length = float(np.trapezoid(speed, uu))

    def sample(m: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        out_p: list[FloatArray] = []
        out_n: list[FloatArray] = []
        got = 0
        while got < m:
            u = rng.uniform(0.0, 1.0, 2 * m)
            c, d = centre(u)
            sp = np.linalg.norm(d, axis=1)
            keep = rng.uniform(0.0, speed.max(), u.size) < sp
            c, d, sp = c[keep], d[keep], sp[keep]
            t = d / sp[:, None]
            # In-plane normal of the arch (x-z plane) and the y axis span the tube's cross-section.
            nrm_a = np.stack([-t[:, 2], np.zeros_like(sp), t[:, 0]], axis=1)
            b = np.array([0.0, 1.0, 0.0])
            v = rng.uniform(0.0, 2.0 * np.pi, sp.size)
            nrm = np.cos(v)[:, None] * nrm_a + np.sin(v)[:, None] * b
            out_p.append(c + radius * nrm)
            out_n.append(nrm)
            got += sp.size
        return np.concatenate(out_p)[:m], np.concatenate(out_n)[:m]

    return 2.0 * np.pi * radius * length, sample


def panel_with_handle(
    n: int,
    rng: np.random.Generator,
    *,
    distance_m: float = DEFAULT_DISTANCE_M,
    noise_m: float = DEFAULT_NOISE_M,
) -> FloatArray:
    """A bumpy 200 x 150 mm panel with a raised arched handle, (n, 3) float64 in metres.

    The panel faces the scanner at ``distance_m``; Gaussian bumps of 2-6 mm cover it, and a tube of
    6 mm radius arches 35 mm towards the scanner over 100 mm of its width (the notes' benchmark
    cloud: per-axis spread about 53 / 39 / 10 mm).
    """
    _check_count(n)
    bumps = _bumps(
        [
            (-0.06, 0.04, 0.006, 0.02),
            (0.05, -0.045, 0.004, 0.015),
            (-0.03, -0.05, 0.003, 0.01),
            (0.07, 0.05, 0.002, 0.008),
        ]
    )
    panel = _height_field(0.1, 0.075, bumps, distance_m)
    handle_area, handle = _tube_on_arch(-0.05, 0.05, 0.035, 0.006, distance_m)
    parts: list[tuple[float, SurfaceSampler]] = [(0.2 * 0.15, panel), (handle_area, handle)]
    return _sample_parts(parts, n, rng, noise_m, visible_only=True)


def planted_patch(
    n_sparse: int,
    density_factor: float,
    rng: np.random.Generator,
    *,
    side_m: float = 0.3,
    patch_side_m: float = 0.06,
    patch_centre_m: tuple[float, float] = (0.05, 0.03),
    distance_m: float = DEFAULT_DISTANCE_M,
    noise_m: float = DEFAULT_NOISE_M,
) -> tuple[FloatArray, BoolArray]:
    """A sparse square plane with a square patch ``density_factor`` times denser.

    ``n_sparse`` points cover the whole ``side_m`` square uniformly; extra points fill the patch so
    that its density is ``density_factor`` times the background's.

    Returns
    -------
    points : (m, 3) float64
        Shuffled, metres, plane at z = ``distance_m``.
    in_patch : (m,) bool
        True for every point inside the patch square (background points there included).
    """
    _check_count(n_sparse, "n_sparse")
    if not density_factor >= 1.0:
        raise ValueError(f"density_factor must be >= 1; got {density_factor}")
    half, ph = side_m / 2.0, patch_side_m / 2.0
    cx, cy = patch_centre_m
    if abs(cx) + ph > half or abs(cy) + ph > half:
        raise ValueError("the patch must lie inside the plane")
    n_extra = round(n_sparse * (patch_side_m / side_m) ** 2 * (density_factor - 1.0))
    back = rng.uniform(-half, half, size=(n_sparse, 2))
    extra = rng.uniform(-ph, ph, size=(n_extra, 2)) + np.array([cx, cy])
    xy = np.concatenate([back, extra])[rng.permutation(n_sparse + n_extra)]
    pts = np.column_stack([xy, np.full(xy.shape[0], distance_m)])
    if noise_m > 0.0:
        pts += rng.normal(0.0, noise_m, size=pts.shape)
    in_patch = (np.abs(xy[:, 0] - cx) <= ph) & (np.abs(xy[:, 1] - cy) <= ph)
    return pts, in_patch


def _ellipsoid(
    centre: tuple[float, float, float], radii: tuple[float, float, float]
) -> tuple[float, SurfaceSampler]:
    """Ellipsoid sampler uniform by area (rejection on the area element of the sphere map)."""
    a, b, c = radii
    cen = np.asarray(centre)
    p = 1.6075
    area = 4.0 * np.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3.0) ** (1.0 / p)
    wmax = max(b * c, a * c, a * b)

    def sample(m: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        out_p: list[FloatArray] = []
        out_n: list[FloatArray] = []
        got = 0
        while got < m:
            u = rng.normal(size=(2 * m, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            w = np.sqrt((b * c * u[:, 0]) ** 2 + (a * c * u[:, 1]) ** 2 + (a * b * u[:, 2]) ** 2)
            keep = rng.uniform(0.0, wmax, u.shape[0]) < w
            u = u[keep]
            nrm = u / np.array([a, b, c])
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
            out_p.append(cen + u * np.array([a, b, c]))
            out_n.append(nrm)
            got += u.shape[0]
        return np.concatenate(out_p)[:m], np.concatenate(out_n)[:m]

    return float(area), sample


def _cone(
    base: tuple[float, float, float], axis: tuple[float, float, float], radius: float
) -> tuple[float, SurfaceSampler]:
    """Lateral surface of a cone from a base circle to an apex at ``base + axis``."""
    base_v = np.asarray(base, dtype=np.float64)
    ax = np.asarray(axis, dtype=np.float64)
    height = float(np.linalg.norm(ax))
    k = ax / height
    e1 = np.cross(k, [0.0, 1.0, 0.0] if abs(k[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(k, e1)
    slant = float(np.hypot(height, radius))

    def sample(m: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        s = np.sqrt(rng.uniform(0.0, 1.0, m))  # distance from the apex, uniform by area
        phi = rng.uniform(0.0, 2.0 * np.pi, m)
        radial = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
        pts = base_v + ax + s[:, None] * (radius * radial - ax)
        nrm = height * radial + radius * k
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        return pts, nrm

    return float(np.pi * radius * slant), sample


def figurine(
    n: int,
    rng: np.random.Generator,
    *,
    distance_m: float = DEFAULT_DISTANCE_M,
    noise_m: float = DEFAULT_NOISE_M,
) -> FloatArray:
    """A triceratops-like figurine about 300 mm long, side on to the scanner, (n, 3) metres.

    An ellipsoid body, a head, a frill, three horns and four legs: small, sharply curved features
    (horns, head) on a smooth body, which is where the paper's GNG finds its regions of interest.
    """
    _check_count(n)
    z = distance_m
    parts = [
        _ellipsoid((0.0, 0.0, z), (0.11, 0.06, 0.06)),
        _ellipsoid((0.135, 0.01, z), (0.045, 0.035, 0.035)),
        _ellipsoid((0.105, 0.04, z), (0.012, 0.05, 0.05)),
        _cone((0.15, 0.035, z - 0.02), (0.06, 0.03, 0.0), 0.009),
        _cone((0.15, 0.035, z + 0.02), (0.06, 0.03, 0.0), 0.009),
        _cone((0.175, 0.0, z), (0.03, 0.01, 0.0), 0.007),
        _ellipsoid((-0.07, -0.07, z - 0.035), (0.018, 0.04, 0.018)),
        _ellipsoid((0.07, -0.07, z - 0.035), (0.018, 0.04, 0.018)),
        _ellipsoid((-0.07, -0.07, z + 0.035), (0.018, 0.04, 0.018)),
        _ellipsoid((0.07, -0.07, z + 0.035), (0.018, 0.04, 0.018)),
        _ellipsoid((-0.15, 0.0, z), (0.06, 0.012, 0.012)),
    ]
    return _sample_parts(list(parts), n, rng, noise_m, visible_only=True)


def cushion(
    n: int,
    rng: np.random.Generator,
    *,
    distance_m: float = DEFAULT_DISTANCE_M,
    noise_m: float = DEFAULT_NOISE_M,
) -> FloatArray:
    """A 400 x 400 mm pillow bulging 60 mm towards the scanner, with four button dents, (n, 3).

    A smooth, nearly featureless surface (the paper's foam chair) apart from the dents and the
    thinning rim.
    """
    _check_count(n)
    half = 0.2
    bulge = 0.06
    dents = [(0.08, 0.08), (-0.08, 0.08), (0.08, -0.08), (-0.08, -0.08)]

    def height(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        fx = np.clip(1.0 - (x / half) ** 4, 0.0, None)
        fy = np.clip(1.0 - (y / half) ** 4, 0.0, None)
        h = bulge * np.sqrt(fx * fy)
        # Gradient of sqrt(fx fy), clipped near the rim where it diverges.
        sq = np.sqrt(np.maximum(fx * fy, 1e-6))
        hx = bulge * (-4.0 * x**3 / half**4) * fy / (2.0 * sq)
        hy = bulge * (-4.0 * y**3 / half**4) * fx / (2.0 * sq)
        for cx, cy in dents:
            g = -0.008 * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2.0 * 0.012**2))
            h += g
            hx += -g * (x - cx) / 0.012**2
            hy += -g * (y - cy) / 0.012**2
        return h, np.clip(hx, -6, 6), np.clip(hy, -6, 6)

    return _sample_parts(
        [(1.0, _height_field(half, half, height, distance_m))], n, rng, noise_m, visible_only=False
    )


SCENES: dict[str, Callable[[int, np.random.Generator], FloatArray]] = {
    "panel_with_handle": panel_with_handle,
    "figurine": figurine,
    "cushion": cushion,
}
"""Named scenes for benchmarks and the demo: ``SCENES[name](n, rng)``."""
