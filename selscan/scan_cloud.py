"""A cloud as a raster measured it: poses, ranges and points, misses included.

One type for every stage: the coarse scan that selection reads and each level's clouds that the
merge reads (:func:`selscan.merge.merge_clouds`), so a fine cloud can be selected on again
without converting it. Kept apart from the strategies and the merge, so that neither imports the
other.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from selscan.windows import ScanWindow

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
    level : int
        Where it stands in the merged model: 0 for the coarse scan, 1.. for fine levels.
    roi_id : int
        The region it rescans; -1 for the coarse scan.
    windows : tuple of ScanWindow
        The windows scanned; the merge drops lower-level points inside them.
    """

    step_deg: float
    pan_deg: FloatArray
    tilt_deg: FloatArray
    range_m: FloatArray
    points: FloatArray
    tilt_step_deg: float | None = None
    level: int = field(default=0, kw_only=True)
    roi_id: int = field(default=-1, kw_only=True)
    windows: tuple[ScanWindow, ...] = field(default=(), kw_only=True)

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Samples with a return."""
        return np.asarray(np.isfinite(self.points).all(axis=1), dtype=bool)

    def at_level(self, level: int, roi_id: int, windows: tuple[ScanWindow, ...]) -> ScanCloud:
        """The same samples as a part of the merged model: its level, region and windows."""
        return replace(self, level=level, roi_id=roi_id, windows=windows)
