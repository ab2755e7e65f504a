"""Margins toward the cue: widen a flagged cell only on the sides where its feature can lie.

The planner widens every flagged cell by the request's margin on all four sides (half a coarse
step by default), so that a feature between the cell's ray and an unflagged neighbour's ray is
inside a window. Each edge cue says which neighbour that is:

- a **silhouette**: the outline lies between the hit and a measured miss: toward each miss;
- a **depth step**: both cells of the pair are flagged and their cells meet between the two
  rays: no widening;
- a **crease pair**: two adjacent cells that both crease along their common line direction (a
  step under the jump factor, a key edge) hold the step between their rays, and both are
  flagged: no widening between them. With ``peak_creases`` only the nearer is flagged, and it
  widens toward the other (the crease flagged on one side, its window reaching the far ray);
- a **lone crease**, neither neighbour along its direction creased along it: a bend at the cell,
  which may lie on either side of its ray: toward both neighbours along the direction.

Every edge cell is also widened all round by ``slack_steps`` fine steps (a feature its cue
places in the cell may cross the cell's border); cells flagged otherwise (curvature, grown
cells) keep the whole margin all round. The windows are drawn on the fine grid
(:class:`~selscan.strategies.band_plan.FineMask`) and cut into rectangles like bands.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from selscan.planning import Plan
from selscan.scan_cloud import ScanCloud
from selscan.strategies.band_plan import FineMask, cell_poses, mask_parts, mask_rois, plan_mask
from selscan.strategies.base import Selection, SelectionRequest
from selscan.strategies.cell_regions import kept_cells
from selscan.strategies.range_cues import miss_pairs
from selscan.strategies.range_image import DIRECTIONS, RangeImage, neighbour

BoolArray = npt.NDArray[np.bool_]
Offset = tuple[int, int]
#: The eight neighbour offsets (row, column): the line directions and their opposites.
OFFSETS: tuple[Offset, ...] = (*DIRECTIONS, *((-dr, -dc) for dr, dc in DIRECTIONS))
_ON_GRID = 1e-6  # fine steps: how far outside a box a position still counts as on its edge


def no_widening(shape: tuple[int, int]) -> dict[Offset, BoolArray]:
    """Per offset, no cell widened toward it."""
    return {o: np.zeros(shape, dtype=bool) for o in OFFSETS}


def crease_widening(
    creased: dict[Offset, BoolArray], kept: dict[Offset, BoolArray]
) -> dict[Offset, BoolArray]:
    """Per neighbour offset, the kept crease cells to widen toward that neighbour.

    ``creased`` holds, per line direction, every cell that creases along it; ``kept`` the ones
    flagged (the same, or with ``peak_creases`` the nearer of each pair). A kept cell widens
    toward a pair partner that was not kept, and toward both neighbours along a direction in
    which it has no partner (module docstring).
    """
    shape = next(iter(creased.values())).shape
    out = no_widening(shape)
    for (dr, dc), cells in creased.items():
        ahead, behind = (dr, dc), (-dr, -dc)
        paired = cells & (neighbour(cells, *ahead, False) | neighbour(cells, *behind, False))
        alone = kept[(dr, dc)] & ~paired
        dropped = cells & ~kept[(dr, dc)]
        for o in (ahead, behind):
            out[o] |= alone | (kept[(dr, dc)] & neighbour(dropped, *o, False))
    return out


def silhouette_widening(image: RangeImage) -> dict[Offset, BoolArray]:
    """Per neighbour offset, the hit cells whose neighbour there is a measured miss."""
    return {o: miss_pairs(image, *o) for o in OFFSETS}


def directed_selection(
    scan: ScanCloud,
    image: RangeImage,
    flagged: BoolArray,
    edge: BoolArray,
    widen: dict[Offset, BoolArray],
    request: SelectionRequest,
    info: dict[str, Any],
    *,
    grow_cells: int = 0,
    min_cells: int = 1,
    slack_steps: int = 1,
) -> Selection:
    """Regions and windows of ``flagged`` with margins toward the cues (module docstring).

    ``edge`` marks the cells of an edge cue (they take ``slack_steps`` fine steps all round and
    the request's margin toward the neighbours of ``widen``); the other flagged and grown cells
    take the margin all round. Regions are the 8-connected parts of the fine mask, largest first.
    """
    if slack_steps < 0:
        raise ValueError(f"slack_steps must be >= 0 fine steps, got {slack_steps}")
    cells = kept_cells(image, flagged, grow_cells=grow_cells, min_cells=min_cells)
    measured = image.measured
    info = {
        **info,
        "flagged_cells": int((flagged & measured).sum()),
        "measured_cells": int(measured.sum()),
    }
    if not cells.any():
        return Selection((), Plan((), ()), {**info, "regions": 0})
    pan, tilt = cell_poses(image)
    fine = FineMask(request, pan[measured], tilt[measured])
    # A box edge on a fine position (half a cell plus a margin of whole fine steps) counts
    # that position in: the poses' spacing and the fine step disagree in the tenth digit.
    f_pan = request.fine_step_deg
    f_tilt = request.fine_tilt_step_deg or f_pan
    half_p = image.pan_step_deg / 2 + _ON_GRID * f_pan
    half_t = image.tilt_step_deg / 2 + _ON_GRID * f_tilt
    m = request.margin_deg
    slack_p, slack_t = slack_steps * f_pan, slack_steps * f_tilt
    directed = cells & edge & flagged
    for sel, (gp, gt) in ((directed, (slack_p, slack_t)), (cells & ~directed, (m, m))):
        p, t = pan[sel], tilt[sel]
        fine.add_boxes(p - half_p - gp, p + half_p + gp, t - half_t - gt, t + half_t + gt)
    for (dr, dc), toward in widen.items():
        sel = directed & toward
        if not sel.any():
            continue
        p, t = pan[sel], tilt[sel]
        fine.add_boxes(
            p - half_p - (m if dc < 0 else 0.0),
            p + half_p + (m if dc > 0 else 0.0),
            t - half_t - (m if dr < 0 else 0.0),
            t + half_t + (m if dr > 0 else 0.0),
        )
    labels, count = mask_parts(fine.clip_to(request))
    rois = mask_rois(image, fine, labels, count, request.first_roi_id)
    plan = plan_mask(fine, labels, [(r.roi_id, int(r.info["part"])) for r in rois], request)
    return Selection(rois, plan, {**info, "regions": len(rois)})
