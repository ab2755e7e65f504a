"""What a session writes besides measurements: clouds with their attributes, JSON forms."""

from __future__ import annotations

from collections.abc import Callable, Sequence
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
    }
