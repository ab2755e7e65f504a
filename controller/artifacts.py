"""What a session writes besides measurements: clouds with their attributes, JSON forms."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np
import numpy.typing as npt

from drivers.interface import DeviceInfo
from selscan.merge import MergedModel, merge_clouds
from selscan.planning import AngularLimits
from selscan.scan_cloud import ScanCloud


def limits_of(info: DeviceInfo) -> AngularLimits:
    """Planning limits from the identified device (half a position of slack)."""
    return AngularLimits(
        info.pan.min_deg,
        info.pan.max_deg,
        info.tilt.min_deg,
        info.tilt.max_deg,
        slack_deg=0.5 * min(info.pan.resolution_deg, info.tilt.resolution_deg),
    )


def model_attributes(merged: MergedModel) -> dict[str, npt.NDArray[Any]]:
    """The per-point attributes written with the merged model."""
    return {
        "level": merged.level.astype(np.int32),
        "roi_id": merged.roi_id.astype(np.int32),
        "step": merged.step_deg.astype(np.float64),
        "pan": merged.pan_deg,
        "tilt": merged.tilt_deg,
    }


def write_stage_cloud(writer: Callable[..., None], path: Any, parts: Sequence[ScanCloud]) -> None:
    """Write a stage's own cloud (all its points with a return), if it has enough of them."""
    model = merge_clouds(parts, "keep")
    if len(model) >= 3:
        writer(path, model.points, model_attributes(model))


def device_to_dict(info: DeviceInfo) -> dict[str, Any]:
    """JSON form of the device identity."""
    return {
        "model": info.model,
        "serial": info.serial,
        "firmware": info.firmware,
        "protocol_version": info.protocol_version,
        "pan": {
            "min_deg": info.pan.min_deg,
            "max_deg": info.pan.max_deg,
            "resolution_deg": info.pan.resolution_deg,
        },
        "tilt": {
            "min_deg": info.tilt.min_deg,
            "max_deg": info.tilt.max_deg,
            "resolution_deg": info.tilt.resolution_deg,
        },
        "extra": dict(info.extra),
        "beam_offset_m": [float(v) for v in info.beam_offset_m],
        # What [scan] was checked against, so a rebuild without the head checks it the same.
        "scan_modes": list(info.scan_modes),
        "scans_columns": info.scans_columns,
        "motion_bounds": None if info.motion_bounds is None else asdict(info.motion_bounds),
        # What a time-aware plan was priced on, so a plan made again offline is the same.
        "timing": None if info.timing is None else asdict(info.timing),
    }


def beam_offset_of(manifest: dict[str, Any]) -> tuple[float, float, float]:
    """The beam offset a session turned polar samples into points with (metres).

    It is the identified device's (the manifest's ``device`` entry). Sessions recorded before
    the device described it kept it only as the driver option ``beam_offset_m``, which the
    driver reported back unchanged, so that is the fallback; then no offset.
    """
    device = manifest.get("device")
    options = ((manifest.get("config") or {}).get("driver") or {}).get("options") or {}
    for source in (device if isinstance(device, dict) else {}, options):
        offset = source.get("beam_offset_m")
        if (
            isinstance(offset, list)
            and len(offset) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in offset)
        ):
            return (float(offset[0]), float(offset[1]), float(offset[2]))
    return (0.0, 0.0, 0.0)
