"""``refine_bands``: ``refine_curvature``'s cues, rescanned as sub-cell bands where they allow.

A silhouette or a depth step lies between two adjacent coarse samples (a pair of 8-neighbours:
a return next to a measured miss, or two returns farther apart than ``jump_factor`` ray
spacings). Instead of both cells plus a margin, the fine scan covers the box between the two
samples, widened by ``band_along`` fine steps along the edge and ``band_across`` fine steps
across it (a diagonal pair by ``band_along`` on both axes: its box already spans a cell each
way). Consecutive pairs along an edge overlap, so the bands of one edge join. Creases and
curvature cells cannot be placed between two samples (a crease is seen as a bend *at* a
sample): they keep their cell, widened by ``cell_fine_steps`` fine steps, and so do the thin
cells of :mod:`selscan.strategies.thin_parts` (``thin_parts``) and the hidden parts' cells of
:mod:`selscan.strategies.hidden_parts` (``hidden_parts``).

The prototype's w2p3c2 (2 along, 3 across, cells + 2) is the default: margins of 0 or 1 fine
step lost 3.5-26 points of feature completeness there (``notes/selection.md``). The windows
are planned on the fine grid directly (:mod:`selscan.strategies.band_plan`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud
from selscan.strategies.band_plan import FineMask, cell_poses, mask_parts, mask_rois, plan_mask
from selscan.strategies.base import MapModel, Selection, SelectionRequest
from selscan.strategies.cell_regions import grow
from selscan.strategies.curvature import RefineCurvatureStrategy
from selscan.strategies.curvature_cues import curvature_cells
from selscan.strategies.range_cues import jump_pairs, miss_pairs, range_cues
from selscan.strategies.range_image import DIRECTIONS, RangeImage, neighbour, range_image
from selscan.strategies.scaled_creases import scaled_crease_cells

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class RefineBandsStrategy(RefineCurvatureStrategy):
    """``refine_curvature``'s options, plus ``band_along``, ``band_across`` and
    ``cell_fine_steps`` (fine steps; see the module docstring) and ``curvature`` (add the
    isolated curvature cells; off: ``refine_edges``' cues only). The request's margin is not
    used: the widening is in fine steps."""

    band_along: int = 2
    band_across: int = 3
    cell_fine_steps: int = 2
    curvature: bool = True
    row_bands: bool = False
    name: str = "refine_bands"

    def __post_init__(self) -> None:
        super().__post_init__()
        if min(self.band_along, self.band_across, self.cell_fine_steps) < 0:
            raise ValueError("band_along, band_across and cell_fine_steps must be >= 0")
        if self.row_bands:
            raise ValueError(
                "refine_bands cuts its own bands between the coarse grid's samples; row_bands "
                "is an option of refine_edges, refine_curvature, gng_curvature"
            )
        if self.directed_margin:
            raise ValueError(
                "refine_bands widens its bands in fine steps and has no margin to direct; "
                "directed_margin is an option of refine_edges, refine_curvature, gng_curvature"
            )

    def select(self, scan: ScanCloud, model: MapModel, request: SelectionRequest) -> Selection:
        """Bands of the pairs, cells of the creases and curvature (``model`` is not used)."""
        image = range_image(scan)
        params = self.cue_params()
        cues = range_cues(image, params)
        creases, _ = scaled_crease_cells(image, params, self.max_scale, peak_only=self.peak_creases)
        edges = np.asarray(cues.silhouette | cues.depth_step | creases, dtype=bool)
        cells = creases.copy()
        thin, hidden = self.shot_cells(image, request.row_shots, request.probe_shots)
        thin = thin & ~edges  # new arrays: shot_cells may hand back one zeros array for both
        hidden = hidden & ~edges & ~thin
        cells |= thin | hidden
        edges |= thin | hidden
        isolated = np.zeros_like(cells)
        if self.curvature:
            isolated = curvature_cells(image, self.curvature_params()) & ~grow(
                edges, self.isolation_cells
            )
            cells |= isolated
        pan, tilt = cell_poses(image)
        fine = FineMask(request, pan[image.measured], tilt[image.measured])
        n_pairs = self._add_pairs(fine, image, pan, tilt, request)
        self._add_cells(fine, image, cells & image.measured, pan, tilt, request)
        mask = fine.clip_to(request)
        labels, count = mask_parts(mask)
        rois = mask_rois(image, fine, labels, count, request.first_roi_id)
        plan = plan_mask(fine, labels, [(r.roi_id, int(r.info["part"])) for r in rois], request)
        counts = cues.counts()
        counts["crease"] = int(creases.sum())
        counts["curvature"] = int(isolated.sum())
        counts["thin"] = int(thin.sum())
        counts["hidden"] = int(hidden.sum())
        info = {
            "cues": counts,
            "band_pairs": n_pairs,
            "flagged_cells": int((edges | cells).sum()),
            "measured_cells": int(image.measured.sum()),
            "regions": len(rois),
        }
        return Selection(rois, plan, info)

    def _add_pairs(
        self,
        fine: FineMask,
        image: RangeImage,
        pan: FloatArray,
        tilt: FloatArray,
        request: SelectionRequest,
    ) -> int:
        """Mark the band of every silhouette and depth-step pair; returns the pair count."""
        jumps = jump_pairs(image, self.jump_factor)
        f_pan = request.fine_step_deg
        f_tilt = request.fine_tilt_step_deg or f_pan
        total = 0
        for dr, dc in [*DIRECTIONS, *((-dr, -dc) for dr, dc in DIRECTIONS)]:
            pairs = jumps[(dr, dc)] & image.hit & neighbour(image.hit, dr, dc, False)
            if self.silhouettes:
                pairs |= miss_pairs(image, dr, dc)
            if not pairs.any():
                continue
            total += int(pairs.sum())
            a_pan, a_tilt = pan[pairs], tilt[pairs]
            b_pan = neighbour(pan, dr, dc, np.nan)[pairs]
            b_tilt = neighbour(tilt, dr, dc, np.nan)[pairs]
            grow_pan = (self.band_across if dr == 0 else self.band_along) * f_pan
            grow_tilt = (self.band_across if dc == 0 else self.band_along) * f_tilt
            fine.add_boxes(
                np.fmin(a_pan, b_pan) - grow_pan,
                np.fmax(a_pan, b_pan) + grow_pan,
                np.fmin(a_tilt, b_tilt) - grow_tilt,
                np.fmax(a_tilt, b_tilt) + grow_tilt,
            )
        return total

    def _add_cells(
        self,
        fine: FineMask,
        image: RangeImage,
        cells: BoolArray,
        pan: FloatArray,
        tilt: FloatArray,
        request: SelectionRequest,
    ) -> None:
        """Mark every flagged cell, widened by ``cell_fine_steps`` fine steps."""
        f_pan = request.fine_step_deg
        f_tilt = request.fine_tilt_step_deg or f_pan
        half_p = image.pan_step_deg / 2 + self.cell_fine_steps * f_pan
        half_t = image.tilt_step_deg / 2 + self.cell_fine_steps * f_tilt
        fine.add_boxes(
            pan[cells] - half_p, pan[cells] + half_p, tilt[cells] - half_t, tilt[cells] + half_t
        )
