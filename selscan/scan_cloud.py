"""A cloud as a raster measured it: poses, ranges and points, misses included.

Kept apart from the strategies and the merge, which both read it, so that neither imports the
other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ScanCloud:
    """A cloud as a raster measured it.

    Attributes
    ----------
    step_deg : float
        Pan step of the scan (the cell size for planning), as the head scanned it.
    pan_deg, tilt_deg : (n,) float
        Pose of every sample.
    range_m : (n,) float
        NaN where there was no return.
    points : (n, 3) float
        Scanner-frame points in metres, NaN rows for no return.
    tilt_step_deg : float or None
        Tilt step when it differs from the pan step; None: the same.
    """

    step_deg: float
    pan_deg: FloatArray
    tilt_deg: FloatArray
    range_m: FloatArray
    points: FloatArray
    tilt_step_deg: float | None = None

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Samples with a return."""
        return np.asarray(np.isfinite(self.points).all(axis=1), dtype=bool)
