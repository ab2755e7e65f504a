"""One level's ROI selection and window plan: the strategy on each source, then one plan.

A level's sources are the clouds modelled at its start: the coarse scan at level 1, each ROI's
fine cloud at the levels after. The configured strategy chooses regions on each source. With
one source its own plan is used as it is (a strategy answers with windows); with several, the
regions of all sources are planned together by :func:`selscan.planning.plan_windows`, so that
windows of neighbouring ROIs never overlap and the budget is spent in one value order.

Every level is planned on the session's grid (:class:`selscan.device_grid.SessionGrid`): its
origin and the level's step as the head really scans them, never the nominal config values.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.config import SessionConfig
from controller.records import LevelPlan, PlannedRoi, SweepSummary
from selscan.device_grid import SessionGrid
from selscan.device_time import HeadTiming, Pose, plan_time
from selscan.fine_sweeps import sweep_regions
from selscan.planning import AngularLimits, Plan, PlanParams, RoiRequest, plan_windows
from selscan.planning import check_limits as check_window_limits
from selscan.scan_cloud import ScanCloud
from selscan.selection import make_strategy
from selscan.strategies.base import MapModel, SelectionRequest
from selscan.sweep_plan import FineGrid


@dataclass(frozen=True)
class PlanSource:
    """A modelled cloud a level selects regions on; ``roi_id`` -1 is the coarse scan.

    ``row_shots``: every shot of the coarse rows when they were shot at this level's pan step and
    ``scan`` holds only the coarse columns (:mod:`controller.coarse_rows`); else None.
    ``probes``: the coarse stage's probe columns (:mod:`selscan.gap_probes`), or None.
    """

    roi_id: int
    scan: ScanCloud
    model: MapModel
    row_shots: ScanCloud | None = None
    probes: ScanCloud | None = None


@dataclass(frozen=True)
class HeadMotion:
    """What a time-aware plan needs of the head: its timing under the fine stage's settings,
    the ``$RS`` mode bits the fine rasters run in, where the head stands before them, and
    whether the plan may sweep by columns."""

    timing: HeadTiming
    mode_bits: int
    start: Pose
    columns: bool = False


@dataclass(frozen=True)
class LevelBudget:
    """What is left of the session's budget when a level is planned (None: no limit).

    ``points`` is ``[budget] points`` less the rays fired; ``seconds`` the device seconds left
    of ``[budget] device_seconds``; ``rays`` the strategy's budget: the smaller of ``points``
    and ``seconds`` turned into rays at the device time per ray measured so far.
    """

    rays: int | None = None
    points: int | None = None
    seconds: float | None = None


def level_budget(
    config: SessionConfig, rays_so_far: int, device_seconds_so_far: float
) -> LevelBudget:
    """The budget left for the next level (see :class:`LevelBudget`)."""
    b = config.budget
    points = None if b.points is None else max(0, b.points - rays_so_far)
    seconds = None if b.device_seconds is None else b.device_seconds - device_seconds_so_far
    left = [] if points is None else [points]
    if seconds is not None and rays_so_far:
        per_ray = max(device_seconds_so_far / rays_so_far, 1e-9)
        left.append(int(seconds / per_ray))
    return LevelBudget(max(0, min(left)) if left else None, points, seconds)


def _planned_rois(
    plan: Plan, parents: dict[int, int], values: dict[int, float]
) -> tuple[PlannedRoi, ...]:
    """The planned ROIs with their windows, in planning order (those with rays only)."""
    return tuple(
        PlannedRoi(
            roi_id=rid,
            parent=parents.get(rid, -1),
            value=values.get(rid, 0.0),
            points=plan.roi_points.get(rid, 0),
            windows=tuple(plan.windows_of(rid)),
        )
        for rid in plan.order
        if plan.roi_points.get(rid)
    )


TRIM_ROUNDS = 6
"""Times a level over its device-time budget is planned again with fewer rays."""


def plan_level(
    config: SessionConfig,
    level: int,
    sources: Sequence[PlanSource],
    grid: SessionGrid,
    limits: AngularLimits,
    first_roi_id: int,
    budget: LevelBudget | None = None,
    head: HeadMotion | None = None,
    measured: npt.NDArray[np.int64] | None = None,
) -> tuple[LevelPlan, int]:
    """Select and plan the ROIs of ``level``; returns the plan and its candidate count.

    With ``head`` and ``[fine] planner = "time_aware"`` (the default) the regions' poses are
    scanned by the windows the device-time model finds fastest
    (:func:`selscan.fine_sweeps.sweep_regions`), leaving out the ``measured`` poses (grid
    indices the coarse raster already shot at this level's step); otherwise by the strategy's
    windows.

    ``budget.rays`` is the strategy's budget; a swept plan never fires more than
    ``budget.points``. With ``budget.seconds`` (a device-time budget) and ``head``, a plan the
    model prices over it is trimmed: planned again with the rays scaled down by the overshoot,
    so the least valuable regions go over budget, until it fits (at most :data:`TRIM_ROUNDS`
    times). A plan still over, or one that fits only with no region left, is refused by the
    stage guard (:func:`controller.stage_time.check_stage`) with its estimate.

    Raises
    ------
    ValueError
        From the strategy or the planner; also if a window leaves the limits.
    """
    budget = budget or LevelBudget()
    args = (config, level, sources, grid, limits, first_roi_id)
    first = plan, candidates = _plan_once(*args, budget.rays, budget.points, head, measured)
    seconds_left = budget.seconds
    if head is None or seconds_left is None:
        return first
    for _ in range(TRIM_ROUNDS):
        seconds = level_seconds(plan, head)
        if seconds <= seconds_left or plan.rays == 0:
            break
        rays = int(plan.rays * max(seconds_left, 0.0) / seconds * 0.97)
        plan, candidates = _plan_once(*args, rays, budget.points, head, measured)
    # Trimmed to nothing: the untrimmed plan goes to the guard, which names its estimate.
    return first if plan.rays == 0 and first[0].rays > 0 else (plan, candidates)


def level_seconds(plan: LevelPlan, head: HeadMotion) -> float:
    """The device-time model's seconds for a level's windows in scan order."""
    windows = [r.windows[i] for r, i in plan.windows_in_scan_order()]
    return plan_time(windows, head.timing, head.mode_bits, head.start).seconds


def _plan_once(
    config: SessionConfig,
    level: int,
    sources: Sequence[PlanSource],
    grid: SessionGrid,
    limits: AngularLimits,
    first_roi_id: int,
    budget: int | None,
    max_rays: int | None,
    head: HeadMotion | None,
    measured: npt.NDArray[np.int64] | None = None,
) -> tuple[LevelPlan, int]:
    """One selection and plan of ``level``: the strategy within ``budget`` rays, swept within
    ``max_rays`` (see :func:`plan_level`).

    Raises
    ------
    ValueError
        From the strategy or the planner; also if a window leaves the limits.
    """
    step = grid.fine_step(level)
    origin = grid.origin
    strategy = make_strategy(config.roi.strategy, dict(config.roi.options))
    requests: list[RoiRequest] = []
    parents: dict[int, int] = {}
    values: dict[int, float] = {}
    plans: list[Plan] = []
    next_id = first_roi_id
    for src in sources:
        request = SelectionRequest(
            origin,
            limits,
            step.pan_deg,
            config.roi.margin_deg,
            config.roi.min_window_points,
            budget if len(sources) == 1 else None,
            first_roi_id=next_id,
            fine_tilt_step_deg=step.tilt_deg,
            row_shots=src.row_shots,
            probe_shots=src.probes,
        )
        selection = strategy.select(src.scan, src.model, request)
        plans.append(selection.plan)
        for roi in selection.rois:
            pan, tilt = src.scan.pan_deg[roi.sample_ids], src.scan.tilt_deg[roi.sample_ids]
            requests.append(RoiRequest(roi.roi_id, roi.value, pan, tilt))
            parents[roi.roi_id] = src.roi_id
            values[roi.roi_id] = roi.value
        next_id += len(selection.rois)
    if len(sources) == 1:
        plan = plans[0]
    else:
        source = grid.coarse_step if level == 1 else grid.fine_step(level - 1)
        params = PlanParams(
            source_step_deg=source.pan_deg,
            fine_step_deg=step.pan_deg,
            margin_deg=config.roi.margin_deg,
            min_window_points=config.roi.min_window_points,
            budget_points=budget,
            source_tilt_step_deg=source.tilt_deg,
            fine_tilt_step_deg=step.tilt_deg,
        )
        plan = plan_windows(requests, origin, params, limits)
    sweep: SweepSummary | None = None
    scan_order: tuple[tuple[int, int], ...] = ()
    if head is not None and config.fine.planner == "time_aware" and plan.windows:
        fine_grid = FineGrid(origin.pan_deg, origin.tilt_deg, step.pan_deg, step.tilt_deg)
        swept = sweep_regions(
            plan,
            fine_grid,
            head.timing,
            head.mode_bits,
            head.start,
            columns=head.columns,
            max_rays=max_rays,
            measured=measured,
        )
        plan = swept.plan
        chosen = swept.sweep
        sweep = SweepSummary(chosen.shape, chosen.seconds, chosen.given_seconds, chosen.extra_poses)
        scan_order = _scan_order(plan)
    check_window_limits([w.window for w in plan.windows], limits)
    level_plan = LevelPlan(
        level=level,
        order=tuple(plan.order),
        over_budget=tuple(plan.over_budget),
        empty=tuple(plan.empty),
        skipped_small=plan.skipped_small,
        rois=_planned_rois(plan, parents, values),
        step_deg=step.pan_deg,
        tilt_step_deg=step.tilt_deg,
        nominal_step_deg=config.fine.step_of_level(level),
        next_roi_id=next_id,
        rays=plan.n_points,
        scan_order=scan_order,
        sweep=sweep,
    )
    return level_plan, len(requests)


def _scan_order(plan: Plan) -> tuple[tuple[int, int], ...]:
    """``(roi_id, index among the region's windows)`` of each window, in the plan's order."""
    seen: dict[int, int] = {}
    order: list[tuple[int, int]] = []
    for pw in plan.windows:
        index = seen.get(pw.roi_id, 0)
        seen[pw.roi_id] = index + 1
        order.append((pw.roi_id, index))
    return tuple(order)
