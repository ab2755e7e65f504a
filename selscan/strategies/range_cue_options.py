"""The options every range-cue rule shares, and the one way such a rule plans its cells.

``range_edges``, ``refine_edges`` and ``gng_edges`` all take the thresholds of
:class:`~selscan.strategies.range_cues.RangeCueParams` plus two region-shaping options; they
inherit them from :class:`RangeCueOptions` so that a default or a check changes in one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import Selection, SelectionRequest
from selscan.strategies.cell_regions import cell_selection
from selscan.strategies.range_cues import RangeCueParams
from selscan.strategies.range_image import RangeImage


@dataclass(frozen=True)
class RangeCueOptions:
    """Range-cue thresholds (as :class:`RangeCueParams`) plus ``grow_cells`` (cells added
    around every flagged cell) and ``min_cells`` (smallest region kept, in cells)."""

    jump_factor: float = 3.0
    crease_deg: float = 35.0
    noise_factor: float = 3.0
    silhouettes: bool = True
    range_noise_m: float = 0.0005
    grow_cells: int = 0
    min_cells: int = 1

    def __post_init__(self) -> None:
        self.cue_params()  # validate early, with the cue's own message
        if self.grow_cells < 0 or self.min_cells < 1:
            raise ValueError("grow_cells must be >= 0 and min_cells >= 1")

    def cue_params(self) -> RangeCueParams:
        """The cue thresholds of this rule."""
        return RangeCueParams(
            self.jump_factor,
            self.crease_deg,
            self.noise_factor,
            self.silhouettes,
            self.range_noise_m,
        )

    def plan_cells(
        self,
        scan: ScanCloud,
        image: RangeImage,
        flagged: npt.NDArray[np.bool_],
        request: SelectionRequest,
        info: dict[str, Any],
    ) -> Selection:
        """Grow, split and plan the flagged cells with this rule's region options."""
        return cell_selection(
            scan,
            image,
            flagged,
            request,
            info,
            grow_cells=self.grow_cells,
            min_cells=self.min_cells,
        )
