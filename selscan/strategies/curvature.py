"""``refine_curvature``: ``refine_edges`` plus a curvature cue for gentle features, isolated.

The cells of ``refine_edges`` (silhouettes, depth steps, noise-safe creases), plus the cells of
:func:`~selscan.strategies.curvature_cues.curvature_cells` that lie farther than
``isolation_cells`` (2) from every one of those cues. On a feature-dense object the curvature
cue fires almost everywhere, next to the steps and creases that already flag the cells; on
gentle relief it is the only cue, away from any edge. The isolation rule keeps the second and
drops the first, so the cue adds the bumps that no edge cue sees without spending more on an
object whose edges already cover it. The neighbourhood (5 x 5) and the isolation distance
(2 cells) are the same reach, so a patch that straddles a flagged step is never counted twice.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import Selection, SelectionRequest
from selscan.strategies.cell_regions import grow
from selscan.strategies.curvature_cues import CurvatureParams, curvature_cells
from selscan.strategies.range_image import RangeImage
from selscan.strategies.refine_edges import RefineEdgesStrategy


@dataclass(frozen=True)
class RefineCurvatureStrategy(RefineEdgesStrategy):
    """``refine_edges`` (its options) plus isolated curvature cells.

    Extra options: ``min_variation`` (scale-free floor of the surface variation),
    ``curvature_noise_factor`` (``l0`` over the range noise variance), ``curvature_radius``
    (neighbourhood half-width, cells), ``curvature_min_points``, ``max_growth`` (the locality
    test; ``inf`` turns it off) and ``isolation_cells`` (a curvature cell is kept only this far
    from every edge cue). ``range_noise_m`` is shared
    with the crease cue.
    """

    min_variation: float = 0.0005
    curvature_noise_factor: float = 4.0
    curvature_radius: int = 2
    curvature_min_points: int = 20
    max_growth: float = 2.0
    isolation_cells: int = 2
    name: str = "refine_curvature"

    def __post_init__(self) -> None:
        super().__post_init__()
        self.curvature_params()  # validate early, with the cue's own message
        if self.isolation_cells < 0:
            raise ValueError(f"isolation_cells must be >= 0, got {self.isolation_cells}")

    def curvature_params(self) -> CurvatureParams:
        """The curvature cue's thresholds of this rule."""
        return CurvatureParams(
            self.min_variation,
            self.curvature_noise_factor,
            self.range_noise_m,
            self.curvature_radius,
            self.curvature_min_points,
            self.max_growth,
        )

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
        """Plan ``flagged`` (the cells of ``refine_edges``, whose :meth:`select` this rule
        inherits and which calls this) plus the isolated curvature cells (never banded: they
        lie away from every edge cue)."""
        curved = curvature_cells(image, self.curvature_params())
        isolated = curved & ~grow(flagged, self.isolation_cells)
        info["cues"]["curvature"] = int(isolated.sum())
        info["cues"]["curvature_near_edges"] = int((curved & ~isolated).sum())
        return super().plan_cells(scan, image, flagged | isolated, request, info, banded=banded)
