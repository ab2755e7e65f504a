"""Built-in scenes, generated in code: stand-ins for the paper's three objects.

Every scene is a :class:`~sim_device.scene.Mesh` in scanner-frame metres (+Z ahead, +Y up),
placed about 1-1.5 m in front of the scanner, with features from a few millimetres to a few
centimetres so that a 0.1 degree raster (about 2 mm at that distance) resolves them:

- ``door``: a mock-up car door panel: a handle recess and handle, a mirror mount, a window
  frame round a real opening, stiffening ribs, a sharp character line and a sharp step;
- ``chair``: a foam armchair: soft rounded cushions, mostly featureless;
- ``figurine``: a small horned figurine (a toy triceratops): head, frill, three horns, legs,
  a tail and a bumpy skin.

Every part is a closed, outward-oriented mesh; the chair and the figurine are unions of
overlapping closed parts. Building is deterministic (no randomness, no files).

Generated scenes (:mod:`sim_device.generated_scenes`) are named ``FAMILY:SEED`` (``keys:3``;
a bare ``FAMILY`` is seed 0) wherever a scene name goes: ``sim-device --scene keys:3``,
``scansim://?scene=keys:3``, :func:`build_scene`. :data:`SCENES` looks them up but lists only
the fixed built-ins (there is one generated scene per seed); :func:`list_generated` names the
families.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator, Mapping

import numpy as np

from sim_device.generated_scenes import GENERATED
from sim_device.scene import FloatArray, Mesh
from sim_device.shapes import BoolArray, ellipsoid, heightfield_slab, merge, rounded_box, tube

SceneBuilder = Callable[[], Mesh]


def _pose(yaw_deg: float, centre: tuple[float, float, float]) -> FloatArray:
    """4x4 transform: a yaw about +Y, then a translation."""
    a = np.radians(yaw_deg)
    transform = np.eye(4)
    transform[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    transform[:3, 3] = centre
    return transform


def _centred(mesh: Mesh, yaw_deg: float, centre: tuple[float, float, float]) -> Mesh:
    """The mesh turned by ``yaw_deg`` with its bounding-box centre moved to ``centre``."""
    lo, hi = mesh.bounds
    shift = np.eye(4)
    shift[:3, 3] = -(lo + hi) / 2
    return mesh.transformed(_pose(yaw_deg, centre) @ shift)


# --- the car door ----------------------------------------------------------------------------

DOOR_GRID_M = 0.002  # where the relief has features
DOOR_COARSE_EVERY = 4  # every 4th line elsewhere (8 mm): the smooth crown needs no more
# Bands (metres) across which the relief or the outline changes: the grid stays fine there.
Bands = tuple[tuple[float, float], ...]
DOOR_FINE_U: Bands = ((-0.39, -0.27), (-0.47, -0.41), (0.12, 0.47))
DOOR_FINE_V: Bands = (
    (-0.345, -0.32),
    (-0.31, -0.29),
    (-0.13, -0.11),
    (-0.09, 0.085),
    (0.10, 0.32),
    (0.40, 0.45),
)


def _ramp(x: FloatArray, width: float) -> FloatArray:
    """0 for x <= 0, 1 for x >= width, linear in between: a chamfered step."""
    return np.clip(x / width, 0.0, 1.0)


def _box_step(
    u: FloatArray, v: FloatArray, box: tuple[float, float, float, float], chamfer: float
) -> FloatArray:
    """1 inside the rectangle ``(u0, u1, v0, v1)``, falling to 0 over ``chamfer`` outside."""
    u0, u1, v0, v1 = box
    inside_u = np.minimum(u - u0, u1 - u)
    inside_v = np.minimum(v - v0, v1 - v)
    return _ramp(np.minimum(inside_u, inside_v) + chamfer, chamfer)


def _door_relief(u: FloatArray, v: FloatArray) -> FloatArray:
    """Height of the door's outer skin towards the scanner, metres."""
    h = 0.025 * (1 - (u / 0.5) ** 2) + 0.015 * (1 - ((v + 0.1) / 0.55) ** 2)  # crowned skin
    h += 0.006 * np.clip(1 - np.abs(v + 0.05) / 0.03, 0, None)  # character line: sharp ridge
    h += 0.008 * _ramp(-0.33 - v, 0.008)  # lower step: two sharp creases
    h += 0.010 * _box_step(u, v, (-0.5, 0.5, 0.11, 0.15), 0.003)  # belt moulding
    for u_rib in (-0.38, -0.33, -0.28):  # stiffening ribs, trapezoidal section
        h += 0.005 * _box_step(u, v, (u_rib - 0.003, u_rib + 0.003, -0.30, -0.12), 0.002)
    rho2 = ((u - 0.22) / 0.09) ** 2 + ((v - 0.01) / 0.035) ** 2  # handle recess: a dish
    h -= 0.025 * np.sqrt(np.clip(1 - rho2, 0, None))
    h += 0.015 * _box_step(u, v, (0.14, 0.30, 0.055, 0.075), 0.003)  # the pull handle
    frame = _box_step(u, v, (-0.46, 0.46, 0.15, 0.45), 0.002) - _box_step(
        u, v, (-0.42, 0.42, 0.15, 0.41), 0.002
    )
    h += 0.012 * np.clip(frame, 0, 1) * (v > 0.15)  # window frame
    sail = _sail(u, v, inset=0.0)
    h += np.where(sail, 0.012, 0.0)  # mirror mount plate, level with the frame
    h += np.where(_sail(u, v, inset=0.015), 0.018, 0.0)  # its raised boss
    boss = (u - 0.41) ** 2 + (v - 0.20) ** 2 < 0.02**2  # the mirror arm's stub
    return h + np.where(boss, 0.04, 0.0)


def _sail(u: FloatArray, v: FloatArray, inset: float) -> BoolArray:
    """The mirror mount's triangle in the window's front-lower corner, shrunk by ``inset``."""
    return (v >= 0.15 + inset) & (u <= 0.46 - inset) & (v - 0.15 <= (u - 0.30) - inset * 2.4)


def _graded_axis(lo: float, hi: float, fine_bands: Bands) -> FloatArray:
    """Grid lines every DOOR_GRID_M inside the bands and every few lines outside them.

    All lines lie on the one fine lattice, so features and the outline fall on grid lines
    exactly as on a uniform grid, with under half the triangles.
    """
    lines = lo + DOOR_GRID_M * np.arange(round((hi - lo) / DOOR_GRID_M) + 1)
    keep = np.arange(len(lines)) % DOOR_COARSE_EVERY == 0
    keep[[0, -1]] = True
    for a, b in fine_bands:
        keep |= (lines >= a - 1e-9) & (lines <= b + 1e-9)
    graded: FloatArray = lines[keep]
    return graded


def build_door() -> Mesh:
    """A mock-up car door panel with handle recess, mirror mount, window frame, ribs, creases."""
    u = _graded_axis(-0.5, 0.5, DOOR_FINE_U)
    v = _graded_axis(-0.45, 0.45, DOOR_FINE_V)
    gu, gv = np.meshgrid(u, v)
    height = _door_relief(gu, gv)
    cu, cv = (gu[:-1, :-1] + gu[1:, 1:]) / 2, (gv[:-1, :-1] + gv[1:, 1:]) / 2
    panel = cv <= 0.15
    frame_outer = (np.abs(cu) <= 0.46) & (cv <= 0.45)
    opening = (np.abs(cu) < 0.42) & (cv > 0.15) & (cv < 0.41) & ~_sail(cu, cv, inset=0.0)
    cells = panel | (frame_outer & ~opening)
    slab = heightfield_slab(u, v, height, cells, depth=0.06, name="door")
    return _centred(slab, yaw_deg=10.0, centre=(0.0, 0.0, 1.25))


# --- the foam chair --------------------------------------------------------------------------

CHAIR_GRID_M = 0.006


def _cushion(
    half: tuple[float, float, float],
    centre: tuple[float, float, float],
    radius: float,
    bulge: float,
    axis: int,
    sign: float,
) -> Mesh:
    """A rounded foam block whose face on ``sign * axis`` swells by ``bulge`` in its middle."""
    box = rounded_box(half, radius, CHAIR_GRID_M)
    p = box.vertices.copy()
    others = [a for a in range(3) if a != axis]
    swell = np.ones(len(p))
    for a in others:
        swell *= np.clip(1 - (p[:, a] / half[a]) ** 2, 0, None)
    towards = np.clip(sign * p[:, axis] / half[axis], 0, None)
    p[:, axis] += sign * bulge * swell * towards
    return Mesh(p + np.asarray(centre), box.triangles, "cushion")


def build_chair() -> Mesh:
    """A foam armchair: seat, backrest and arms as soft rounded cushions, mostly featureless."""
    base = _cushion((0.34, 0.12, 0.30), (0.0, -0.28, 0.0), 0.07, 0.01, axis=2, sign=-1)
    seat = _cushion((0.26, 0.07, 0.26), (0.0, -0.10, -0.02), 0.06, 0.025, axis=1, sign=1)
    dip = seat.vertices.copy()
    top = dip[:, 1] > -0.10
    dip[top, 1] -= 0.02 * np.exp(-((dip[top, 0] / 0.13) ** 2 + ((dip[top, 2] + 0.02) / 0.13) ** 2))
    seat = Mesh(dip, seat.triangles, "seat")
    back = _cushion((0.34, 0.30, 0.08), (0.0, 0.0, 0.0), 0.07, 0.025, axis=2, sign=-1)
    recline = _pose(0.0, (0.0, 0.12, 0.22))
    a = np.radians(-12.0)
    recline[:3, :3] = [[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]]
    back = back.transformed(recline)
    arms = [
        _cushion((0.07, 0.17, 0.28), (side * 0.31, -0.08, 0.0), 0.06, 0.012, axis=1, sign=1)
        for side in (-1.0, 1.0)
    ]
    chair = merge([base, seat, back, *arms], name="chair")
    return _centred(chair.transformed(np.diag([0.9, 0.9, 0.9, 1.0])), -20.0, (0.0, 0.0, 1.25))


# --- the figurine ----------------------------------------------------------------------------


def _skin(amplitude: float, seed: int) -> Callable[[FloatArray, FloatArray], FloatArray]:
    """A fixed, smooth bumpy relief: a few sine waves in (along, theta)."""
    rng = np.random.default_rng(seed)
    waves = [(rng.integers(3, 12), rng.integers(2, 9), rng.uniform(0, 2 * np.pi)) for _ in range(6)]

    def bump(along: FloatArray, theta: FloatArray) -> FloatArray:
        relief = np.zeros(np.broadcast_shapes(along.shape, theta.shape))
        for k_along, k_around, phase in waves:
            relief += np.sin(np.pi * k_along * along + phase) * np.cos(k_around * theta + phase)
        return 1.0 + amplitude / len(waves) * 2 * relief

    return bump


def _horn(
    base: FloatArray, direction: FloatArray, curl: FloatArray, length: float, radius: float
) -> Mesh:
    """A tapered, curved horn ending in a point."""
    s = np.linspace(0.0, 1.0, 40)[:, None]
    centres = base + length * (s * direction + 0.35 * s**2 * curl)
    radii = radius * (1 - s[:, 0]) ** 0.9
    return tube(centres, radii, 28, "horn")


def build_figurine() -> Mesh:
    """A small horned figurine (toy triceratops): head, frill, horns, legs, tail, bumpy skin."""
    parts = [
        ellipsoid(
            (0.0, 0.12, 0.0), (1, 0, 0), (0.12, 0.07, 0.075), 120, 120, "body", _skin(0.05, 1)
        ),
        ellipsoid(
            (0.16, 0.14, 0.0), (1, -0.2, 0), (0.06, 0.042, 0.045), 80, 96, "head", _skin(0.04, 2)
        ),
        tube(
            [[0.18, 0.13, 0.0], [0.21, 0.12, 0.0], [0.235, 0.105, 0.0]],
            [0.032, 0.02, 0.0],
            48,
            "beak",
        ),
        ellipsoid(
            (0.115, 0.19, 0.0),
            (0.8, 0.6, 0),
            (0.008, 0.065, 0.075),
            30,
            120,
            "frill",
            lambda along, theta: 1.0 + 0.07 * np.cos(14 * theta) + 0 * along,
        ),
    ]
    for side in (-1.0, 1.0):
        parts.append(
            _horn(
                np.array([0.17, 0.165, side * 0.025]),
                np.array([0.5, 0.8, side * 0.25]),
                np.array([1.0, -0.3, 0.0]),
                0.075,
                0.011,
            )
        )
        parts.append(
            ellipsoid((0.19, 0.155, side * 0.036), (1, 0, 0), (0.006, 0.006, 0.006), 12, 16, "eye")
        )
        for x in (-0.07, 0.06):
            parts.append(
                tube(
                    [
                        [x, 0.11, side * 0.045],
                        [x + 0.005, 0.05, side * 0.055],
                        [x, 0.0, side * 0.058],
                    ],
                    [0.028, 0.022, 0.02],
                    36,
                    "leg",
                )
            )
    parts.append(
        _horn(
            np.array([0.215, 0.125, 0.0]),
            np.array([0.3, 1.0, 0.0]),
            np.array([-1.0, 0.0, 0.0]),
            0.035,
            0.008,
        )
    )
    s = np.linspace(0.0, 1.0, 50)[:, None]
    tail = np.column_stack(
        [-0.1 - 0.14 * s[:, 0], 0.11 - 0.08 * s[:, 0] ** 1.5, 0.03 * np.sin(3 * s[:, 0])]
    )
    parts.append(tube(tail, 0.04 * (1 - s[:, 0]), 36, "tail"))
    figurine = merge(parts, name="figurine")
    return _centred(figurine, yaw_deg=40.0, centre=(0.0, 0.0, 1.1))


# --- the registry ----------------------------------------------------------------------------

BUILT_IN: dict[str, SceneBuilder] = {
    "door": build_door,
    "chair": build_chair,
    "figurine": build_figurine,
}


def _generated_builder(name: str) -> SceneBuilder | None:
    """The builder of a ``FAMILY[:SEED]`` name, or None when ``name`` is not one."""
    family, colon, seed = name.partition(":")
    if family not in GENERATED or (colon and not (seed.isascii() and seed.isdigit())):
        return None
    build, number = GENERATED[family], int(seed or 0)
    return lambda: build(number)


class SceneCatalog(Mapping[str, SceneBuilder]):
    """Scene name -> builder: the built-ins, and ``FAMILY[:SEED]`` for the generated families.

    Iterating (and ``len``) covers the built-ins only; a generated name is found by lookup.
    """

    def __getitem__(self, name: str) -> SceneBuilder:
        if name in BUILT_IN:
            return BUILT_IN[name]
        builder = _generated_builder(name)
        if builder is None:
            raise KeyError(name)
        return builder

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and (name in BUILT_IN or _generated_builder(name) is not None)

    def __iter__(self) -> Iterator[str]:
        return iter(BUILT_IN)

    def __len__(self) -> int:
        return len(BUILT_IN)


SCENES = SceneCatalog()


def _summary(builder: Callable[..., Mesh]) -> str:
    return (builder.__doc__ or "").strip().splitlines()[0].rstrip(".")


def list_scenes() -> list[tuple[str, str]]:
    """``(name, one-line description)`` of every built-in scene, in registry order."""
    return [(name, _summary(builder)) for name, builder in BUILT_IN.items()]


def list_generated() -> list[tuple[str, str]]:
    """``(FAMILY:SEED, one-line description)`` of every generated scene family."""
    return [(f"{name}:SEED", _summary(builder)) for name, builder in GENERATED.items()]


def canonical_name(name: str) -> str:
    """The name a scene is cached and labelled under: ``keys`` is ``keys:0``."""
    if name in GENERATED:
        return f"{name}:0"
    family, _, seed = name.partition(":")
    return f"{family}:{int(seed)}" if _generated_builder(name) is not None else name


@functools.cache
def _cached(name: str) -> Mesh:
    mesh = SCENES[name]()
    mesh.vertices.setflags(write=False)
    mesh.triangles.setflags(write=False)
    return Mesh(mesh.vertices, mesh.triangles, name=name)


def build_scene(name: str) -> Mesh:
    """The mesh of a built-in or generated scene (built once per process, shared read-only).

    Raises
    ------
    ValueError
        No scene of that name; the message lists the known ones and the generated syntax.
    """
    if name not in SCENES:
        families = ", ".join(f"{family}:SEED" for family in GENERATED)
        raise ValueError(
            f"unknown scene {name!r}; choose one of: {', '.join(BUILT_IN)}, or a generated "
            f"scene {families} (SEED a whole number >= 0)"
        )
    return _cached(canonical_name(name))
