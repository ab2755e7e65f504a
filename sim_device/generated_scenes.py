"""Generated scenes: families of objects, one per seed, of the kinds the benchmark lacks.

Each family builds a closed :class:`~sim_device.scene.Mesh` from a seed that varies its sizes,
counts and placement, so that a selection rule is judged on many instances and no threshold
can be tuned to one of them. Sizes are 0.3-0.5 m across, at 1.1-1.4 m, like the built-ins:

- ``keys``: a feature-dense grid of raised keys on a plate (keyboard-like), keys 8-20 mm high
  in staggered rows of mixed widths;
- ``relief``: a plate with three to five low, smooth bumps (2.5-8 mm high);
- ``wire``: a frame of thin bars (3-7 mm radius, under one coarse ray spacing), like a chair
  back or a wire frame: rails, rungs, spindles and a brace;
- ``dome``: a smooth, featureless dome (a spherical cap, 0.26-0.36 m across, with a gentle
  swell round its axis), the control on which a rule should rescan almost nothing.

The same seed always gives the same mesh (a :class:`numpy.random.Generator` seeded with it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim_device.scene import FloatArray, Mesh
from sim_device.shapes import heightfield_slab, merge, tube

GeneratedBuilder = Callable[[int], Mesh]

PLATE_DEPTH_M = 0.02
KEY_CHAMFER_M = 0.0015  # key walls slope over this width: a height field has no vertical wall
PLATE_GRID_M = 0.005  # grid lines on the keyboard's flat parts
RELIEF_GRID_M = 0.003  # the relief's uniform grid (a 0.1 deg ray spacing is ~2 mm at 1.2 m)


def _placement(mesh: Mesh, rng: np.random.Generator, yaw: float, pitch: float) -> FloatArray:
    """The 4x4 transform that centres ``mesh``, turns it by up to ``yaw`` about +Y and
    ``pitch`` about +X (degrees, drawn from ``rng``), and moves it 1.1-1.4 m ahead with a
    small sideways offset."""
    lo, hi = mesh.bounds
    shift = np.eye(4)
    shift[:3, 3] = -(lo + hi) / 2
    a, b = np.radians(rng.uniform(-yaw, yaw)), np.radians(rng.uniform(-pitch, pitch))
    turn_y = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    turn_x = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    pose = np.eye(4)
    pose[:3, :3] = turn_y @ turn_x
    pose[:3, 3] = (rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(1.1, 1.4))
    transform: FloatArray = pose @ shift
    return transform


def _placed(mesh: Mesh, rng: np.random.Generator, yaw: float, pitch: float) -> Mesh:
    """``mesh`` moved by :func:`_placement`."""
    return mesh.transformed(_placement(mesh, rng, yaw, pitch))


# --- keys ------------------------------------------------------------------------------------


def _key_rows(rng: np.random.Generator, width: float, depth: float) -> list[FloatArray]:
    """Per row, the (u0, u1, v0, v1) rectangles of its keys, staggered and of mixed widths."""
    pitch = rng.uniform(0.017, 0.023)
    gap = rng.uniform(0.003, 0.005)
    margin = rng.uniform(0.012, 0.025)
    n_rows = int((depth - 2 * margin + gap) // pitch)
    rows: list[FloatArray] = []
    for r in range(n_rows):
        v0 = -depth / 2 + margin + r * pitch
        u = -width / 2 + margin + rng.uniform(0, 0.5) * pitch
        keys = []
        last = r == 0  # the front row holds a space bar
        while True:
            units = float(rng.choice([1.0, 1.0, 1.0, 1.25, 1.5, 2.0]))
            if last and rng.uniform() < 0.3:
                units = float(rng.integers(4, 7))
                last = False
            u1 = u + units * pitch - gap
            if u1 > width / 2 - margin:
                break
            keys.append((u, u1, v0, v0 + pitch - gap))
            u = u1 + gap
        rows.append(np.array(keys, dtype=np.float64).reshape(-1, 4))
    return rows


def _axis_lines(lo: float, hi: float, edges: FloatArray) -> FloatArray:
    """Regular lines every PLATE_GRID_M plus every key edge and its chamfer's foot, so the
    piecewise-linear height field reproduces the keys exactly."""
    regular = np.linspace(lo, hi, round((hi - lo) / PLATE_GRID_M) + 1)
    feet = np.concatenate([edges, edges - KEY_CHAMFER_M, edges + KEY_CHAMFER_M])
    lines = np.unique(np.round(np.concatenate([regular, feet]), 9))
    kept: FloatArray = lines[(lines >= lo) & (lines <= hi)]
    return kept


def build_keys(seed: int) -> Mesh:
    """A feature-dense grid of raised keys on a plate (keyboard-like), varied by seed."""
    rng = np.random.default_rng([seed, 1])
    width, depth = rng.uniform(0.32, 0.44), rng.uniform(0.13, 0.2)
    rows = _key_rows(rng, width, depth)
    rects = np.concatenate(rows)
    u = _axis_lines(-width / 2, width / 2, rects[:, :2].ravel())
    v = _axis_lines(-depth / 2, depth / 2, rects[:, 2:].ravel())
    gu, gv = np.meshgrid(u, v)
    height = np.full(gu.shape, 0.0)
    key_height = rng.uniform(0.008, 0.02)
    for u0, u1, v0, v1 in rects:
        inside = np.minimum(np.minimum(gu - u0, u1 - gu), np.minimum(gv - v0, v1 - gv))
        top = key_height * rng.uniform(0.85, 1.0)
        height = np.fmax(height, top * np.clip(inside / KEY_CHAMFER_M, 0.0, 1.0))
    cells = np.ones((len(v) - 1, len(u) - 1), dtype=bool)
    slab = heightfield_slab(u, v, height, cells, depth=PLATE_DEPTH_M, name="keys")
    return _placed(slab, rng, yaw=25.0, pitch=35.0)


# --- relief ----------------------------------------------------------------------------------


def _bump_centres(rng: np.random.Generator, size: FloatArray, sigmas: FloatArray) -> FloatArray:
    """Bump centres at least 3 sigma inside the plate and 4 sigma apart (rejection sampling)."""
    centres: list[FloatArray] = []
    for sigma in sigmas:
        for _ in range(1000):
            c = rng.uniform(-size / 2 + 3 * sigma, size / 2 - 3 * sigma)
            placed = zip(centres, sigmas[: len(centres)], strict=True)
            if all(np.linalg.norm(c - o) > 4 * max(sigma, s) for o, s in placed):
                centres.append(c)
                break
        else:
            raise RuntimeError("no room for the relief's bumps")  # unreachable at these sizes
    return np.array(centres)


@dataclass(frozen=True)
class Bump:
    """One bump of a relief scene: its crown (scanner frame, metres), width and height."""

    crown: FloatArray
    sigma_m: float
    height_m: float


def _relief(seed: int) -> tuple[Mesh, list[Bump]]:
    rng = np.random.default_rng([seed, 2])
    size = rng.uniform(0.26, 0.36, size=2)
    sigmas = rng.uniform(0.012, 0.025, size=int(rng.integers(3, 6)))
    centres = _bump_centres(rng, size, sigmas)
    heights = rng.uniform(0.0025, 0.008, size=len(sigmas))
    u = np.linspace(-size[0] / 2, size[0] / 2, round(size[0] / RELIEF_GRID_M) + 1)
    v = np.linspace(-size[1] / 2, size[1] / 2, round(size[1] / RELIEF_GRID_M) + 1)
    gu, gv = np.meshgrid(u, v)
    height = np.zeros(gu.shape)
    for (cu, cv), sigma, h in zip(centres, sigmas, heights, strict=True):
        height += h * np.exp(-((gu - cu) ** 2 + (gv - cv) ** 2) / (2 * sigma**2))
    cells = np.ones((len(v) - 1, len(u) - 1), dtype=bool)
    slab = heightfield_slab(u, v, height, cells, depth=PLATE_DEPTH_M, name="relief")
    transform = _placement(slab, rng, yaw=25.0, pitch=20.0)
    crowns = np.column_stack([centres, -heights, np.ones(len(heights))]) @ transform.T
    bumps = [
        Bump(crown[:3], float(sigma), float(h))
        for crown, sigma, h in zip(crowns, sigmas, heights, strict=True)
    ]
    return slab.transformed(transform), bumps


def build_relief(seed: int) -> Mesh:
    """A plate with three to five low, smooth bumps (a gentle height field), varied by seed."""
    return _relief(seed)[0]


def relief_bumps(seed: int) -> list[Bump]:
    """The bumps of ``relief:SEED``, for scoring a rule on them (they are its features)."""
    return _relief(seed)[1]


# --- wire ------------------------------------------------------------------------------------


def _bar(a: FloatArray, b: FloatArray, radius: float) -> Mesh:
    """A straight round bar from ``a`` to ``b`` with flat ends, ``radius`` past each end."""
    direction = (b - a) / np.linalg.norm(b - a)
    ends = np.array([a - radius * direction, b + radius * direction])
    return tube(ends, [radius, radius], 24, "bar", up=(0.0, 0.0, 1.0))


def build_wire(seed: int) -> Mesh:
    """A frame of thin bars (a chair back or wire frame: rails, rungs, spindles), by seed."""
    rng = np.random.default_rng([seed, 3])
    w, h = rng.uniform(0.24, 0.34), rng.uniform(0.28, 0.38)
    post_r, thin_r = rng.uniform(0.005, 0.007), rng.uniform(0.003, 0.005)
    left, right = np.array([-w / 2, 0.0]), np.array([w / 2, 0.0])
    bars = [
        _bar(np.array([x, -h / 2, 0.0]), np.array([x, h / 2, 0.0]), post_r) for x in (-w / 2, w / 2)
    ]
    top = h / 2 - rng.uniform(0.0, 0.03)
    for y in [top, *np.sort(rng.uniform(-h / 2 + 0.03, top - 0.05, size=rng.integers(1, 4)))]:
        bars.append(_bar(np.array([left[0], y, 0.0]), np.array([right[0], y, 0.0]), thin_r))
    low = -h / 2 + 0.03
    for x in rng.uniform(-w / 2 + 0.04, w / 2 - 0.04, size=rng.integers(0, 4)):
        bars.append(_bar(np.array([x, low, 0.0]), np.array([x, top, 0.0]), thin_r))
    if rng.uniform() < 0.5:
        corner = rng.choice([-1.0, 1.0])
        bars.append(
            _bar(
                np.array([corner * w / 2, low, 0.0]), np.array([-corner * w / 2, top, 0.0]), thin_r
            )
        )
    frame = merge(bars, name="wire")
    return _placed(frame, rng, yaw=35.0, pitch=10.0)


# --- dome ------------------------------------------------------------------------------------


def build_dome(seed: int) -> Mesh:
    """A smooth featureless dome (a spherical cap with a gentle swell), the control, by seed."""
    rng = np.random.default_rng([seed, 4])
    base = rng.uniform(0.13, 0.18)
    radius = base * rng.uniform(1.4, 2.2)
    k_around, phase = int(rng.integers(1, 4)), rng.uniform(0, 2 * np.pi)
    amplitude = rng.uniform(0.0, 0.03)
    phi = np.linspace(0.0, np.arcsin(base / radius), 120)  # polar angle from the apex
    centres = np.column_stack([np.zeros_like(phi), np.zeros_like(phi), -radius * np.cos(phi)])
    profile = radius * np.sin(phi)

    def swell(along: FloatArray, theta: FloatArray) -> FloatArray:
        wave = np.sin(np.pi * along) ** 2 * np.cos(k_around * theta + phase)
        return np.asarray(1.0 + amplitude * wave, dtype=np.float64)

    cap = tube(centres, profile, 240, "dome", swell, up=(0.0, 1.0, 0.0))
    return _placed(cap, rng, yaw=30.0, pitch=30.0)


GENERATED: dict[str, GeneratedBuilder] = {
    "keys": build_keys,
    "relief": build_relief,
    "wire": build_wire,
    "dome": build_dome,
}
"""Generated scene families: ``GENERATED[family](seed)``."""
