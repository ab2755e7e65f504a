"""``refine_edges``: range-image discontinuities that hold at every level of a multi-level scan.

The cues of ``range_edges`` (silhouettes, depth steps, creases), with the crease cue measured
over a baseline the range noise cannot bend (:mod:`selscan.strategies.scaled_creases`). On the
coarse scan the two rules flag the same cells; on a fine level's cloud ``range_edges`` finds no
crease (its noise threshold passes 90 deg at 2 mm ray spacing), ``refine_edges`` does. That is
what a two-level plan needs: the first level rescans the coarse rule's cells at an intermediate
step, the second rescans at the fine step only the cells of the first level where the detail is,
so the fine step is spent on a band around each feature rather than on whole coarse cells.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import MapModel, Selection, SelectionRequest
from selscan.strategies.cell_regions import grow
from selscan.strategies.directed_margins import (
    Offset,
    crease_widening,
    directed_selection,
    silhouette_widening,
)
from selscan.strategies.hidden_parts import hidden_cells
from selscan.strategies.range_cue_options import RangeCueOptions
from selscan.strategies.range_cues import range_cues
from selscan.strategies.range_image import RangeImage, range_image
from selscan.strategies.row_bands import RowBands, banded_selection
from selscan.strategies.scaled_creases import crease_directions, scaled_crease_cells
from selscan.strategies.thin_parts import thin_cells


@dataclass(frozen=True)
class RefineEdgesStrategy(RangeCueOptions):
    """``range_edges`` with noise-safe crease baselines (options as :class:`RangeCueOptions`,
    plus ``max_scale``: the longest crease baseline, in cells; ``peak_creases``: flag a
    crease in one cell, the nearer, not in both cells beside a step; ``directed_margin``: widen
    an edge cell by the margin only toward the neighbours its cue points at, and by
    ``slack_steps`` fine steps all round, see :mod:`selscan.strategies.directed_margins`;
    ``thin_parts``: where the request brings the coarse rows shot at the fine pan step, also
    flag the cells of runs of row returns that hold no grid shot, see
    :mod:`selscan.strategies.thin_parts`; ``hidden_parts``: where the request brings the coarse
    stage's probe columns, also flag the gaps where they found a part between two rows, see
    :mod:`selscan.strategies.hidden_parts`; ``row_bands``: where the request brings the coarse
    rows shot at the fine pan step, rescan a silhouette's or a depth step's cells only in the
    bands round the pairs of shots the edge lies between, see
    :mod:`selscan.strategies.row_bands`)."""

    max_scale: int = 4
    peak_creases: bool = False
    directed_margin: bool = False
    slack_steps: int = 1
    thin_parts: bool = True
    hidden_parts: bool = True
    row_bands: bool = True
    name: str = "refine_edges"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.max_scale < 1:
            raise ValueError(f"max_scale must be at least 1 cell, got {self.max_scale}")
        if self.slack_steps < 0:
            raise ValueError(f"slack_steps must be >= 0 fine steps, got {self.slack_steps}")

    def select(self, scan: ScanCloud, model: MapModel, request: SelectionRequest) -> Selection:
        """Regions of discontinuous cells at any level (``model`` is not used)."""
        image = range_image(scan)
        cues = self.cue_cells(image, request.row_shots, request.probe_shots)
        banded = self.bandable(cues, request)
        return self.plan_cells(scan, image, cues.flagged, request, cues.info, banded=banded)

    def bandable(self, cues: EdgeCues, request: SelectionRequest) -> npt.NDArray[np.bool_] | None:
        """The cells :meth:`plan_cells` may rescan in row bands: ``cues.banded`` where
        ``row_bands`` is on and the request brings the rows, else None."""
        return cues.banded if self.row_bands and request.row_shots is not None else None

    def edge_cells(
        self,
        image: RangeImage,
        row_shots: ScanCloud | None = None,
        probe_shots: ScanCloud | None = None,
    ) -> tuple[npt.NDArray[np.bool_], dict[str, Any]]:
        """The cells of this rule's cues, and the per-cue counts for the session log.

        ``row_shots``: the coarse rows as shot, when finer along pan than ``image`` (the
        request's ``row_shots``); with ``thin_parts`` the thin runs among them flag cells too.
        ``probe_shots``: the coarse stage's probe columns (the request's); with
        ``hidden_parts`` the parts they found between rows flag cells too.
        """
        cues = self.cue_cells(image, row_shots, probe_shots)
        return cues.flagged, cues.info

    def cue_cells(
        self,
        image: RangeImage,
        row_shots: ScanCloud | None = None,
        probe_shots: ScanCloud | None = None,
    ) -> EdgeCues:
        """The cells of this rule's cues (:meth:`edge_cells`), and which of them only a
        silhouette or a depth step flagged (what ``row_bands`` may band)."""
        params = self.cue_params()
        cues = range_cues(image, params)
        creases, scale = scaled_crease_cells(
            image, params, self.max_scale, peak_only=self.peak_creases
        )
        edges = np.asarray(cues.silhouette | cues.depth_step, dtype=bool)
        flagged = edges | creases
        counts = cues.counts()
        counts["crease"] = int(creases.sum())
        thin, hidden = self.shot_cells(image, row_shots, probe_shots)
        counts["thin"] = int((thin & ~flagged).sum())
        flagged = flagged | thin
        counts["hidden"] = int((hidden & ~flagged).sum())
        flagged = flagged | hidden
        banded = edges & ~(creases | thin | hidden)
        info = {"cues": counts, "crease_baseline_cells": scale}
        return EdgeCues(np.asarray(flagged, dtype=bool), np.asarray(banded, dtype=bool), info)

    def shot_cells(
        self, image: RangeImage, row_shots: ScanCloud | None, probe_shots: ScanCloud | None
    ) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """The cells of the cues that read shots off the grid: the thin runs of the coarse rows
        (``thin_parts``) and the probe columns' hidden parts (``hidden_parts``), each empty
        where its option is off or the request brings no such shots."""
        none = np.zeros(image.shape, dtype=bool)
        thin = none
        if self.thin_parts and row_shots is not None:
            thin = thin_cells(image, row_shots, self.jump_factor)
        hidden = none
        if self.hidden_parts and probe_shots is not None:
            hidden = hidden_cells(image, probe_shots)
        return thin, hidden

    def edge_widening(
        self, image: RangeImage
    ) -> tuple[npt.NDArray[np.bool_], dict[Offset, npt.NDArray[np.bool_]]]:
        """The edge cells of :meth:`edge_cells` and, per neighbour offset, the ones a directed
        margin widens toward it (:mod:`selscan.strategies.directed_margins`)."""
        params = self.cue_params()
        cues = range_cues(image, params)
        creased, _ = crease_directions(image, params, self.max_scale)
        kept = creased
        if self.peak_creases:
            kept, _ = crease_directions(image, params, self.max_scale, peak_only=True)
        widen = crease_widening(creased, kept)
        edge = cues.silhouette | cues.depth_step
        for cells in kept.values():
            edge = edge | cells
        for offset, toward_miss in silhouette_widening(image).items():
            widen[offset] |= toward_miss & cues.silhouette
        return np.asarray(edge, dtype=bool), widen

    def plan_cells(
        self,
        scan: ScanCloud,
        image: RangeImage,
        flagged: npt.NDArray[np.bool_],
        request: SelectionRequest,
        info: dict[str, Any],
        *,
        banded: npt.NDArray[np.bool_] | None = None,
    ) -> Selection:
        """Plan ``flagged`` with the margin all round, or with ``directed_margin`` toward the
        cues (cells of other cues, e.g. curvature, keep the margin all round); with
        ``banded`` (cells only a silhouette or a depth step flagged), rescan those only in the
        rows' bands (:func:`selscan.strategies.row_bands.banded_selection`)."""
        if not self.directed_margin:
            selection = super().plan_cells(scan, image, flagged, request, info)
        else:
            edge, widen = self.edge_widening(image)
            selection = directed_selection(
                scan,
                image,
                flagged,
                edge,
                widen,
                request,
                info,
                grow_cells=self.grow_cells,
                min_cells=self.min_cells,
                slack_steps=self.slack_steps,
            )
        if banded is None:
            return selection
        whole = grow(flagged & image.measured, self.grow_cells) & image.measured & ~banded
        rule = RowBands(self.cue_params())
        reach = request.margin_deg
        if self.directed_margin:  # its slack reaches every edge cell's every side
            fine = max(request.fine_step_deg, request.fine_tilt_step_deg or 0.0)
            reach = max(reach, self.slack_steps * fine)
        return banded_selection(
            selection, image, whole, banded & image.measured, request, rule, reach_deg=reach
        )


@dataclass(frozen=True)
class EdgeCues:
    """The cells a rule's cues flag, those only a silhouette or a depth step flagged, and the
    per-cue counts for the session log."""

    flagged: npt.NDArray[np.bool_]
    banded: npt.NDArray[np.bool_]
    info: dict[str, Any]
