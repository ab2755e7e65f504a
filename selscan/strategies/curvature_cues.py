"""A curvature cue for gentle features: PCA surface variation over a range-image neighbourhood.

Low smooth bumps raise no silhouette, step or crease at the coarse step: neighbouring rays
agree, and the bend between three of them stays under any crease threshold. Over a wider
neighbourhood they still show. For every cell, the 3D points of its ``(2k+1) x (2k+1)``
neighbourhood of the range image (5 x 5 by default) have a covariance with eigenvalues
``l0 <= l1 <= l2``; the **surface variation** ``l0 / (l0 + l1 + l2)`` is 0 on a plane and grows
as the patch bends. A cell is flagged when all three hold:

- ``l0 > noise_factor x range_noise_m**2``: the patch departs from its plane by more than the
  range noise can explain. ``l0`` is the variance along the patch's normal, which range noise
  alone raises by at most ``range_noise_m**2``, so this bound holds at any step and range (on a
  fine level's dense cloud it is the binding one);
- ``l0 / (l0 + l1 + l2) > min_variation``: the bend is large against the patch's size (the
  ratio is scale-free);
- **the bend is local**: over the neighbourhood of twice the half-width (9 x 9), the variation
  grows by less than ``max_growth`` (2). On a sphere or a cylinder of any radius it grows about
  4 times (a quadric's deviation from its plane grows as the square of the patch width, the
  patch's spread as the width), on a bump it stays under 1 (the bigger patch takes in the flat
  around it), and on a noisy plane it falls to 1/4. This is what tells a 3 mm bump from a
  featureless dome: by the variation alone they overlap (a sphere of radius R over a patch of
  ray spacing s gives about ``0.35 (s / R)**2``, 0.001-0.003 for the 0.2-0.3 m radii of a dome
  at 1.2 m and 0.51 deg, the same as a 3-5 mm bump). Both variations are taken with the range
  noise variance removed from ``l0`` first, since noise adds the same to either and would pull
  a dome's growth towards 1/4. ``max_growth = inf`` turns the test off.

A neighbourhood needs ``min_points`` returns (and the wider one ``min_points`` scaled to its
size); cells with fewer (near an outline) get no cue and are left to the silhouette cue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from selscan.strategies.range_image import RangeImage, neighbour

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CurvatureParams:
    """Thresholds of the curvature cue (see the module docstring).

    Attributes
    ----------
    min_variation : float
        Smallest surface variation that is a feature (scale-free).
    noise_factor : float
        ``l0`` must exceed this times the range noise variance.
    range_noise_m : float
        Range noise (1 sigma) of the rangefinder, metres.
    radius_cells : int
        Half-width of the neighbourhood in cells (2: 5 x 5).
    min_points : int
        Fewest returns in a neighbourhood for a cue.
    max_growth : float
        Largest growth of the variation from the neighbourhood to the one twice as wide for a
        local bend (``inf``: no locality test).
    """

    min_variation: float = 0.0005
    noise_factor: float = 4.0
    range_noise_m: float = 0.0005
    radius_cells: int = 2
    min_points: int = 20
    max_growth: float = 2.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_variation) and 0.0 <= self.min_variation < 1.0 / 3.0):
            raise ValueError(
                f"min_variation must lie in [0, 1/3) (a surface variation), "
                f"got {self.min_variation}"
            )
        if not (math.isfinite(self.noise_factor) and self.noise_factor >= 0.0):
            raise ValueError(f"curvature noise_factor must be >= 0, got {self.noise_factor}")
        if not (math.isfinite(self.range_noise_m) and self.range_noise_m >= 0.0):
            raise ValueError(f"range_noise_m must be >= 0 metres, got {self.range_noise_m}")
        if self.radius_cells < 1:
            raise ValueError(f"radius_cells must be at least 1, got {self.radius_cells}")
        if not (self.max_growth > 0.0):
            raise ValueError(f"max_growth must be a positive number, got {self.max_growth}")
        window = (2 * self.radius_cells + 1) ** 2
        if not 4 <= self.min_points <= window:
            raise ValueError(
                f"min_points must lie in [4, {window}] for a {self.radius_cells}-cell radius, "
                f"got {self.min_points}"
            )


@dataclass(frozen=True)
class SurfaceVariation:
    """Per cell: the patch's smallest covariance eigenvalue, its eigenvalue sum and its size.

    ``normal_var`` and ``total_var`` are NaN where the cell has no return or its neighbourhood
    fewer than ``min_points`` of them.
    """

    normal_var: FloatArray
    total_var: FloatArray
    count: npt.NDArray[np.int64]

    @property
    def variation(self) -> FloatArray:
        """``l0 / (l0 + l1 + l2)``, NaN where undefined."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.asarray(self.normal_var / self.total_var, dtype=np.float64)


def surface_variation(image: RangeImage, radius: int = 2, min_points: int = 20) -> SurfaceVariation:
    """PCA of every cell's neighbourhood of points (vectorised: sums over shifted images).

    The points are taken relative to the cell's own point, so the sums stay small and the
    covariance keeps its precision (``l0`` is a few 1e-8 m**2 on a 0.2 mm-noise plane).
    """
    h, w = image.shape
    centre = np.nan_to_num(image.points)
    hit = image.hit
    count = np.zeros((h, w), dtype=np.int64)
    first = np.zeros((h, w, 3))
    second = np.zeros((h, w, 3, 3))
    for dr in range(-radius, radius + 1):
        for dc in range(-radius, radius + 1):
            other = neighbour(image.points, dr, dc, np.nan)
            ok = np.isfinite(other).all(axis=2)
            d = np.where(ok[..., None], other - centre, 0.0)
            count += ok
            first += d
            second += d[..., :, None] * d[..., None, :]
    enough = hit & (count >= min_points)
    n = np.maximum(count, 1)[..., None]
    mean = first / n
    cov = second / n[..., None] - mean[..., :, None] * mean[..., None, :]
    eig = np.linalg.eigvalsh(cov[enough])  # ascending
    normal_var = np.full((h, w), np.nan)
    total_var = np.full((h, w), np.nan)
    normal_var[enough] = np.clip(eig[:, 0], 0.0, None)
    total_var[enough] = eig.sum(axis=1)
    return SurfaceVariation(normal_var, total_var, count)


def curvature_cells(image: RangeImage, params: CurvatureParams | None = None) -> BoolArray:
    """Cells whose neighbourhood bends more than the noise and ``min_variation`` allow, and
    locally (see the module docstring)."""
    p = params or CurvatureParams()
    if 0 in image.shape:
        return np.zeros(image.shape, dtype=bool)
    sv = surface_variation(image, p.radius_cells, p.min_points)
    with np.errstate(invalid="ignore"):
        flagged = (sv.normal_var > p.noise_factor * p.range_noise_m**2) & (
            sv.variation > p.min_variation
        )
    if math.isinf(p.max_growth) or not flagged.any():
        return np.asarray(flagged, dtype=bool)
    wide = 2 * p.radius_cells
    share = p.min_points / (2 * p.radius_cells + 1) ** 2
    wider = surface_variation(image, wide, math.ceil(share * (2 * wide + 1) ** 2))
    noise = p.range_noise_m**2  # what the range noise adds to l0 at either size: not shape
    with np.errstate(invalid="ignore", divide="ignore"):
        near = np.clip(sv.normal_var - noise, 0.0, None) / sv.total_var
        far = np.clip(wider.normal_var - noise, 0.0, None) / wider.total_var
        local = far < p.max_growth * near
    return np.asarray(flagged & local, dtype=bool)
