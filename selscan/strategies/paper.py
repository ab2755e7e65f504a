"""The paper's ROI rule: Cretu, Petriu and Payeur (2008), section III.B.

Through :func:`selscan.roi.detect_regions`: edges longer than ``factor`` x the mean edge length
are dropped, nodes left without an edge are dropped, each connected component of at least
``min_nodes`` nodes is a region. The region's points are the cloud points whose nearest node is
in it. A region's value, which orders planning, is its node count (density of the map there).
"""

from __future__ import annotations

from dataclasses import dataclass

from selscan.roi import detect_regions
from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import (
    MapModel,
    SelectedRoi,
    Selection,
    SelectionRequest,
    plan_selected,
)


@dataclass(frozen=True)
class PaperStrategy:
    """The paper's section III.B rule (see the module docstring)."""

    factor: float = 1.0
    min_nodes: int = 3
    name: str = "paper"

    def select(self, scan: ScanCloud, model: MapModel, request: SelectionRequest) -> Selection:
        """Regions of short map edges, planned at cell granularity."""
        trained = model.trained_on
        detection = detect_regions(
            model.neural_map,
            scan.points[trained],
            factor=self.factor,
            min_nodes=self.min_nodes,
            normalization=model.normalization,
        )
        rois = tuple(
            SelectedRoi(
                roi_id=request.first_roi_id + region.id,
                value=float(region.node_ids.size),
                sample_ids=trained[region.point_ids],
                info=region.to_dict(),
            )
            for region in detection.regions
        )
        info = {
            "mean_edge_length": detection.mean_edge_length,
            "threshold": detection.threshold,
            "small_regions": detection.small_regions,
        }
        return Selection(rois, plan_selected(scan, rois, request), info)
