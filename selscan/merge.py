"""The merged multi-resolution model: the coarse cloud augmented by the fine clouds.

Every point keeps where it came from: its ``level`` (0 coarse, 1 the first fine rescan, ...),
its ``roi_id`` (-1 for coarse points) and the ``step_deg`` of the raster that measured it.

Rule for points inside a rescanned window (``rule="replace"``, the default): a point of level L
whose pan/tilt pose lies inside a window of any higher level is dropped, because the denser
rescan measured the same surface again. With fine steps that divide the coarse step the coarse
poses coincide with fine poses, so keeping both would put two samples (with independent noise) on
one ray and bias the point density that evaluation reads. ``rule="keep"`` keeps every point.
"No return" samples (NaN range) are never part of the model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud
from selscan.windows import ScanWindow

FloatArray = npt.NDArray[np.float64]
MergeRule = Literal["replace", "keep"]


@dataclass(frozen=True)
class MergedModel:
    """The merged cloud; all arrays have one row per point."""

    points: FloatArray
    level: npt.NDArray[np.int32]
    roi_id: npt.NDArray[np.int32]
    step_deg: FloatArray
    pan_deg: FloatArray
    tilt_deg: FloatArray

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def counts_by_level(self) -> dict[int, int]:
        """Number of points of each level."""
        levels, counts = np.unique(self.level, return_counts=True)
        return {int(lv): int(c) for lv, c in zip(levels, counts, strict=True)}


def inside_windows(
    pan_deg: FloatArray, tilt_deg: FloatArray, windows: Sequence[ScanWindow]
) -> npt.NDArray[np.bool_]:
    """Whether each pose lies in the area a window covers (its extent plus half a step)."""
    inside = np.zeros(np.shape(pan_deg), dtype=bool)
    for w in windows:
        p_hi = w.pan_min_deg + (w.n_cols - 1) * w.pan_step_deg
        t_hi = w.tilt_min_deg + (w.n_rows - 1) * w.tilt_step_deg
        hp, ht = 0.5 * w.pan_step_deg, 0.5 * w.tilt_step_deg
        inside |= (
            (pan_deg >= w.pan_min_deg - hp)
            & (pan_deg < p_hi + hp)
            & (tilt_deg >= w.tilt_min_deg - ht)
            & (tilt_deg < t_hi + ht)
        )
    return inside


def merge_clouds(parts: Sequence[ScanCloud], rule: MergeRule = "replace") -> MergedModel:
    """Merge stage clouds into one model, in the order given (stable), applying ``rule``.

    Each part's ``level``, ``roi_id`` and ``windows`` say where it stands (see
    :meth:`ScanCloud.at_level`); a point keeps its part's ``step_deg``.

    Raises
    ------
    ValueError
        On an unknown rule or arrays of mismatched lengths.
    """
    if rule not in ("replace", "keep"):
        raise ValueError(f"unknown merge rule {rule!r}: use 'replace' or 'keep'")
    chunks: list[tuple[FloatArray, int, int, float, FloatArray, FloatArray]] = []
    for part in parts:
        pts = np.asarray(part.points, dtype=np.float64).reshape(-1, 3)
        pan = np.asarray(part.pan_deg, dtype=np.float64).ravel()
        tilt = np.asarray(part.tilt_deg, dtype=np.float64).ravel()
        if not (pts.shape[0] == pan.shape[0] == tilt.shape[0]):
            raise ValueError(
                f"level {part.level} ROI {part.roi_id}: points, pan and tilt differ in length"
            )
        keep = np.isfinite(pts).all(axis=1)
        if rule == "replace":
            higher = [w for q in parts if q.level > part.level for w in q.windows]
            keep &= ~inside_windows(pan, tilt, higher)
        chunks.append((pts[keep], part.level, part.roi_id, part.step_deg, pan[keep], tilt[keep]))
    n = [c[0].shape[0] for c in chunks]
    if not chunks:
        z = np.zeros(0)
        return MergedModel(np.zeros((0, 3)), z.astype(np.int32), z.astype(np.int32), z, z, z)
    return MergedModel(
        points=np.concatenate([c[0] for c in chunks]),
        level=np.repeat(np.array([c[1] for c in chunks], dtype=np.int32), n),
        roi_id=np.repeat(np.array([c[2] for c in chunks], dtype=np.int32), n),
        step_deg=np.repeat(np.array([c[3] for c in chunks], dtype=np.float64), n),
        pan_deg=np.concatenate([c[4] for c in chunks]),
        tilt_deg=np.concatenate([c[5] for c in chunks]),
    )
