"""The emulated laser rangefinder: ranges, noise, strength and flags for integer poses.

Range
    The distance from the beam origin to the first hit along the beam direction of
    :func:`selscan.geometry.beam_directions` (the origin is the head-frame offset rotated with
    the head, :func:`selscan.geometry.beam_origins`). A miss, a hit nearer than ``min_range_m``
    or beyond ``max_range_m`` and a signal below ``detect_threshold`` are "no return": NaN range,
    strength 0 and the ``NO_RETURN`` flag.

Noise
    Gaussian, ``sigma = mm * 1e-3 + ppm * 1e-6 * range`` metres. It is counter-based: the
    standard normal for a shot is a pure function of ``(seed, pan_pos, tilt_pos, shot)``
    (splitmix64 hashing, then Box-Muller), so the same seed and pose give the same range in any
    order, and a resumed scan sees exactly what an uninterrupted one saw.

Strength
    A lidar-equation model, unitless counts in a u16::

        raw = strength_at_1m * cos(incidence) * (1 m / range)**2

    clipped to [0, 65535]. ``raw >= 65535`` sets ``SATURATED`` (very close, head-on targets),
    ``raw < weak_threshold`` sets ``WEAK`` (grazing incidence or far), and
    ``raw < detect_threshold`` is no return. Saturated and weak shots still carry a range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from drivers.interface import SampleFlags
from drivers.protocol import degrees_from_positions
from selscan.geometry import beam_directions, beam_origins
from sim_device.scene import MeshScene

FloatArray = npt.NDArray[np.float64]
U16Array = npt.NDArray[np.uint16]

STRENGTH_FULL_SCALE = 65535

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


@dataclass(frozen=True)
class NoiseModel:
    """Range noise ``sigma = mm`` millimetres ``+ ppm`` parts per million of the range.

    The default is that of a good phase-based rangefinder; ``NoiseModel(0, 0)`` is noise-free.
    """

    mm: float = 0.5
    ppm: float = 100.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mm) and np.isfinite(self.ppm)) or self.mm < 0 or self.ppm < 0:
            raise ValueError(
                f"noise must be finite and >= 0 (got {self.mm} mm, {self.ppm} ppm); "
                "use 0 for noise-free ranges"
            )

    @classmethod
    def parse(cls, text: str) -> NoiseModel:
        """Parse the ``--noise MM[,PPM]`` option: ``"0"``, ``"0.5"``, ``"0.5,100"``.

        A lone ``MM`` means no range-proportional part; ``0`` is noise-free.

        Raises
        ------
        ValueError
            Not one or two non-negative numbers separated by a comma.
        """
        parts = [p.strip() for p in text.split(",")]
        try:
            if len(parts) not in (1, 2):
                raise ValueError
            values = [float(p) for p in parts]
        except ValueError:
            raise ValueError(
                f"--noise {text!r}: expected MM[,PPM], e.g. 0.5,100 (0 for noise-free)"
            ) from None
        return cls(values[0], values[1] if len(values) == 2 else 0.0)

    @property
    def is_zero(self) -> bool:
        """Whether ranges come out exact."""
        return self.mm == 0 and self.ppm == 0

    def sigma_m(self, range_m: npt.ArrayLike) -> FloatArray:
        """Standard deviation in metres for ranges ``range_m`` (metres)."""
        return self.mm * 1e-3 + self.ppm * 1e-6 * np.asarray(range_m, dtype=np.float64)


@dataclass(frozen=True)
class StrengthModel:
    """Return strength from range and incidence angle (see the module docstring)."""

    strength_at_1m: float = 40_000.0
    weak_threshold: float = 1_000.0
    detect_threshold: float = 20.0

    def raw(self, range_m: FloatArray, cos_incidence: FloatArray) -> FloatArray:
        """Unclipped strength counts; 0 where the range is not finite or not positive."""
        with np.errstate(divide="ignore", invalid="ignore"):
            value = self.strength_at_1m * cos_incidence / (range_m * range_m)
        return np.where(np.isfinite(value) & (range_m > 0), value, 0.0)


@dataclass(frozen=True)
class RangefinderConfig:
    """Everything that shapes a shot apart from the scene."""

    noise: NoiseModel = field(default_factory=NoiseModel)
    strength: StrengthModel = field(default_factory=StrengthModel)
    seed: int = 0
    min_range_m: float = 0.05
    max_range_m: float = 30.0
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError(
                f"need 0 <= min_range_m < max_range_m, got {self.min_range_m}, {self.max_range_m}"
            )


@dataclass(frozen=True)
class Shots:
    """The result of a batch of shots; arrays of shape (n,).

    Attributes
    ----------
    range_m : float64
        Measured range in metres, NaN for no return.
    strength : uint16
        Return strength counts (0 for no return).
    flags : uint16
        :class:`drivers.interface.SampleFlags` bits: ``VALID`` or ``NO_RETURN``, plus
        ``WEAK`` / ``SATURATED``.
    """

    range_m: FloatArray
    strength: U16Array
    flags: U16Array

    def __len__(self) -> int:
        return int(self.range_m.shape[0])


class Rangefinder:
    """A laser rangefinder on a pan-tilt head, looking into a :class:`MeshScene`."""

    def __init__(self, scene: MeshScene, config: RangefinderConfig | None = None) -> None:
        self.scene = scene
        self.config = config if config is not None else RangefinderConfig()

    def measure(
        self,
        pan_pos: npt.ArrayLike,
        tilt_pos: npt.ArrayLike,
        pan_res_arcsec: float,
        tilt_res_arcsec: float,
        shot: npt.ArrayLike = 0,
    ) -> Shots:
        """Shoot at integer axis positions, one ray per element, in one batch.

        Parameters
        ----------
        pan_pos, tilt_pos : (n,) int
            Axis positions (device steps); they broadcast against each other.
        pan_res_arcsec, tilt_res_arcsec : float
            Arc-seconds per position of each axis.
        shot : int or (n,) int
            Repeat counter at a pose: different values give independent noise draws
            (0 for the usual single shot).

        Returns
        -------
        Shots
            Ranges (NaN for no return), strengths and flags.

        Raises
        ------
        ValueError
            A position or shot counter is not a whole number, or the resolutions are not
            positive.
        """
        if not (pan_res_arcsec > 0 and tilt_res_arcsec > 0):
            raise ValueError(
                f"axis resolutions must be positive arc-seconds per position, "
                f"got {pan_res_arcsec}, {tilt_res_arcsec}"
            )
        pan, tilt, shots = np.broadcast_arrays(
            np.atleast_1d(_integers(pan_pos, "pan_pos")),
            np.atleast_1d(_integers(tilt_pos, "tilt_pos")),
            _integers(shot, "shot"),
        )
        pan_deg = degrees_from_positions(pan, float(pan_res_arcsec))
        tilt_deg = degrees_from_positions(tilt, float(tilt_res_arcsec))
        directions = beam_directions(pan_deg, tilt_deg).reshape(-1, 3)
        origins = beam_origins(pan_deg, tilt_deg, self.config.offset_m).reshape(-1, 3)
        hits = self.scene.hits(origins, directions)
        return self._shots(
            hits.range_m, hits.cos_incidence, pan.ravel(), tilt.ravel(), shots.ravel()
        )

    def _shots(
        self,
        true_m: FloatArray,
        cos_incidence: FloatArray,
        pan: npt.NDArray[np.int64],
        tilt: npt.NDArray[np.int64],
        shot: npt.NDArray[np.int64],
    ) -> Shots:
        cfg = self.config
        raw = cfg.strength.raw(true_m, cos_incidence)
        returned = (
            np.isfinite(true_m)
            & (true_m >= cfg.min_range_m)
            & (true_m <= cfg.max_range_m)
            & (raw >= cfg.strength.detect_threshold)
        )
        range_m = np.where(returned, true_m, np.nan)
        if not cfg.noise.is_zero:
            # Draw only for returns: the draw is keyed by pose, so skipping misses is free.
            z = standard_normals(cfg.seed, pan[returned], tilt[returned], shot[returned])
            range_m[returned] += cfg.noise.sigma_m(true_m[returned]) * z
        strength = np.where(returned, np.clip(np.rint(raw), 0, STRENGTH_FULL_SCALE), 0)
        flags = np.where(returned, int(SampleFlags.VALID), int(SampleFlags.NO_RETURN))
        flags |= np.where(returned & (raw >= STRENGTH_FULL_SCALE), int(SampleFlags.SATURATED), 0)
        flags |= np.where(returned & (raw < cfg.strength.weak_threshold), int(SampleFlags.WEAK), 0)
        return Shots(range_m, strength.astype(np.uint16), flags.astype(np.uint16))


def _integers(values: npt.ArrayLike, label: str) -> npt.NDArray[np.int64]:
    """Whole numbers as int64; fractional or non-finite values are an error, not truncated."""
    array = np.asarray(values)
    if array.dtype.kind in "iub":
        return array.astype(np.int64)
    as_float = array.astype(np.float64)
    if not (np.isfinite(as_float).all() and (as_float == np.round(as_float)).all()):
        raise ValueError(f"{label} must be whole axis positions (device steps), got {values!r}")
    return as_float.astype(np.int64)


def _splitmix64(x: npt.NDArray[np.uint64]) -> npt.NDArray[np.uint64]:
    """One splitmix64 step on every element (uint64 arithmetic wraps, as intended)."""
    z = x + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


def _as_u64(values: npt.ArrayLike, shape: tuple[int, ...]) -> npt.NDArray[np.uint64]:
    """Integers (negative ones too, two's complement) as uint64 of a given shape."""
    ints = np.broadcast_to(np.asarray(values, dtype=np.int64), shape)
    return np.ascontiguousarray(ints).view(np.uint64)


def standard_normals(
    seed: int, pan_pos: npt.ArrayLike, tilt_pos: npt.ArrayLike, shot: npt.ArrayLike = 0
) -> FloatArray:
    """Reproducible standard normals, one per pose, keyed by ``(seed, pan, tilt, shot)``.

    A counter-based generator: each value depends only on its key, never on call order.
    """
    shape = np.broadcast_shapes(
        np.shape(np.atleast_1d(pan_pos)), np.shape(np.atleast_1d(tilt_pos)), np.shape(shot)
    )
    key = _splitmix64(np.array([int(seed) % (1 << 64)], dtype=np.uint64))
    for part in (pan_pos, tilt_pos, shot):
        key = _splitmix64(key ^ _as_u64(part, shape))
    u1 = _unit_open(_splitmix64(key ^ np.uint64(1)))
    u2 = _unit_open(_splitmix64(key ^ np.uint64(2)))
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)


def _unit_open(bits: npt.NDArray[np.uint64]) -> FloatArray:
    """Uniform doubles in the open interval (0, 1) from the top 53 bits."""
    return ((bits >> np.uint64(11)).astype(np.float64) + 0.5) * (1.0 / (1 << 53))
