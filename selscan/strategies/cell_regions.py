"""From flagged cells to regions of interest: grow, split into connected regions, plan.

A rule flags cells of the scan's grid; each 8-connected group of flagged cells (after growing
them by ``grow_cells`` cells, so that a feature between two rays is inside) is one region. Its
value, which orders planning under a budget, is the number of flagged cells it holds: the
regions richest in cues are rescanned first. The windows are planned at cell granularity and
merged into runs by :mod:`selscan.planning`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import SelectedRoi, Selection, SelectionRequest, plan_selected
from selscan.strategies.range_image import RangeImage

BoolArray = npt.NDArray[np.bool_]
_EIGHT = np.ones((3, 3), dtype=bool)


def grow(cells: BoolArray, by: int) -> BoolArray:
    """``cells`` dilated by ``by`` cells in the eight directions (``by = 0``: unchanged)."""
    if by < 0:
        raise ValueError(f"grow_cells must be >= 0, got {by}")
    if by == 0 or not cells.any():
        return cells.copy()
    return np.asarray(ndimage.binary_dilation(cells, _EIGHT, iterations=by), dtype=bool)


def kept_cells(
    image: RangeImage, flagged: BoolArray, *, grow_cells: int = 0, min_cells: int = 1
) -> BoolArray:
    """The measured cells of the regions :func:`regions_of_cells` keeps: the flagged cells
    grown by ``grow_cells``, in 8-connected groups of at least ``min_cells`` cells."""
    if min_cells < 1:
        raise ValueError(f"min_cells must be at least 1, got {min_cells}")
    area = grow(flagged & image.measured, grow_cells) & image.measured
    labels, count = ndimage.label(area, structure=_EIGHT)
    if count == 0:
        return area
    sizes = np.bincount(labels.ravel(), minlength=count + 1)
    sizes[0] = 0
    return np.asarray(sizes[labels] >= min_cells, dtype=bool)


def regions_of_cells(
    image: RangeImage,
    flagged: BoolArray,
    request: SelectionRequest,
    *,
    grow_cells: int = 0,
    min_cells: int = 1,
) -> tuple[SelectedRoi, ...]:
    """The connected regions of the flagged cells, largest value first.

    Only measured cells count: a region is made of the scan's own samples, so its windows
    cover the grid the scan was taken on.
    """
    if min_cells < 1:
        raise ValueError(f"min_cells must be at least 1, got {min_cells}")
    measured = image.measured
    core = flagged & measured
    area = grow(core, grow_cells) & measured
    labels, count = ndimage.label(area, structure=_EIGHT)
    if count == 0:
        return ()
    index = np.arange(1, count + 1)
    values = np.asarray(ndimage.sum_labels(core, labels, index), dtype=np.float64)
    sizes = np.asarray(ndimage.sum_labels(area, labels, index), dtype=np.int64)
    order = sorted(range(count), key=lambda i: (-values[i], i))
    rois: list[SelectedRoi] = []
    for i in order:
        if sizes[i] < min_cells:
            continue
        ids = image.samples_of(labels == i + 1)
        rois.append(
            SelectedRoi(
                roi_id=request.first_roi_id + len(rois),
                value=float(values[i]),
                sample_ids=ids,
                info={"flagged_cells": int(values[i]), "cells": int(sizes[i])},
            )
        )
    return tuple(rois)


def cell_selection(
    scan: ScanCloud,
    image: RangeImage,
    flagged: BoolArray,
    request: SelectionRequest,
    info: dict[str, Any],
    *,
    grow_cells: int = 0,
    min_cells: int = 1,
) -> Selection:
    """Regions of the flagged cells and their planned windows, as a :class:`Selection`."""
    rois = regions_of_cells(image, flagged, request, grow_cells=grow_cells, min_cells=min_cells)
    total = int(image.measured.sum())
    info = {
        **info,
        "flagged_cells": int((flagged & image.measured).sum()),
        "measured_cells": total,
        "regions": len(rois),
    }
    return Selection(rois, plan_selected(scan, rois, request), info)
