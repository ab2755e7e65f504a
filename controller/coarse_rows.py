"""The coarse raster as the head shoots it: in continuous mode, its rows at the fine pan step.

A continuous row is one sweep whose time is its ramps and its span, not its shots (a coarse
row is ramp-bound long before the rangefinder's rate caps it), so a coarse row shot at the
first fine level's pan step costs what one at the coarse step does and measures ``k`` times
the poses. The session keeps every shot in the merged model; the strategies and the map still
read the coarse grid they were designed for (every ``k``-th column,
:meth:`selscan.scan_cloud.ScanCloud.every_nth_column`); and level 1's sweeps leave out the
poses those rows measured (:func:`selscan.fine_sweeps.plan_sweeps`, ``measured``).

``[coarse] dense_rows = true`` (the default) asks for it; it applies when the coarse stage
scans continuously, the fine pan step divides the coarse one, the device-time model prices the
denser raster within :data:`FREE_SHOTS` of the coarse one, and no ``[budget] points`` is set
(a points budget counts every ray, so the free shots would spend it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from controller.config import SessionConfig
from controller.stage_time import timing_under
from drivers.interface import CONTINUOUS, DeviceInfo, ScanSettings
from selscan.device_grid import SessionGrid
from selscan.device_time import HeadTiming, plan_time
from selscan.sweep_plan import FineGrid
from selscan.windows import ScanWindow

FREE_SHOTS = 0.01
"""How much longer (a share) the denser coarse raster may take by the model and still count as
free: its shots must not slow its rows."""


def _asked(config: SessionConfig, grid: SessionGrid, settings: ScanSettings) -> bool:
    """Whether the session wants dense rows and could have them: asked for, a continuous coarse
    stage, a fine level, and no points budget (which counts every ray fired, so free shots
    would still spend it)."""
    return bool(
        config.coarse.dense_rows
        and settings.mode == CONTINUOUS
        and grid.fine_steps
        and config.budget.points is None
    )


def dense_row_factor(
    config: SessionConfig,
    grid: SessionGrid,
    settings: ScanSettings,
    timing: HeadTiming | None,
) -> int:
    """``k``: the coarse rows are shot at ``1/k`` of the coarse pan step (1: at the coarse step).

    ``timing`` is the head's under the coarse stage's settings (None: no timing known, so the
    cost cannot be checked and the rows stay at the coarse step). Both rasters are priced from
    the rest pose, so the answer depends on the config and the head only.
    """
    if not _asked(config, grid, settings) or timing is None:
        return 1
    coarse = grid.coarse_window
    fine = grid.fine_steps[0].pan_deg
    ratio = coarse.pan_step_deg / fine
    k = round(ratio)
    if k < 2 or abs(ratio - k) > 1e-6:
        return 1
    dense = coarse_raster(grid, k)  # the very raster a session would shoot
    mode = settings.mode_bits
    coarse_s = plan_time([coarse], timing, mode).seconds
    dense_s = plan_time([dense], timing, mode).seconds
    return k if dense_s <= coarse_s * (1 + FREE_SHOTS) else 1


def dividing_note(config: SessionConfig, grid: SessionGrid, settings: ScanSettings) -> str | None:
    """What to tell an operator whose steps keep the coarse rows at the coarse step only
    because the fine pan step does not divide the coarse one (None otherwise)."""
    if not _asked(config, grid, settings):
        return None
    res = grid.pan_resolution_deg
    if res <= 0:
        return None
    coarse = round(grid.coarse_window.pan_step_deg / res)
    fine = round(grid.fine_steps[0].pan_deg / res)
    if fine <= 0 or coarse % fine == 0:
        return None
    k = max(2, round(coarse / fine))
    return (
        f"the fine pan step ({fine} positions) does not divide the coarse one ({coarse}), so "
        f"the coarse rows are shot at the coarse step: with a coarse step of {k * fine} "
        f"positions ({k * fine * res:.4g} deg) a continuous coarse scan would shoot them at the "
        "fine step at no cost in head time, and the fine level would skip those poses"
    )


def coarse_raster_on(
    config: SessionConfig, grid: SessionGrid, info: DeviceInfo, settings: ScanSettings
) -> tuple[ScanWindow, int]:
    """The coarse raster a session shoots on this head with the coarse stage's ``settings``,
    and its :func:`dense_row_factor`."""
    timing = None if info.timing is None else timing_under(info.timing, settings)
    factor = dense_row_factor(config, grid, settings, timing)
    return coarse_raster(grid, factor), factor


def coarse_raster(grid: SessionGrid, factor: int) -> ScanWindow:
    """The coarse window as the head shoots it: its pan step divided by ``factor``."""
    window = grid.coarse_window
    if factor == 1:
        return window
    return dataclasses.replace(window, pan_step_deg=window.pan_step_deg / factor)


def measured_poses(
    grid: SessionGrid, rasters: Sequence[ScanWindow], level: int
) -> npt.NDArray[np.int64]:
    """The poses of ``level``'s grid that the coarse ``rasters`` shot (none if they shot the
    coarse grid only, or at another step than this level's)."""
    step = grid.fine_step(level)
    origin = grid.origin
    on_grid = FineGrid(origin.pan_deg, origin.tilt_deg, step.pan_deg, step.tilt_deg)
    parts = [on_grid.poses_of(r) for r in rasters if np.isclose(r.pan_step_deg, step.pan_deg)]
    if not parts:
        return np.zeros((0, 2), dtype=np.int64)
    return np.concatenate(parts)
