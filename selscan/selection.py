"""ROI selection strategies: a scan and its map in, fine scan windows out.

A strategy is any object with a ``name`` and a :meth:`SelectionStrategy.select` method; the
session picks one by name from the registry (``roi.strategy`` in the configuration). The
interface is deliberately small so that better rules can be added without touching the
controller: a strategy sees the cloud as scanned (poses, ranges, points), the map trained on it,
and the planning request (grid, limits, steps, margin, budget), and answers with the regions it
chose and the windows planned for them by :mod:`selscan.planning`.

Shipped strategies (``docs/architecture.md``, "ROI strategies", states each rule):

``paper``
    Cretu, Petriu and Payeur (2008), section III.B, through :func:`selscan.roi.detect_regions`:
    edges longer than ``factor`` x the mean edge length are dropped, nodes left without an edge
    are dropped, each connected component of at least ``min_nodes`` nodes is a region. The
    region's points are the cloud points whose nearest node is in it. A region's value, which
    orders planning, is its node count (density of the map there).

``range_edges``
    :mod:`selscan.strategies.range_edges`: silhouettes, depth steps and creases of the scan's
    range image, at cell granularity.

``gng_edges``
    :mod:`selscan.strategies.gng_edges`: map edges long against their angular separation (and
    optionally node curvature), joined with the range-image cues.

``refine_edges``
    :mod:`selscan.strategies.refine_edges`: the range-image cues with creases measured over a
    baseline the range noise cannot bend, so that a second fine level still finds them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization
from selscan.planning import (
    AngularLimits,
    GridOrigin,
    Plan,
    PlanParams,
    RoiRequest,
    plan_windows,
)
from selscan.roi import detect_regions
from selscan.strategies.curvature_factory import refine_curvature

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ScanCloud:
    """A cloud as a raster measured it.

    Attributes
    ----------
    step_deg : float
        Pan step of the scan (the cell size for planning), as the head scanned it.
    pan_deg, tilt_deg : (n,) float
        Pose of every sample.
    range_m : (n,) float
        NaN where there was no return.
    points : (n, 3) float
        Scanner-frame points in metres, NaN rows for no return.
    tilt_step_deg : float or None
        Tilt step when it differs from the pan step; None: the same.
    """

    step_deg: float
    pan_deg: FloatArray
    tilt_deg: FloatArray
    range_m: FloatArray
    points: FloatArray
    tilt_step_deg: float | None = None

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Samples with a return."""
        return np.asarray(np.isfinite(self.points).all(axis=1), dtype=bool)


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
    ``fine_tilt_step_deg`` is None when the tilt step is the pan step.
    """

    origin: GridOrigin
    limits: AngularLimits | None
    fine_step_deg: float
    margin_deg: float = 0.0
    min_window_points: int = 1
    budget_points: int | None = None
    first_roi_id: int = 0
    fine_tilt_step_deg: float | None = None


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


StrategyFactory = Callable[..., SelectionStrategy]


def _range_edges(**options: Any) -> SelectionStrategy:
    from selscan.strategies.range_edges import RangeEdgesStrategy  # imports this module

    return RangeEdgesStrategy(**options)


def _gng_edges(**options: Any) -> SelectionStrategy:
    from selscan.strategies.gng_edges import GngEdgesStrategy  # imports this module

    return GngEdgesStrategy(**options)


def _refine_edges(**options: Any) -> SelectionStrategy:
    from selscan.strategies.refine_edges import RefineEdgesStrategy  # imports this module

    return RefineEdgesStrategy(**options)


_REGISTRY: dict[str, StrategyFactory] = {
    "paper": PaperStrategy,
    "range_edges": _range_edges,
    "gng_edges": _gng_edges,
    "refine_edges": _refine_edges,
    "refine_curvature": refine_curvature,
}


def register_strategy(name: str, factory: StrategyFactory) -> None:
    """Make a strategy available by name; its factory takes the options as keywords.

    Raises
    ------
    ValueError
        When the name is already taken.
    """
    if name in _REGISTRY:
        raise ValueError(f"an ROI strategy named {name!r} is already registered")
    _REGISTRY[name] = factory


def available_strategies() -> tuple[str, ...]:
    """Names of the registered strategies, sorted."""
    return tuple(sorted(_REGISTRY))


def make_strategy(name: str, options: dict[str, Any] | None = None) -> SelectionStrategy:
    """Build a registered strategy with its options.

    Raises
    ------
    ValueError
        For an unknown name or options the strategy does not take (both named).
    """
    if name not in _REGISTRY:
        raise ValueError(
            f"unknown ROI strategy {name!r}; available: {', '.join(available_strategies())}"
        )
    try:
        return _REGISTRY[name](**(options or {}))
    except TypeError as err:
        raise ValueError(f"ROI strategy {name!r}: bad options {options!r}: {err}") from err
