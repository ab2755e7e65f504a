"""The JSON forms of what a session stores beside its arrays: scan windows and level plans.

A level plan is written once, when the level's ROIs are selected, and read back by every resume
and report, so its JSON form is fixed: :func:`plan_to_json` writes the keys in the order sessions
have always stored them, and :func:`plan_from_json` checks every field, naming the first wrong one.
Values keep the Python type they were built with (a region value may be an int), so a plan read
back and written again gives the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from selscan.windows import ColumnWindow, ScanWindow

_WINDOW_FIELDS = (
    "pan_min_deg",
    "pan_max_deg",
    "tilt_min_deg",
    "tilt_max_deg",
    "pan_step_deg",
    "tilt_step_deg",
)


def window_to_dict(w: ScanWindow) -> dict[str, Any]:
    """The JSON form of a window; a :class:`ColumnWindow` adds ``"by_columns": true``."""
    fields: dict[str, Any] = {name: getattr(w, name) for name in _WINDOW_FIELDS}
    if w.by_columns:
        fields["by_columns"] = True
    return fields


def window_from_dict(d: Any) -> ScanWindow:
    """Inverse of :func:`window_to_dict`.

    Raises
    ------
    ValueError
        When ``d`` is not a window's JSON form.
    """
    if not isinstance(d, dict) or set(d) - {"by_columns"} != set(_WINDOW_FIELDS):
        raise ValueError(f"not a scan window (want the keys {', '.join(_WINDOW_FIELDS)})")
    by_columns = d.get("by_columns", False)
    if not isinstance(by_columns, bool):
        raise ValueError("'by_columns' is not true or false")
    kind = ColumnWindow if by_columns else ScanWindow
    return kind(**{k: float(_number(d, k)) for k in _WINDOW_FIELDS})


@dataclass(frozen=True)
class PlannedRoi:
    """One selected region: its id, the source it was found on, its value and its windows.

    ``parent`` is the ROI whose fine cloud the region was selected on (-1: the coarse scan);
    ``points`` the rays its windows fire.
    """

    roi_id: int
    parent: int
    value: float
    points: int
    windows: tuple[ScanWindow, ...]


@dataclass(frozen=True)
class LevelPlan:
    """What one level selected and planned, as ``plans/level-<L>.json`` keeps it.

    ``order`` is the planning order of every candidate; ``over_budget`` and ``empty`` the
    candidates left out (no budget left, no window); ``skipped_small`` the windows dropped
    for having too few rays. ``rois`` are the planned regions, in scan order. The steps are
    the level's as the head scans them (``nominal_step_deg`` is the config's), ``rays`` what
    the plan fires, and ``next_roi_id`` the first id free for the next level.
    """

    level: int
    order: tuple[int, ...]
    over_budget: tuple[int, ...]
    empty: tuple[int, ...]
    skipped_small: int
    rois: tuple[PlannedRoi, ...]
    step_deg: float
    tilt_step_deg: float
    nominal_step_deg: float
    next_roi_id: int
    rays: int
    scan_order: tuple[tuple[int, int], ...] = ()
    sweep: SweepSummary | None = None

    def windows_in_scan_order(self) -> list[tuple[PlannedRoi, int]]:
        """Each region's windows as the head scans them: ``(roi, index in roi.windows)``.

        A time-aware plan (``scan_order``) interleaves regions; a plan without one scans each
        region's windows in turn.
        """
        if not self.scan_order:
            return [(r, i) for r in self.rois for i in range(len(r.windows))]
        by_id = {r.roi_id: r for r in self.rois}
        return [(by_id[rid], i) for rid, i in self.scan_order]


@dataclass(frozen=True)
class SweepSummary:
    """How a time-aware plan was shaped (:func:`selscan.fine_sweeps.plan_sweeps`).

    ``shape`` is the candidate the device-time model chose, ``model_seconds`` its estimate,
    ``strategy_model_seconds`` the estimate of the strategy's own windows and
    ``extra_poses`` the fine poses swept through besides the wanted ones.
    """

    shape: str
    model_seconds: float
    strategy_model_seconds: float
    extra_poses: int

    def to_json(self) -> dict[str, Any]:
        """The JSON form (key order fixed)."""
        return {
            "shape": self.shape,
            "model_seconds": self.model_seconds,
            "strategy_model_seconds": self.strategy_model_seconds,
            "extra_poses": self.extra_poses,
        }


def plan_to_json(plan: LevelPlan) -> dict[str, Any]:
    """The JSON form of a level plan (the key order every stored plan has)."""
    return {
        "order": list(plan.order),
        "over_budget": list(plan.over_budget),
        "empty": list(plan.empty),
        "skipped_small": plan.skipped_small,
        "rois": [
            {
                "roi_id": r.roi_id,
                "parent": r.parent,
                "value": r.value,
                "points": r.points,
                "windows": [window_to_dict(w) for w in r.windows],
            }
            for r in plan.rois
        ],
        "level": plan.level,
        "step_deg": plan.step_deg,
        "tilt_step_deg": plan.tilt_step_deg,
        "nominal_step_deg": plan.nominal_step_deg,
        "next_roi_id": plan.next_roi_id,
        "rays": plan.rays,
        **({"scan_order": [list(p) for p in plan.scan_order]} if plan.scan_order else {}),
        **({"sweep": plan.sweep.to_json()} if plan.sweep is not None else {}),
    }


def plan_from_json(data: Any) -> LevelPlan:
    """Inverse of :func:`plan_to_json`.

    Raises
    ------
    ValueError
        Naming the first field that is missing or of the wrong type.
    """
    if not isinstance(data, dict):
        raise ValueError("a level plan is a JSON object")
    listed = data.get("rois")
    if not isinstance(listed, list):
        raise ValueError("'rois' is not a list")
    rois = tuple(_roi_from_json(r, i) for i, r in enumerate(listed))
    return LevelPlan(
        level=_integer(data, "level"),
        order=_integers(data, "order"),
        over_budget=_integers(data, "over_budget"),
        empty=_integers(data, "empty"),
        skipped_small=_integer(data, "skipped_small"),
        rois=rois,
        step_deg=_number(data, "step_deg"),
        tilt_step_deg=_number(data, "tilt_step_deg"),
        nominal_step_deg=_number(data, "nominal_step_deg"),
        next_roi_id=_integer(data, "next_roi_id"),
        rays=_integer(data, "rays"),
        scan_order=_scan_order(data, rois),
        sweep=_sweep(data.get("sweep")),
    )


def _scan_order(data: dict[str, Any], rois: tuple[PlannedRoi, ...]) -> tuple[tuple[int, int], ...]:
    """The optional ``scan_order``: pairs naming each window of every region exactly once."""
    if "scan_order" not in data:
        return ()
    pairs = data["scan_order"]
    if not isinstance(pairs, list) or any(
        not isinstance(p, list)
        or len(p) != 2
        or any(isinstance(v, bool) or not isinstance(v, int) for v in p)
        for p in pairs
    ):
        raise ValueError("'scan_order' is not a list of [roi_id, window] pairs")
    want = sorted((r.roi_id, i) for r in rois for i in range(len(r.windows)))
    if sorted(tuple(p) for p in pairs) != want:
        raise ValueError("'scan_order' does not name every window of every region once")
    return tuple((int(a), int(b)) for a, b in pairs)


def _sweep(data: Any) -> SweepSummary | None:
    if data is None:
        return None
    if not isinstance(data, dict) or not isinstance(data.get("shape"), str):
        raise ValueError("'sweep' is not a sweep summary (want shape, model_seconds, ...)")
    return SweepSummary(
        shape=data["shape"],
        model_seconds=float(_number(data, "model_seconds")),
        strategy_model_seconds=float(_number(data, "strategy_model_seconds")),
        extra_poses=_integer(data, "extra_poses"),
    )


def _roi_from_json(data: Any, index: int) -> PlannedRoi:
    if not isinstance(data, dict):
        raise ValueError(f"rois[{index}] is not a JSON object")
    windows = data.get("windows")
    if not isinstance(windows, list) or not windows:
        raise ValueError(f"rois[{index}].windows is not a non-empty list")
    try:
        return PlannedRoi(
            roi_id=_integer(data, "roi_id"),
            parent=_integer(data, "parent"),
            value=_number(data, "value"),
            points=_integer(data, "points"),
            windows=tuple(window_from_dict(w) for w in windows),
        )
    except ValueError as err:
        raise ValueError(f"rois[{index}]: {err}") from err


def _number(data: dict[str, Any], key: str) -> float:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{key!r} is not a number")
    return value


def _integer(data: dict[str, Any], key: str) -> int:
    value = data.get(key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{key!r} is not an integer")
    return value


def _integers(data: dict[str, Any], key: str) -> tuple[int, ...]:
    values = data.get(key)
    if not isinstance(values, list) or any(
        isinstance(v, bool) or not isinstance(v, int) for v in values
    ):
        raise ValueError(f"{key!r} is not a list of integers")
    return tuple(values)
