"""A level's fine windows, chosen by their device seconds among every shape the head can scan.

The strategy says which fine poses a level wants; this module returns the windows that scan
them fastest by :mod:`selscan.device_time`. Candidates:

* ``given``: the strategy's windows as they are; ``given-reordered``: nearest first;
* ``rows-never`` / ``rows-alone`` / ``rows-banded``: :func:`selscan.sweep_plan.shape_boxes` with
  each rule for sweeping through a gap in a row;
* with ``columns`` (a head that scans by columns, ``$RS`` mode value 4):
  ``columns-by-run`` / ``columns-by-group`` of :func:`selscan.sweep_shapes.mixed_plans`, the
  poses along tilt-running edges swept by columns (rows first, or all nearest first).

The cheapest wins (``given`` on a tie), so the plan is never slower than the strategy's by
the model, in either mode; every wanted pose is scanned once, some poses between them may be
too (fine poses at the level's step, so the merged model's points stay the same in kind); a
candidate that would shoot a pose twice is dropped. Poses already ``measured`` at the level's
step (coarse rows shot at the fine pan step) count as scanned for every candidate but
``given``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from selscan.device_time import HeadTiming, Pose, plan_time, window_time
from selscan.planning import Plan, PlannedWindow
from selscan.sweep_plan import BRIDGES, FineGrid, shape_boxes
from selscan.sweep_shapes import mixed_plans
from selscan.windows import ScanWindow


@dataclass(frozen=True)
class SweepPlan:
    """The chosen windows in scan order, and what the model says they and today's cost."""

    windows: tuple[ScanWindow, ...]
    seconds: float
    given_seconds: float
    shape: str
    extra_poses: int

    @property
    def n_points(self) -> int:
        """Rays the plan fires (the wanted poses plus ``extra_poses``)."""
        return sum(w.n_points for w in self.windows)


def nearest_order(
    windows: Sequence[ScanWindow], timing: HeadTiming, mode: int, start: Pose = (0, 0)
) -> list[ScanWindow]:
    """Windows (rows or columns) in greedy order of the move to each one's first shot."""
    left = list(windows)
    if not left:
        return []
    firsts = np.array(
        [(timing.pan.to_pos(w.pan_min_deg), timing.tilt.to_pos(w.tilt_min_deg)) for w in left]
    )
    ends = [window_time(w, timing, mode, (0, 0)).end for w in left]
    todo = np.ones(len(left), dtype=bool)
    done: list[ScanWindow] = []
    pose = start
    for _ in range(len(left)):
        cost = timing.move_s(firsts[:, 0] - pose[0], firsts[:, 1] - pose[1])
        k = int(np.argmin(np.where(todo, cost, np.inf)))
        todo[k] = False
        done.append(left[k])
        pose = ends[k]
    return done


def plan_sweeps(
    windows: Sequence[ScanWindow],
    grid: FineGrid,
    timing: HeadTiming,
    mode: int,
    start: Pose = (0, 0),
    *,
    columns: bool = False,
    measured: npt.NDArray[np.int64] | None = None,
) -> SweepPlan:
    """The fastest windows, by the model, over every pose of ``windows`` (a level's plan).

    Parameters
    ----------
    windows
        The strategy's windows of one level, in its scan order, all on ``grid``.
    grid
        The level's grid (the session origin, the level's steps).
    timing, mode
        The head's timing and the ``$RS`` mode bits the level is scanned in.
    start
        Where the head stands (positions) when the level begins.
    columns
        Whether the head scans by columns (``$RS`` mode value 4, protocol 1.0 heads that
        accept modes 0..7); without it only row windows are returned.
    measured
        Grid indices (n, 2) of poses already shot at this level's step (the coarse rows,
        shot at the fine pan step): the swept candidates leave them out, the strategy's own
        windows (``given``) keep them.

    Raises
    ------
    ValueError
        If a window is off the grid or a step is finer than one head position.
    """
    given = list(windows)
    given_s = plan_time(given, timing, mode, start).seconds
    cells = grid.cells(given)
    if measured is not None and measured.size and cells.size:
        cells = cells[~np.isin(_pose_keys(cells), _pose_keys(measured))]
        if cells.shape[0] == 0:  # every wanted pose is shot already
            return SweepPlan((), 0.0, given_s, "measured", 0)
    if cells.shape[0] == 0:
        return SweepPlan((), 0.0, given_s, "given", 0)
    steps = (timing.pan.step_pos(grid.pan_step_deg), timing.tilt.step_pos(grid.tilt_step_deg))
    origin = (timing.pan.to_pos(grid.pan_origin_deg), timing.tilt.to_pos(grid.tilt_origin_deg))
    start_idx = ((start[0] - origin[0]) // steps[0], (start[1] - origin[1]) // steps[1])
    candidates = {"given": given, "given-reordered": nearest_order(given, timing, mode, start)}
    for bridge in BRIDGES:
        boxes = shape_boxes(cells, timing.pan, timing.tilt, timing, mode, steps, start_idx, bridge)
        candidates[f"rows-{bridge}"] = [grid.window(b) for b in boxes]
    if columns:
        for name, plan in mixed_plans(cells, grid, timing, mode, start).items():
            if _scans_a_pose_twice(plan, grid):
                continue  # a column swept through a gap another shape's row scans
            candidates[name] = plan
            candidates[f"{name}-reordered"] = nearest_order(plan, timing, mode, start)
    priced = {k: plan_time(v, timing, mode, start).seconds for k, v in candidates.items()}
    shape = min(priced, key=lambda k: (priced[k], k != "given"))
    chosen = tuple(candidates[shape])
    extra = sum(w.n_points for w in chosen) - int(cells.shape[0])
    return SweepPlan(chosen, priced[shape], given_s, shape, extra)


def _scans_a_pose_twice(windows: Sequence[ScanWindow], grid: FineGrid) -> bool:
    """Whether two of ``windows`` share a pose (a plan must shoot each pose once)."""
    total = sum(w.n_points for w in windows)
    return bool(windows) and int(grid.cells(list(windows)).shape[0]) < total


@dataclass(frozen=True)
class RegionSweeps:
    """A level's plan with its windows replaced by the fastest sweeps, each given an owner.

    ``plan`` keeps the strategy's decisions (order, budget, empty, small) and lists the swept
    windows in scan order, each owned by the region that wanted most of its poses; ``sweep``
    is what :func:`plan_sweeps` chose and what it says the plan costs.
    """

    plan: Plan
    sweep: SweepPlan


def _pose_keys(cells: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """One integer per (pan, tilt) grid index pair, for lookups."""
    return (cells[:, 0] << 32) + (cells[:, 1] & 0xFFFFFFFF)


def window_owners(plan: Plan, swept: Sequence[ScanWindow], grid: FineGrid) -> list[int]:
    """The region each of ``swept`` belongs to: the one that wanted most of its poses.

    A pose wanted by two regions counts for the first in the plan's scan order. On a tie the
    region first in the plan's scan order wins, so the result is the same on every run.

    Raises
    ------
    ValueError
        If a swept window holds no pose of any region (it would scan nothing wanted).
    """
    rank: dict[int, int] = {}
    keys: list[npt.NDArray[np.int64]] = []
    owners: list[npt.NDArray[np.int64]] = []
    for pw in plan.windows:
        rank.setdefault(pw.roi_id, len(rank))
        k = _pose_keys(grid.cells([pw.window]))
        keys.append(k)
        owners.append(np.full(k.size, rank[pw.roi_id], dtype=np.int64))
    by_rank = list(rank)
    if not keys:
        if swept:
            raise ValueError("swept windows for a plan that wants no pose")
        return []
    all_keys, first = np.unique(np.concatenate(keys), return_index=True)
    all_owners = np.concatenate(owners)[first]
    result: list[int] = []
    for w in swept:
        k = _pose_keys(grid.cells([w]))
        at = np.clip(np.searchsorted(all_keys, k), 0, all_keys.size - 1)
        hit = all_keys[at] == k
        if not hit.any():
            raise ValueError(f"swept window {w} holds no wanted pose")
        counts = np.bincount(all_owners[at[hit]], minlength=len(by_rank))
        result.append(by_rank[int(np.argmax(counts))])
    return result


def sweep_regions(
    plan: Plan,
    grid: FineGrid,
    timing: HeadTiming,
    mode: int,
    start: Pose = (0, 0),
    *,
    columns: bool = False,
    max_rays: int | None = None,
    measured: npt.NDArray[np.int64] | None = None,
) -> RegionSweeps:
    """The strategy's ``plan`` scanned by the fastest sweeps of its poses (:func:`plan_sweeps`).

    Every pose a region wanted is scanned once, in windows owned by regions (the merged model
    keeps its levels, region ids and steps); poses swept through between them are fine poses
    of the level too. A sweep plan firing more than ``max_rays`` (a points budget) is not
    used: the strategy's windows are kept, in the strategy's order. ``measured`` poses (see
    :func:`plan_sweeps`) count as scanned.
    """
    given = [pw.window for pw in plan.windows]
    sweep = plan_sweeps(given, grid, timing, mode, start, columns=columns, measured=measured)
    if sweep.shape == "given" or (max_rays is not None and sweep.n_points > max_rays):
        kept = SweepPlan(tuple(given), sweep.given_seconds, sweep.given_seconds, "given", 0)
        return RegionSweeps(plan, kept)
    owners = window_owners(plan, sweep.windows, grid)
    windows = tuple(PlannedWindow(o, w) for o, w in zip(owners, sweep.windows, strict=True))
    roi_points: dict[int, int] = {}
    for pw in windows:
        roi_points[pw.roi_id] = roi_points.get(pw.roi_id, 0) + pw.window.n_points
    swept = replace(plan, windows=windows, roi_points=roi_points)
    return RegionSweeps(swept, sweep)
