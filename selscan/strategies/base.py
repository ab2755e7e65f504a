"""What every ROI selection strategy sees and answers: the types of the strategy interface.

A strategy is any object with a ``name`` and a :meth:`SelectionStrategy.select` method. It sees
the cloud as scanned (:class:`~selscan.scan_cloud.ScanCloud`), the map trained on it
(:class:`MapModel`) and the planning request (grid, limits, steps, margin, budget), and answers
with the regions it chose and the windows planned for them by :mod:`selscan.planning`. The
registry that picks one by name is :mod:`selscan.selection`; it imports the strategies, and they
import only this module, so the two never form a cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization
from selscan.planning import AngularLimits, GridOrigin, Plan, PlanParams, RoiRequest, plan_windows
from selscan.scan_cloud import ScanCloud


@dataclass(frozen=True)
class MapModel:
    """A map trained on the valid points of a :class:`ScanCloud`.

    ``trained_on`` holds the indices of the scan samples the map was trained on (the valid ones,
    in scan order), so a strategy can go from map nodes back to poses.
    """

    neural_map: NeuralMap
    normalization: Normalization
    trained_on: npt.NDArray[np.int64]


@dataclass(frozen=True)
class SelectionRequest:
    """Where and how finely the windows of the chosen regions are planned.

    The origin and steps are the head's effective ones (:mod:`selscan.device_grid`);
    ``fine_tilt_step_deg`` is None when the tilt step is the pan step. ``row_shots`` holds
    every shot of the scan when it was shot more densely than the strategy's ``scan`` shows:
    the coarse rows at this level's pan step (``[coarse] dense_rows``), of which ``scan`` holds
    the coarse columns; None otherwise. ``probe_shots`` holds the coarse stage's probe columns
    through the gaps of its rows (:mod:`selscan.gap_probes`), or None.
    """

    origin: GridOrigin
    limits: AngularLimits | None
    fine_step_deg: float
    margin_deg: float = 0.0
    min_window_points: int = 1
    budget_points: int | None = None
    first_roi_id: int = 0
    fine_tilt_step_deg: float | None = None
    row_shots: ScanCloud | None = field(default=None, compare=False, repr=False)
    probe_shots: ScanCloud | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class SelectedRoi:
    """A region a strategy chose: its id, planning value and the scan samples it covers."""

    roi_id: int
    value: float
    sample_ids: npt.NDArray[np.int64]
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Selection:
    """A strategy's answer: the regions and the plan of their windows."""

    rois: tuple[SelectedRoi, ...]
    plan: Plan
    info: dict[str, Any] = field(default_factory=dict)


class SelectionStrategy(Protocol):
    """What every ROI selection rule provides."""

    @property
    def name(self) -> str:
        """The registry name."""
        ...

    def select(self, scan: ScanCloud, model: MapModel, request: SelectionRequest) -> Selection:
        """Choose regions of ``scan`` and plan their fine windows."""
        ...


def plan_selected(
    scan: ScanCloud, rois: tuple[SelectedRoi, ...], request: SelectionRequest
) -> Plan:
    """Plan windows for regions given as scan sample ids (the common last step of a rule)."""
    requests = [
        RoiRequest(r.roi_id, r.value, scan.pan_deg[r.sample_ids], scan.tilt_deg[r.sample_ids])
        for r in rois
    ]
    params = PlanParams(
        source_step_deg=scan.step_deg,
        fine_step_deg=request.fine_step_deg,
        margin_deg=request.margin_deg,
        min_window_points=request.min_window_points,
        budget_points=request.budget_points,
        source_tilt_step_deg=scan.tilt_step_deg,
        fine_tilt_step_deg=request.fine_tilt_step_deg,
    )
    return plan_windows(requests, request.origin, params, request.limits)
