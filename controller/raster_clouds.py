"""Stored rasters as one cloud: what a session models and selects on, and the report draws.

Kept apart from :mod:`controller.modelling` (which trains maps, and so loads the compiled GNG
kernels) so that a reader of a session, such as the report, builds the same cloud cheaply.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from controller.store import RasterData
from selscan.device_grid import AxisSteps
from selscan.gap_probes import unseen
from selscan.geometry import points_from_polar
from selscan.scan_cloud import ScanCloud


def scan_cloud(
    data: Sequence[RasterData], step: AxisSteps, beam_offset_m: tuple[float, float, float]
) -> ScanCloud:
    """The cloud of one source: its rasters' samples in order, with their points (metres)."""
    pan = np.concatenate([d.pan_deg for d in data]) if data else np.zeros(0)
    tilt = np.concatenate([d.tilt_deg for d in data]) if data else np.zeros(0)
    rng = np.concatenate([d.range_m for d in data]) if data else np.zeros(0)
    points = points_from_polar(pan, tilt, rng, beam_offset_m).reshape(-1, 3)
    return ScanCloud(step.pan_deg, pan, tilt, rng, points, step.tilt_deg)


def coarse_cloud(
    data: Sequence[RasterData], step: AxisSteps, beam_offset_m: tuple[float, float, float]
) -> ScanCloud:
    """The coarse stage's cloud of rows: its one raster as shot, or its two passes' row
    rasters in raster order (by tilt, then pan), as one pass would hold them, so the map trains
    as on one pass (:meth:`~selscan.scan_cloud.ScanCloud.in_raster_order`). Probe columns
    (:func:`probe_cloud`) are left out: they are not on the coarse grid."""
    rows = [d for d in data if not d.window.by_columns]
    cloud = scan_cloud(rows, step, beam_offset_m)
    return cloud.in_raster_order() if len(rows) > 1 else cloud


def probe_cloud(
    data: Sequence[RasterData], beam_offset_m: tuple[float, float, float]
) -> ScanCloud | None:
    """The coarse stage's probe columns (:mod:`selscan.gap_probes`) as one cloud, less the
    shots where they cross a row the stage shot (those poses are the rows'), or None."""
    probes = [d for d in data if d.window.by_columns]
    if not probes:
        return None
    step = AxisSteps(probes[0].window.pan_step_deg, probes[0].window.tilt_step_deg)
    return scan_cloud(probes, step, beam_offset_m).subset(_off_the_rows(data))


def coarse_returns(data: Sequence[RasterData]) -> int:
    """The coarse stage's points: its rows' returns and its probe columns' off the rows, as
    :func:`coarse_cloud` and :func:`probe_cloud` hold them."""
    rows = sum(int(np.isfinite(d.range_m).sum()) for d in data if not d.window.by_columns)
    probes = [d for d in data if d.window.by_columns]
    if not probes:
        return rows
    rng = np.concatenate([d.range_m for d in probes])
    return rows + int(np.isfinite(rng[_off_the_rows(data)]).sum())


def _off_the_rows(data: Sequence[RasterData]) -> npt.NDArray[np.bool_]:
    """Per shot of the probe columns among ``data``, in order: whether no row shot its pose."""
    probes = [d for d in data if d.window.by_columns]
    rows = [d for d in data if not d.window.by_columns]

    def poses(part: list[RasterData]) -> tuple[npt.NDArray[np.float64], ...]:
        pan = np.concatenate([d.pan_deg for d in part]) if part else np.zeros(0)
        tilt = np.concatenate([d.tilt_deg for d in part]) if part else np.zeros(0)
        return pan, tilt

    return unseen(*poses(probes), *poses(rows))
