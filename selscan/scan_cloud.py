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

    def every_nth_column(self, n: int, pan_origin_deg: float) -> ScanCloud:
        """The samples on every ``n``-th pan step from ``pan_origin_deg``, as a raster at ``n``
        times the pan step would have shot them (same order, same tilt step).

        A continuous coarse row shot at the fine pan step costs what one at the coarse step
        does; the strategies still read the coarse grid they were designed for.

        Raises
        ------
        ValueError
            If ``n`` is below 1, or a sample lies between the scan's pan steps.
        """
        if n < 1:
            raise ValueError(f"every {n}th column: n must be at least 1")
        index = (self.pan_deg - pan_origin_deg) / self.step_deg
        whole = np.rint(index)
        if self.pan_deg.size and np.abs(index - whole).max() > 1e-6:
            raise ValueError("a sample lies between the scan's pan steps")
        keep = whole.astype(np.int64) % n == 0
        tilt_step = self.step_deg if self.tilt_step_deg is None else self.tilt_step_deg
        return replace(self.subset(keep), step_deg=self.step_deg * n, tilt_step_deg=tilt_step)

    def subset(self, keep: npt.NDArray[np.bool_] | npt.NDArray[np.int64]) -> ScanCloud:
        """The samples ``keep`` selects (a mask, or indices in the order wanted)."""
        return replace(
            self,
            pan_deg=self.pan_deg[keep],
            tilt_deg=self.tilt_deg[keep],
            range_m=self.range_m[keep],
            points=self.points[keep],
        )

    def in_raster_order(self) -> ScanCloud:
        """The same samples in the order one raster of their poses shoots them: by tilt, then
        pan (a driver hands each row over in pan order, whichever way it ran).

        A coarse stage in two passes (:mod:`selscan.coarse_fill`) is then the one-pass cloud
        less its unshot poses, so a map trained on its returns sees them in the same order.
        """
        return self.subset(np.lexsort((self.pan_deg, self.tilt_deg)))

    def at_level(self, level: int, roi_id: int, windows: tuple[ScanWindow, ...]) -> ScanCloud:
        """The same samples as a part of the merged model: its level, region and windows."""
        return replace(self, level=level, roi_id=roi_id, windows=windows)
