"""Discontinuities of a range image: where neighbouring rays disagree, the fine scan is needed.

Three cues, each a boolean grid over the cells of a :class:`RangeImage`, all scale-free (they
compare a cell with its own neighbours, so an object's size and distance do not matter):

- **silhouette**: a cell with a return next to a measured cell without one (hit/miss border);
  the object's outline lies between the two rays;
- **depth step**: a cell with a return whose point lies farther from a neighbour's point than
  ``jump_factor`` times the spacing of the two rays at that range (``r * step * |offset|``): a
  step, an occluding edge, or a surface seen so obliquely that the coarse raster undersamples
  it. Both cells of the pair are flagged;
- **crease**: a cell whose point bends the line through its two opposite neighbours (along a
  row, a column or a diagonal) by more than the crease threshold: the angle between
  ``p - p_prev`` and ``p_next - p``. That is a second difference of the surface made
  independent of the ray spacing. The threshold of each cell is ``max(crease_deg,
  noise_factor x bend noise)``, where the bend noise ``sqrt(6) x range_noise_m / spacing``
  (radians) is what the rangefinder's range noise alone bends a straight line by at that cell's
  ray spacing: fine rasters and near objects raise it. (The scan's own bend statistics cannot
  tell noise from shape: on a bumpy object most bends are shape.) Triples that span a depth
  step are left to that cue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from selscan.strategies.range_image import DIRECTIONS, RangeImage, neighbour

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class RangeCueParams:
    """Thresholds of the range-image cues (see the module docstring).

    Attributes
    ----------
    jump_factor : float
        Neighbour distance over the expected ray spacing above which a pair is a depth step.
    crease_deg : float
        Smallest bend angle that is a crease, degrees.
    noise_factor : float
        The crease threshold is at least this times the bend noise of the range noise.
    silhouettes : bool
        Flag hit/miss borders.
    range_noise_m : float
        Range noise (1 sigma) of the rangefinder, metres: its specification.
    """

    jump_factor: float = 3.0
    crease_deg: float = 35.0
    noise_factor: float = 3.0
    silhouettes: bool = True
    range_noise_m: float = 0.0005

    def __post_init__(self) -> None:
        if not (math.isfinite(self.jump_factor) and self.jump_factor > 1.0):
            raise ValueError(f"jump_factor must be a number above 1, got {self.jump_factor}")
        if not (0.0 < self.crease_deg < 180.0):
            raise ValueError(f"crease_deg must lie in (0, 180) degrees, got {self.crease_deg}")
        if not (math.isfinite(self.noise_factor) and self.noise_factor >= 0.0):
            raise ValueError(f"noise_factor must be >= 0, got {self.noise_factor}")
        if not (math.isfinite(self.range_noise_m) and self.range_noise_m >= 0.0):
            raise ValueError(f"range_noise_m must be >= 0 metres, got {self.range_noise_m}")


@dataclass(frozen=True)
class RangeCues:
    """The flagged cells of each cue, and the largest crease threshold used (degrees)."""

    silhouette: BoolArray
    depth_step: BoolArray
    crease: BoolArray
    crease_threshold_deg: float

    @property
    def any(self) -> BoolArray:
        """Cells flagged by at least one cue."""
        return np.asarray(self.silhouette | self.depth_step | self.crease, dtype=bool)

    def counts(self) -> dict[str, int]:
        """Flagged cells per cue (for the session log)."""
        return {
            "silhouette": int(self.silhouette.sum()),
            "depth_step": int(self.depth_step.sum()),
            "crease": int(self.crease.sum()),
        }


def _offsets() -> list[tuple[int, int]]:
    return [*DIRECTIONS, *((-dr, -dc) for dr, dc in DIRECTIONS)]


def miss_pairs(image: RangeImage, d_row: int, d_col: int) -> BoolArray:
    """Cells with a return whose neighbour ``(+d_row, +d_col)`` was measured without one."""
    miss = image.measured & ~image.hit
    return np.asarray(image.hit & neighbour(miss, d_row, d_col, False), dtype=bool)


def silhouette_cells(image: RangeImage) -> BoolArray:
    """Hit cells with at least one measured miss among their eight neighbours."""
    out = np.zeros(image.shape, dtype=bool)
    for dr, dc in _offsets():
        out |= miss_pairs(image, dr, dc)
    return out


def depth_steps(
    image: RangeImage,
    d_row: int,
    d_col: int,
    jump_factor: float,
    spacing_rad: float | None = None,
) -> BoolArray:
    """Cells whose neighbour ``(+d_row, +d_col)`` also hit and lies farther from them than
    ``jump_factor`` times the rays' spacing at the nearer range: a depth step.

    ``spacing_rad`` is the angle that spacing is taken at; by default the angle between the two
    rays (another, e.g. a coarser grid's step, asks what that grid would call a step).
    """
    pts = image.points
    other = neighbour(pts, d_row, d_col, np.nan)
    angle = image.offset_rad(d_row, d_col) if spacing_rad is None else spacing_rad
    with np.errstate(invalid="ignore"):
        gap = np.linalg.norm(pts - other, axis=2)
        near = np.fmin(image.range_m, np.linalg.norm(other, axis=2))
        return np.asarray(gap > jump_factor * near * angle, dtype=bool)


def jump_pairs(image: RangeImage, jump_factor: float) -> dict[tuple[int, int], BoolArray]:
    """Per offset: the cell and its neighbour both hit, and farther apart than a step allows."""
    return {(dr, dc): depth_steps(image, dr, dc, jump_factor) for dr, dc in _offsets()}


def _bends(image: RangeImage, jumps: dict[tuple[int, int], BoolArray]) -> list[FloatArray]:
    """Bend angle (degrees) at every cell along each direction, NaN where undefined."""
    pts = image.points
    bends: list[FloatArray] = []
    with np.errstate(invalid="ignore", divide="ignore"):
        for dr, dc in DIRECTIONS:
            prev = neighbour(pts, -dr, -dc, np.nan)
            nxt = neighbour(pts, dr, dc, np.nan)
            u, v = pts - prev, nxt - pts
            cos = np.einsum("ijk,ijk->ij", u, v) / (
                np.linalg.norm(u, axis=2) * np.linalg.norm(v, axis=2)
            )
            angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
            angle[jumps[(dr, dc)] | jumps[(-dr, -dc)]] = np.nan
            bends.append(np.asarray(angle, dtype=np.float64))
    return bends


def _crease_threshold(image: RangeImage, p: RangeCueParams, d_row: int, d_col: int) -> FloatArray:
    """Per-cell bend threshold (degrees) along one direction: the floor or the noise's bend."""
    spacing = image.range_m * image.offset_rad(d_row, d_col)
    with np.errstate(divide="ignore", invalid="ignore"):
        noise_deg = np.degrees(math.sqrt(6.0) * p.range_noise_m / spacing)
    return np.asarray(np.fmax(p.crease_deg, p.noise_factor * noise_deg), dtype=np.float64)


def range_cues(image: RangeImage, params: RangeCueParams | None = None) -> RangeCues:
    """Silhouettes, depth steps and creases of a range image (see the module docstring)."""
    p = params or RangeCueParams()
    shape = image.shape
    if 0 in shape:
        none = np.zeros(shape, dtype=bool)
        return RangeCues(none, none, none, p.crease_deg)
    silhouette = silhouette_cells(image) if p.silhouettes else np.zeros(shape, dtype=bool)
    jumps = jump_pairs(image, p.jump_factor)
    depth_step = np.zeros(shape, dtype=bool)
    for flags in jumps.values():
        depth_step |= flags
    crease = np.zeros(shape, dtype=bool)
    used = p.crease_deg
    for (dr, dc), bend in zip(DIRECTIONS, _bends(image, jumps), strict=True):
        threshold = _crease_threshold(image, p, dr, dc)
        with np.errstate(invalid="ignore"):
            crease |= bend > threshold
        finite = threshold[np.isfinite(bend)]
        if finite.size:
            used = max(used, float(finite.max()))
    return RangeCues(silhouette, depth_step, crease, used)
