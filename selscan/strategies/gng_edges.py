"""``gng_edges``: cells where the GNG map is stretched or bent, joined with range-image cues.

The map cues of :mod:`selscan.strategies.map_cues` (edges long against their angular
separation; optionally node curvature) flag cells; with ``range_cues`` on (the default), the
silhouettes, depth steps and creases of :mod:`selscan.strategies.range_cues` are added, since
a map trained on the coarse points has few nodes on surfaces seen at grazing incidence and
along silhouettes. The union is grown, split into regions and planned at cell granularity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from selscan.selection import MapModel, ScanCloud, Selection, SelectionRequest
from selscan.strategies.cell_regions import cell_selection
from selscan.strategies.map_cues import MapCueParams, map_cues
from selscan.strategies.range_cues import RangeCueParams, range_cues
from selscan.strategies.range_image import range_image


@dataclass(frozen=True)
class GngEdgesStrategy:
    """Map cues (``edge_ratio``, ``curvature``) joined with range cues (as ``range_edges``)."""

    edge_ratio: float = 3.0
    curvature: float = 0.0
    range_cues: bool = True
    jump_factor: float = 3.0
    crease_deg: float = 35.0
    noise_factor: float = 3.0
    silhouettes: bool = True
    range_noise_m: float = 0.0005
    grow_cells: int = 0
    min_cells: int = 1
    name: str = "gng_edges"

    def __post_init__(self) -> None:
        MapCueParams(self.edge_ratio, self.curvature)
        RangeCueParams(
            self.jump_factor,
            self.crease_deg,
            self.noise_factor,
            self.silhouettes,
            self.range_noise_m,
        )
        if self.grow_cells < 0 or self.min_cells < 1:
            raise ValueError("grow_cells must be >= 0 and min_cells >= 1")

    def select(self, scan: ScanCloud, model: MapModel, request: SelectionRequest) -> Selection:
        """Regions of map-cue cells, joined with range-cue cells when ``range_cues`` is on."""
        image = range_image(scan)
        mcues = map_cues(image, model, MapCueParams(self.edge_ratio, self.curvature))
        flagged = mcues.any
        info: dict[str, object] = {
            "long_edges": mcues.long_edges,
            "curved_nodes": mcues.curved_nodes,
            "map_cells": int((flagged & image.measured).sum()),
        }
        if self.range_cues:
            params = RangeCueParams(
                self.jump_factor,
                self.crease_deg,
                self.noise_factor,
                self.silhouettes,
                self.range_noise_m,
            )
            rcues = range_cues(image, params)
            info["cues"] = rcues.counts()
            info["crease_threshold_deg"] = rcues.crease_threshold_deg
            info["map_only_cells"] = int((flagged & ~rcues.any & image.measured).sum())
            flagged = np.asarray(flagged | rcues.any, dtype=bool)
        return cell_selection(
            scan,
            image,
            flagged,
            request,
            dict(info),
            grow_cells=self.grow_cells,
            min_cells=self.min_cells,
        )
