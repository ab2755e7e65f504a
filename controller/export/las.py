"""LAS 1.4 (point format 6) of the merged model, written with laspy.

Coordinates are stored as integers at a 0.1 mm scale (LAS always scales), so a point moves by
at most 0.05 mm; the offset is the model's centre rounded to the millimetre. Every stored
attribute of the merged model (``level``, ``roi_id``, ``step``, ``pan``, ``tilt``) is an
"extra bytes" dimension of its own type, described in the file's extra-bytes VLR so that any
LAS 1.4 reader (PDAL, CloudCompare, lidR) names it.
"""

from __future__ import annotations

from datetime import date, datetime
from pathlib import Path
from typing import Any

import numpy as np

from selscan.cloud_io import PointCloud

SCALE_M = 1e-4  # 0.1 mm
POINT_FORMAT = 6  # the LAS 1.4 base format: xyz, intensity, returns, classification, GPS time
_DESCRIPTIONS = {
    "level": "0 coarse, L fine level L",
    "roi_id": "ROI id, -1 coarse",
    "step": "raster step, degrees",
    "pan": "pan angle, degrees",
    "tilt": "tilt angle, degrees",
}


def write_las(path: Path, cloud: PointCloud, manifest: dict[str, Any]) -> None:
    """Write the merged model as LAS 1.4 at ``path``.

    Raises
    ------
    OSError
        When the file cannot be written.
    """
    import laspy

    header = laspy.LasHeader(point_format=POINT_FORMAT, version="1.4")
    header.scales = np.full(3, SCALE_M)
    lo, hi = cloud.points.min(axis=0), cloud.points.max(axis=0)
    header.offsets = np.round((lo + hi) / 2, 3)
    header.system_identifier = _ascii(str((manifest.get("device") or {}).get("model", "")), 32)
    version = (manifest.get("versions") or {}).get("selscan", "?")
    header.generating_software = _ascii(f"selscan {version}", 32)
    header.creation_date = _created(manifest.get("created")) or header.creation_date
    header.add_extra_dims(
        [
            laspy.ExtraBytesParams(
                name=name, type=_las_type(values), description=_DESCRIPTIONS.get(name, "")
            )
            for name, values in cloud.attributes.items()
        ]
    )
    las = laspy.LasData(header)
    las.x, las.y, las.z = cloud.points[:, 0], cloud.points[:, 1], cloud.points[:, 2]
    for name, values in cloud.attributes.items():
        las[name] = values.astype(_las_type(values), copy=False)
    las.write(str(path))


def _las_type(values: np.ndarray) -> np.dtype[Any]:
    """int32 for integer attributes, float64 otherwise (the extra-bytes types LAS 1.4 has)."""
    return np.dtype(np.int32) if np.issubdtype(values.dtype, np.integer) else np.dtype(np.float64)


def _created(created: object) -> date | None:
    """The session's creation day (so an export made again is the same file), or None."""
    try:
        return datetime.fromisoformat(str(created)).date()
    except ValueError:
        return None


def _ascii(text: str, size: int) -> str:
    """A header string: ASCII, at most ``size`` bytes (LAS header fields are fixed-width)."""
    return text.encode("ascii", "replace").decode("ascii")[:size]
