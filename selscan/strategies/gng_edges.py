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

from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import MapModel, Selection, SelectionRequest
from selscan.strategies.map_cues import MapCueParams, map_cues
from selscan.strategies.range_cue_options import RangeCueOptions
from selscan.strategies.range_cues import range_cues
from selscan.strategies.range_image import range_image


@dataclass(frozen=True)
class GngEdgesStrategy(RangeCueOptions):
    """Map cues (``edge_ratio``, ``curvature``) joined with range cues (options as
    :class:`RangeCueOptions`, used when ``range_cues`` is on)."""

    edge_ratio: float = 3.0
    curvature: float = 0.0
    range_cues: bool = True
    name: str = "gng_edges"

    def __post_init__(self) -> None:
        super().__post_init__()
        MapCueParams(self.edge_ratio, self.curvature)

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
            rcues = range_cues(image, self.cue_params())
            info["cues"] = rcues.counts()
            info["crease_threshold_deg"] = rcues.crease_threshold_deg
            info["map_only_cells"] = int((flagged & ~rcues.any & image.measured).sum())
            flagged = np.asarray(flagged | rcues.any, dtype=bool)
        return self.plan_cells(scan, image, flagged, request, dict(info))
