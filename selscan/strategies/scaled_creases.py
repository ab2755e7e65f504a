"""Creases measured over a baseline the range noise cannot bend: the crease cue of any level.

The crease cue of :mod:`selscan.strategies.range_cues` bends the line through a cell's two
opposite neighbours. Its threshold rises with the bend that range noise alone gives at the ray
spacing, ``sqrt(6) x range_noise_m / spacing``: on a fine level's cloud (0.2 deg at 0.6 m, rays
2 mm apart) that is 32 deg per 0.5 mm of noise, so with ``noise_factor`` 3 no crease is ever
found there and a second level rescans silhouettes and steps only.

Here each cell's bend is taken between its neighbours ``k`` cells away on either side, with the
smallest ``k`` (1 to ``max_scale``) whose baseline ``k x spacing`` brings the noise's bend under
``crease_deg``: on the coarse scan that is ``k = 1`` (the plain cue), on a finer level the
baseline spans about what a coarse cell spans, so the same creases are seen at any level while
the cells flagged stay those next to the crease. Triples whose legs are longer than
``jump_factor`` x their rays' spacing are depth steps and left to that cue.

With ``peak_only``, of two cells side by side along a direction that both crease along it
(one-cell baseline), only the one nearer the scanner is kept. A step of a few ray spacings'
height (under the jump factor) bends the cells on both sides of it by about the same angle, so
the plain cue flags both; the margin of one cell already covers the space between the two
rays, so the second cell buys little (on a grid of raised keys it doubles the cells rescanned).
The nearer side is the raised one, the same side in every direction, so the diagonals agree
with the rows; comparing the bends instead lets the noise pick a side per direction.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from selscan.strategies.range_cues import RangeCueParams
from selscan.strategies.range_image import DIRECTIONS, RangeImage, neighbour

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def baseline_scale(
    image: RangeImage, params: RangeCueParams, d_row: int, d_col: int, max_scale: int
) -> IntArray:
    """Per cell, the baseline ``k``: 1 where the noise bends one cell's baseline by less than
    ``2 x crease_deg`` (the plain cue sees creases there), else the smallest ``k`` whose
    baseline keeps the noise's bend under ``crease_deg``.

    Cells without a return get 0; cells that would need more than ``max_scale`` get
    ``max_scale``.
    """
    if max_scale < 1:
        raise ValueError(f"max_scale must be at least 1, got {max_scale}")
    spacing = image.range_m * image.offset_rad(d_row, d_col)
    limit = math.radians(params.crease_deg)
    with np.errstate(divide="ignore", invalid="ignore"):
        need = params.noise_factor * math.sqrt(6.0) * params.range_noise_m / (limit * spacing)
    need = np.nan_to_num(need, nan=0.0)
    # Where the noise bends a one-cell baseline by less than twice crease_deg, the plain cue
    # still sees creases: keep it (the coarse scan's cells stay those of ``range_edges``).
    k = np.where(need <= 2.0, 1.0, np.ceil(need - 1e-9))
    k = np.clip(k, 1, max_scale).astype(np.int64)
    return np.asarray(np.where(np.isfinite(spacing), k, 0), dtype=np.int64)


def _bend_at_scale(
    image: RangeImage, params: RangeCueParams, d_row: int, d_col: int, k: int
) -> FloatArray:
    """Bend angle (degrees) through the neighbours ``k`` cells away; NaN across a depth step."""
    pts, rng = image.points, image.range_m
    prev = neighbour(pts, -k * d_row, -k * d_col, np.nan)
    nxt = neighbour(pts, k * d_row, k * d_col, np.nan)
    u, v = pts - prev, nxt - pts
    with np.errstate(invalid="ignore", divide="ignore"):
        lu, lv = np.linalg.norm(u, axis=2), np.linalg.norm(v, axis=2)
        cos = np.einsum("ijk,ijk->ij", u, v) / (lu * lv)
        angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        allowed = params.jump_factor * rng * image.offset_rad(k * d_row, k * d_col)
        angle[(lu > allowed) | (lv > allowed)] = np.nan
    return np.asarray(angle, dtype=np.float64)


def _nearer_side(hit: BoolArray, range_m: FloatArray, d_row: int, d_col: int) -> BoolArray:
    """``hit`` without the cells whose neighbour along ``(d_row, d_col)`` (either way) is also
    a crease of that direction and nearer to the scanner: of two creased cells side by side
    across a step, the one on the raised side stays."""
    near = np.where(hit, range_m, np.inf)
    before = neighbour(near, -d_row, -d_col, np.inf)
    after = neighbour(near, d_row, d_col, np.inf)
    return np.asarray(hit & (near <= before) & (near <= after), dtype=bool)


def crease_directions(
    image: RangeImage, params: RangeCueParams, max_scale: int = 4, *, peak_only: bool = False
) -> tuple[dict[tuple[int, int], BoolArray], int]:
    """Per line direction of :data:`DIRECTIONS`, the cells that crease along it at the
    noise-safe baseline, and the largest baseline used (in cells).

    ``peak_only``: of two adjacent creased cells keep the nearer only (module docstring).
    """
    out = {d: np.zeros(image.shape, dtype=bool) for d in DIRECTIONS}
    if 0 in image.shape:
        return out, 0
    used = 0
    for dr, dc in DIRECTIONS:
        scale = baseline_scale(image, params, dr, dc, max_scale)
        for k in np.unique(scale[scale > 0]).tolist():
            at_k = scale == k
            bend = _bend_at_scale(image, params, dr, dc, int(k))
            spacing = image.range_m * image.offset_rad(k * dr, k * dc)
            with np.errstate(divide="ignore", invalid="ignore"):
                noise = np.degrees(math.sqrt(6.0) * params.range_noise_m / spacing)
                threshold = np.fmax(params.crease_deg, params.noise_factor * noise)
                hit = at_k & (bend > threshold)
            if peak_only and k == 1:
                hit = _nearer_side(hit, image.range_m, dr, dc)
            out[(dr, dc)] |= hit
            used = max(used, int(k))
    return out, used


def scaled_crease_cells(
    image: RangeImage, params: RangeCueParams, max_scale: int = 4, *, peak_only: bool = False
) -> tuple[BoolArray, int]:
    """Crease cells at the noise-safe baseline (along any direction), and the largest baseline
    used (in cells).

    ``peak_only``: of two adjacent creased cells keep the nearer only (module docstring).
    """
    by_direction, used = crease_directions(image, params, max_scale, peak_only=peak_only)
    out = np.zeros(image.shape, dtype=bool)
    for cells in by_direction.values():
        out |= cells
    return out, used
