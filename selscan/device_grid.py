"""A session's steps and windows on the head's position grid: what the head will really scan.

A pan-tilt head moves in whole motor positions (the emulated PTU: 185.1428 arc-s, 0.0514 deg).
Its driver rounds a raster's first pose and its step to whole positions but keeps the row and
column counts, so a nominal 1.0 deg step really scans 0.977 deg (19 positions) and a cell at
the far side of a 40 deg window lands almost a cell away from where a planner using 1.0 deg
would put it. This module snaps the session once, before the first move: every step becomes a
whole number (at least one) of positions of its axis, the coarse window's lower corner (the grid
origin every level shares) becomes a position, and its upper bound the last pose the head
visits. Planned on that grid, each fine window's corners and steps are whole positions, which
the driver reproduces exactly.

A resolution of 0 means the driver reports no position grid: angles and steps stay as given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from selscan.planning import GridOrigin
from selscan.windows import ScanWindow, axis_count

#: A step moved by more than this share by snapping gets a note (never an error on its own).
NOTE_TOLERANCE = 0.05


@dataclass(frozen=True)
class AxisSteps:
    """A raster step on each axis (degrees)."""

    pan_deg: float
    tilt_deg: float


def step_positions(step_deg: float, resolution_deg: float) -> int:
    """A step in whole positions, as the driver rounds it, but at least one position."""
    return max(1, round(step_deg / resolution_deg))


def snap_step(step_deg: float, resolution_deg: float) -> float:
    """``step_deg`` rounded to a whole number (>= 1) of positions; unchanged without a grid."""
    if not step_deg > 0:
        raise ValueError(f"a step must be positive, got {step_deg}")
    if resolution_deg <= 0:
        return step_deg
    return step_positions(step_deg, resolution_deg) * resolution_deg


def snap_angle(angle_deg: float, resolution_deg: float) -> float:
    """The position nearest ``angle_deg`` (degrees); unchanged without a grid."""
    if resolution_deg <= 0:
        return angle_deg
    return round(angle_deg / resolution_deg) * resolution_deg


def _snap_axis(lo: float, hi: float, step: float, resolution: float) -> tuple[float, float]:
    """Lower bound on a position, upper bound the last pose of ``step`` not beyond ``hi``."""
    first = snap_angle(lo, resolution)
    if first > hi:  # the window is narrower than half a position above its rounded corner
        return first, first
    last = first + (axis_count(first, hi, step) - 1) * step
    return round(first, 12) + 0.0, round(last, 12) + 0.0


@dataclass(frozen=True)
class SessionGrid:
    """The effective coarse window and per-level fine steps of a session on one head.

    Attributes
    ----------
    pan_resolution_deg, tilt_resolution_deg : float
        Degrees per position of each axis (0: no grid).
    coarse_window : ScanWindow
        The coarse raster as the head scans it: its lower corner is the grid origin.
    fine_steps : tuple of AxisSteps
        The step of fine level 1, 2, ...; each strictly finer than the one before.
    """

    pan_resolution_deg: float
    tilt_resolution_deg: float
    coarse_window: ScanWindow
    fine_steps: tuple[AxisSteps, ...]

    @property
    def origin(self) -> GridOrigin:
        """The grid origin every level shares: the coarse window's lower corner."""
        return GridOrigin(self.coarse_window.pan_min_deg, self.coarse_window.tilt_min_deg)

    @property
    def coarse_step(self) -> AxisSteps:
        """The coarse raster's step on each axis."""
        w = self.coarse_window
        return AxisSteps(w.pan_step_deg, w.tilt_step_deg)

    def fine_step(self, level: int) -> AxisSteps:
        """The step of fine level ``level`` (1-based).

        Raises
        ------
        ValueError
            For a level the session does not have.
        """
        if not 1 <= level <= len(self.fine_steps):
            raise ValueError(f"level {level} is not one of the session's {len(self.fine_steps)}")
        return self.fine_steps[level - 1]

    def to_dict(self) -> dict[str, Any]:
        """The JSON form kept in the manifest (``grid``)."""
        w = self.coarse_window
        return {
            "pan_resolution_deg": self.pan_resolution_deg,
            "tilt_resolution_deg": self.tilt_resolution_deg,
            "coarse": {
                "pan_deg": [w.pan_min_deg, w.pan_max_deg],
                "tilt_deg": [w.tilt_min_deg, w.tilt_max_deg],
                "pan_step_deg": w.pan_step_deg,
                "tilt_step_deg": w.tilt_step_deg,
            },
            "fine_steps": [{"pan_deg": s.pan_deg, "tilt_deg": s.tilt_deg} for s in self.fine_steps],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SessionGrid:
        """Inverse of :meth:`to_dict`; raises KeyError, TypeError or ValueError when malformed."""
        c = data["coarse"]
        window = ScanWindow(
            float(c["pan_deg"][0]),
            float(c["pan_deg"][1]),
            float(c["tilt_deg"][0]),
            float(c["tilt_deg"][1]),
            float(c["pan_step_deg"]),
            float(c["tilt_step_deg"]),
        )
        steps = tuple(
            AxisSteps(float(s["pan_deg"]), float(s["tilt_deg"])) for s in data["fine_steps"]
        )
        return cls(
            float(data["pan_resolution_deg"]), float(data["tilt_resolution_deg"]), window, steps
        )

    def same_as(self, other: SessionGrid) -> bool:
        """Whether two grids are equal to float noise (a JSON round trip keeps them exact)."""
        a, b = self.to_dict(), other.to_dict()
        return _close(a, b)


def _close(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-12)


def session_grid(
    pan_deg: tuple[float, float],
    tilt_deg: tuple[float, float],
    coarse_step_deg: float,
    fine_steps_deg: Sequence[float],
    pan_resolution_deg: float,
    tilt_resolution_deg: float,
) -> SessionGrid:
    """Snap a session's coarse window and steps to the head's position grid.

    Parameters
    ----------
    pan_deg, tilt_deg : (min, max)
        The coarse window as configured (inclusive).
    coarse_step_deg : float
        The configured coarse step.
    fine_steps_deg : sequence of float
        The configured step of each fine level (level 1 first).
    pan_resolution_deg, tilt_resolution_deg : float
        Degrees per position (0: the axis has no grid).

    Raises
    ------
    ValueError
        When, after snapping, a fine step is not finer than the coarse step or the level
        before on some axis (two configured steps round to the same number of positions).
    """
    res = (pan_resolution_deg, tilt_resolution_deg)
    coarse = AxisSteps(snap_step(coarse_step_deg, res[0]), snap_step(coarse_step_deg, res[1]))
    p_lo, p_hi = _snap_axis(*pan_deg, coarse.pan_deg, res[0])
    t_lo, t_hi = _snap_axis(*tilt_deg, coarse.tilt_deg, res[1])
    window = ScanWindow(p_lo, p_hi, t_lo, t_hi, coarse.pan_deg, coarse.tilt_deg)
    fine = tuple(AxisSteps(snap_step(s, res[0]), snap_step(s, res[1])) for s in fine_steps_deg)
    before, before_name, before_nominal = coarse, "the coarse step", coarse_step_deg
    for level, (step, nominal) in enumerate(zip(fine, fine_steps_deg, strict=True), start=1):
        for axis, r in (("pan", res[0]), ("tilt", res[1])):
            now, prev = getattr(step, f"{axis}_deg"), getattr(before, f"{axis}_deg")
            if now < prev - 1e-12:
                continue
            raise ValueError(
                f"on the {axis} axis ({r:g} deg per position) the level-{level} fine step "
                f"{nominal:g} deg and {before_name} {before_nominal:g} deg both become "
                f"{prev / r if r > 0 else prev:g} positions ({prev:.6g} deg): choose steps "
                "that differ by at least one position"
            )
        before, before_name, before_nominal = step, f"the level-{level} step", nominal
    return SessionGrid(pan_resolution_deg, tilt_resolution_deg, window, fine)


def step_notes(
    grid: SessionGrid,
    coarse_step_deg: float,
    fine_steps_deg: Sequence[float],
    tolerance: float = NOTE_TOLERANCE,
) -> list[str]:
    """What snapping changed by more than ``tolerance`` (a share of the step), in words."""
    named = [("coarse step", coarse_step_deg, grid.coarse_step)]
    named += [
        (f"level-{i} fine step", s, grid.fine_step(i))
        for i, s in enumerate(fine_steps_deg, start=1)
    ]
    notes = []
    for what, nominal, eff in named:
        for axis, value in (("pan", eff.pan_deg), ("tilt", eff.tilt_deg)):
            change = (value - nominal) / nominal
            if abs(change) > tolerance:
                notes.append(
                    f"the {what} {nominal:g} deg is {value:.6g} deg on the {axis} axis "
                    f"({change:+.1%}): the head moves in whole positions"
                )
    return notes
