"""Normalisation of a cloud before GNG / NG training, and its inverse.

The paper normalises the cloud "such that its variance is unity". We read that as one isotropic
transform: subtract the centroid, then divide every coordinate by one scale

    s = sqrt((var_x + var_y + var_z) / 3),

so the *per-coordinate average variance* is 1 (equivalently the mean squared distance to the
centroid is 3). One scale keeps the shape: angles and length ratios survive, which matters because
ROI detection compares edge lengths with their mean. Per-axis standardisation (each axis to unit
variance) is available as ``mode="per_axis"``, but it stretches thin axes (a panel's depth by 4-5x)
and so changes which edges count as long.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
NormalizationMode = Literal["isotropic", "per_axis"]


def _as_points(points: npt.ArrayLike, what: str = "points") -> FloatArray:
    """Coerce to a finite (n, 3) float64 array or raise a ValueError naming the problem."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{what} must be an (n, 3) array of x, y, z; got shape {arr.shape}")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{what} has {int(bad.sum())} rows with NaN or inf (first at row {first}); "
            "drop or repair them before normalising"
        )
    return arr


@dataclass(frozen=True)
class Normalization:
    """An affine map ``(p - mean) / scale`` and its inverse.

    Attributes
    ----------
    mean : (3,) float
        The cloud's centroid, in the cloud's units.
    scale : (3,) float
        Divisor per axis; all three equal for the isotropic mode.
    mode : str
        ``"isotropic"`` or ``"per_axis"``.
    """

    mean: FloatArray
    scale: FloatArray
    mode: NormalizationMode = "isotropic"

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, dtype=np.float64).reshape(3)
        scale = np.broadcast_to(np.asarray(self.scale, dtype=np.float64), (3,)).copy()
        if not (np.isfinite(mean).all() and np.isfinite(scale).all() and (scale > 0).all()):
            raise ValueError(f"normalisation needs a finite mean and positive scales; got {scale}")
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "scale", scale)

    @property
    def isotropic(self) -> bool:
        """True when one scale applies to every axis (lengths map by one factor)."""
        return bool(self.scale[0] == self.scale[1] == self.scale[2])

    def apply(self, points: npt.ArrayLike) -> FloatArray:
        """Cloud units -> normalised units, (n, 3) -> (n, 3)."""
        return (_as_points(points) - self.mean) / self.scale

    def invert(self, points: npt.ArrayLike) -> FloatArray:
        """Normalised units -> cloud units, (n, 3) -> (n, 3)."""
        return _as_points(points) * self.scale + self.mean

    def scale_length(self, length: float | npt.ArrayLike) -> FloatArray:
        """A normalised length (e.g. a quantisation error) in the cloud's units.

        Raises
        ------
        ValueError
            For a per-axis normalisation, where lengths have no single factor.
        """
        if self.mode != "isotropic" or not self.isotropic:
            raise ValueError(
                "a per-axis normalisation has no single length factor; "
                "measure lengths after invert() instead"
            )
        scaled: FloatArray = np.asarray(length, dtype=np.float64) * self.scale[0]
        return scaled

    def unscale_length(self, length: float | npt.ArrayLike) -> FloatArray:
        """A length in the cloud's units expressed in normalised units (isotropic only)."""
        factor = self.scale_length(1.0)
        return np.asarray(length, dtype=np.float64) / factor


def fit_normalization(
    points: npt.ArrayLike, mode: NormalizationMode = "isotropic"
) -> Normalization:
    """Fit the normalisation of a cloud.

    Parameters
    ----------
    points : (n, 3) float
        The cloud, finite, at least two distinct points.
    mode : {"isotropic", "per_axis"}
        ``isotropic`` (default, the paper's): one scale, per-coordinate average variance 1.
        ``per_axis``: each axis to unit variance; an axis with zero spread keeps scale 1.

    Raises
    ------
    ValueError
        For a malformed cloud, NaN/inf rows, or a cloud whose points all coincide.
    """
    arr = _as_points(points)
    if arr.shape[0] < 2:
        raise ValueError(f"need at least 2 points to normalise a cloud; got {arr.shape[0]}")
    mean = arr.mean(axis=0)
    var = ((arr - mean) ** 2).mean(axis=0)
    if mode == "isotropic":
        total = float(var.mean())
        if not total > 0.0:
            raise ValueError("all points coincide: a cloud with zero spread cannot be normalised")
        return Normalization(mean=mean, scale=np.full(3, np.sqrt(total)), mode="isotropic")
    if mode == "per_axis":
        if not float(var.max()) > 0.0:
            raise ValueError("all points coincide: a cloud with zero spread cannot be normalised")
        std = np.sqrt(var)
        return Normalization(mean=mean, scale=np.where(std > 0.0, std, 1.0), mode="per_axis")
    raise ValueError(f"unknown normalisation mode {mode!r}; use 'isotropic' or 'per_axis'")
