"""``range_edges``: rescan the cells where the coarse range image is discontinuous.

No map is consulted: the cells flagged by :func:`selscan.strategies.range_cues.range_cues`
(silhouettes, depth steps, creases), grown by ``grow_cells``, split into 8-connected regions,
planned at cell granularity (see :mod:`selscan.strategies.cell_regions`).
"""

from __future__ import annotations

from dataclasses import dataclass

from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import MapModel, Selection, SelectionRequest
from selscan.strategies.range_cue_options import RangeCueOptions
from selscan.strategies.range_cues import range_cues
from selscan.strategies.range_image import range_image


@dataclass(frozen=True)
class RangeEdgesStrategy(RangeCueOptions):
    """Range-image discontinuities at coarse-cell granularity (options as
    :class:`RangeCueOptions`)."""

    name: str = "range_edges"

    def select(self, scan: ScanCloud, model: MapModel, request: SelectionRequest) -> Selection:
        """Regions of discontinuous cells (``model`` is not used)."""
        image = range_image(scan)
        cues = range_cues(image, self.cue_params())
        info = {"cues": cues.counts(), "crease_threshold_deg": cues.crease_threshold_deg}
        return self.plan_cells(scan, image, cues.any, request, info)
