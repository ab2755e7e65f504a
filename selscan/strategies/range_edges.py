"""``range_edges``: rescan the cells where the coarse range image is discontinuous.

No map is consulted: the cells flagged by :func:`selscan.strategies.range_cues.range_cues`
(silhouettes, depth steps, creases), grown by ``grow_cells``, split into 8-connected regions,
planned at cell granularity (see :mod:`selscan.strategies.cell_regions`).
"""

from __future__ import annotations

from dataclasses import dataclass

from selscan.selection import MapModel, ScanCloud, Selection, SelectionRequest
from selscan.strategies.cell_regions import cell_selection
from selscan.strategies.range_cues import RangeCueParams, range_cues
from selscan.strategies.range_image import range_image


@dataclass(frozen=True)
class RangeEdgesStrategy:
    """Range-image discontinuities at coarse-cell granularity (options as :class:`RangeCueParams`,
    plus ``grow_cells`` and ``min_cells``)."""

    jump_factor: float = 3.0
    crease_deg: float = 35.0
    noise_factor: float = 3.0
    silhouettes: bool = True
    range_noise_m: float = 0.0005
    grow_cells: int = 0
    min_cells: int = 1
    name: str = "range_edges"

    def __post_init__(self) -> None:
        self.cue_params()  # validate early, with the cue's own message
        if self.grow_cells < 0 or self.min_cells < 1:
            raise ValueError("grow_cells must be >= 0 and min_cells >= 1")

    def cue_params(self) -> RangeCueParams:
        """The cue thresholds of this strategy."""
        return RangeCueParams(
            self.jump_factor,
            self.crease_deg,
            self.noise_factor,
            self.silhouettes,
            self.range_noise_m,
        )

    def select(self, scan: ScanCloud, model: MapModel, request: SelectionRequest) -> Selection:
        """Regions of discontinuous cells (``model`` is not used)."""
        image = range_image(scan)
        cues = range_cues(image, self.cue_params())
        info = {"cues": cues.counts(), "crease_threshold_deg": cues.crease_threshold_deg}
        return cell_selection(
            scan,
            image,
            cues.any,
            request,
            info,
            grow_cells=self.grow_cells,
            min_cells=self.min_cells,
        )
