"""E57 (ASTM E2807): one structured scan per raster, written with pye57's libE57 binding.

Each raster (the coarse scan, then every fine window) becomes one ``data3D`` scan holding every
stored ray on its row/column grid: a ray with a return is a point (``cartesianInvalidState`` 0),
a ray without one keeps its beam direction (state 1, "direction only"), so readers see the
raster's full grid and its holes. Coordinates are 64-bit floats in the scanner frame (+Z along
the beam at pan = tilt = 0, +Y up, metres) and every scan's pose is the identity: all rasters
share the head's frame, and the beam offset is already in each point. Intensity is the stored
strength, an integer on the full scale ``0 .. 65535`` that ``intensityLimits`` declares.

pye57's own ``write_scan_raw`` stores single-precision coordinates and fixed descriptions, so
the nodes are built here with the same library: the file's ``guid`` and each scan's are derived
from the session (an export made twice names the same data the same), each scan names the head
(``sensorModel``, ``sensorSerialNumber``, ``sensorFirmwareVersion``) and the selscan version,
and the root carries the session's metadata (device, configuration, versions, state) as JSON in
the extension field ``selscan:session``.
"""

from __future__ import annotations

import json
import uuid
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from controller.export.source import RasterScan, SessionSource
from drivers.interface import STRENGTH_FULL_SCALE

EXTENSION_PREFIX = "selscan"
EXTENSION_URI = "https://github.com/selscan/selscan/e57/session/1"
_GPS_EPOCH = datetime(1980, 1, 6, tzinfo=UTC)
_GPS_LEAP_SECONDS = 18  # GPS time runs ahead of UTC by this since 2017
_SCAN_FIELDS = ("cartesianX", "cartesianY", "cartesianZ", "cartesianInvalidState")


def session_guid(manifest: dict[str, Any], root: Path) -> uuid.UUID:
    """A stable identity for the session: its creation time, head and directory name."""
    device = manifest.get("device") or {}
    seed = f"selscan-session:{manifest.get('created')}:{device.get('serial')}:{root.name}"
    return uuid.uuid5(uuid.NAMESPACE_URL, seed)


def session_metadata(source: SessionSource) -> dict[str, Any]:
    """What the file says about the session beyond its points."""
    m = source.manifest
    keys = ("format", "created", "state", "device", "config", "versions", "grid")
    return {k: m[k] for k in keys if k in m}


def write_e57(path: Path, source: SessionSource, scans: list[RasterScan]) -> None:
    """Write ``scans`` as one E57 file at ``path`` (a new file; the caller moves it in place).

    Raises
    ------
    OSError
        When libE57 cannot create or write the file.
    """
    from pye57 import libe57

    try:
        imf = libe57.ImageFile(str(path), "w")
    except libe57.E57Exception as err:
        raise OSError(f"libE57 cannot create {path}: {err}") from err
    try:
        guid = session_guid(source.manifest, source.store.root)
        _write_header(libe57, imf, source, guid)
        for scan in scans:
            _write_scan(libe57, imf, scan, source.manifest, guid)
        imf.close()
    except BaseException:
        imf.cancel()
        raise


def _gps_seconds(created: object) -> float:
    """An ISO timestamp as E57's GPS seconds (0.0 when it is missing or malformed)."""
    try:
        when = datetime.fromisoformat(str(created))
    except ValueError:
        return 0.0
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return (when - _GPS_EPOCH).total_seconds() + _GPS_LEAP_SECONDS


def _write_header(e57: Any, imf: Any, source: SessionSource, guid: uuid.UUID) -> None:
    root = imf.root()
    imf.extensionsAdd("", e57.E57_V1_0_URI)
    imf.extensionsAdd(EXTENSION_PREFIX, EXTENSION_URI)
    root.set("formatName", e57.StringNode(imf, "ASTM E57 3D Imaging Data File"))
    root.set("guid", e57.StringNode(imf, f"{{{guid}}}"))
    root.set("versionMajor", e57.IntegerNode(imf, e57.E57_FORMAT_MAJOR))
    root.set("versionMinor", e57.IntegerNode(imf, e57.E57_FORMAT_MINOR))
    root.set("e57LibraryVersion", e57.StringNode(imf, e57.E57_LIBRARY_ID))
    root.set("coordinateMetadata", e57.StringNode(imf, ""))
    created = e57.StructureNode(imf)
    created.set("dateTimeValue", e57.FloatNode(imf, _gps_seconds(source.manifest.get("created"))))
    created.set("isAtomicClockReferenced", e57.IntegerNode(imf, 0))
    root.set("creationDateTime", created)
    metadata = json.dumps(session_metadata(source), sort_keys=True, default=str)
    root.set(f"{EXTENSION_PREFIX}:session", e57.StringNode(imf, metadata))
    root.set("data3D", e57.VectorNode(imf, True))
    root.set("images2D", e57.VectorNode(imf, True))


def scan_description(scan: RasterScan) -> str:
    """One line naming the raster: which stage, its step and how many rays returned."""
    w = scan.data.window
    key = scan.key
    if key.is_coarse:
        what = "coarse scan" if key.window == 0 else f"coarse scan, second pass {key.window}"
        if w.by_columns:
            what += " (a probe column through a gap of the first pass's rows)"
    else:
        what = f"level {key.level} ROI {key.roi_id} window {key.window}"
    returned = int(scan.has_return.sum())
    return (
        f"selscan {what}: {w.n_rows} x {w.n_cols} rays at {w.pan_step_deg:.6g} x "
        f"{w.tilt_step_deg:.6g} deg (pan x tilt), {len(scan.data)} stored, {returned} returns"
    )


def _write_scan(
    e57: Any, imf: Any, scan: RasterScan, manifest: dict[str, Any], session: uuid.UUID
) -> None:
    device = manifest.get("device") or {}
    version = (manifest.get("versions") or {}).get("selscan", "?")
    node = e57.StructureNode(imf)
    node.set("guid", e57.StringNode(imf, f"{{{uuid.uuid5(session, scan.key.name)}}}"))
    node.set("name", e57.StringNode(imf, scan.key.name))
    node.set("description", e57.StringNode(imf, scan_description(scan)))
    for field, value in (
        ("sensorModel", device.get("model", "")),
        ("sensorSerialNumber", device.get("serial", "")),
        ("sensorFirmwareVersion", device.get("firmware", "")),
        ("sensorSoftwareVersion", f"selscan {version}"),
    ):
        node.set(field, e57.StringNode(imf, str(value)))
    node.set("pose", _identity_pose(e57, imf))
    node.set("indexBounds", _index_bounds(e57, imf, scan))
    limits = e57.StructureNode(imf)
    limits.set("intensityMinimum", e57.IntegerNode(imf, 0))
    limits.set("intensityMaximum", e57.IntegerNode(imf, STRENGTH_FULL_SCALE))
    node.set("intensityLimits", limits)
    node.set("cartesianBounds", _cartesian_bounds(e57, imf, scan))
    arrays = _point_arrays(scan)
    prototype = _prototype(e57, imf, scan)
    points = e57.CompressedVectorNode(imf, prototype, e57.VectorNode(imf, True))
    node.set("points", points)
    imf.root()["data3D"].append(node)
    buffers = e57.VectorSourceDestBuffer()
    for name, values in arrays.items():
        buffers.append(e57.SourceDestBuffer(imf, name, values, values.shape[0], True, False))
    writer = points.writer(buffers)
    writer.write(len(scan.data))
    writer.close()


def _identity_pose(e57: Any, imf: Any) -> Any:
    pose = e57.StructureNode(imf)
    rotation = e57.StructureNode(imf)
    for axis, value in zip("wxyz", (1.0, 0.0, 0.0, 0.0), strict=True):
        rotation.set(axis, e57.FloatNode(imf, value))
    translation = e57.StructureNode(imf)
    for axis in "xyz":
        translation.set(axis, e57.FloatNode(imf, 0.0))
    pose.set("rotation", rotation)
    pose.set("translation", translation)
    return pose


def _index_bounds(e57: Any, imf: Any, scan: RasterScan) -> Any:
    bounds = e57.StructureNode(imf)
    d = scan.data
    for name, values in (("row", d.row), ("column", d.col)):
        bounds.set(f"{name}Minimum", e57.IntegerNode(imf, int(values.min())))
        bounds.set(f"{name}Maximum", e57.IntegerNode(imf, int(values.max())))
    bounds.set("returnMinimum", e57.IntegerNode(imf, 0))
    bounds.set("returnMaximum", e57.IntegerNode(imf, 0))
    return bounds


def _cartesian_bounds(e57: Any, imf: Any, scan: RasterScan) -> Any:
    """The bounding box of the points with a return (the whole grid's directions if none)."""
    pts = scan.xyz[scan.has_return] if scan.has_return.any() else scan.xyz
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    bounds = e57.StructureNode(imf)
    for i, axis in enumerate("xyz"):
        bounds.set(f"{axis}Minimum", e57.FloatNode(imf, float(lo[i])))
        bounds.set(f"{axis}Maximum", e57.FloatNode(imf, float(hi[i])))
    return bounds


def _prototype(e57: Any, imf: Any, scan: RasterScan) -> Any:
    """One record's fields: float64 xyz, the invalid state, the grid indices, the intensity."""
    proto = e57.StructureNode(imf)
    for name in _SCAN_FIELDS[:3]:
        proto.set(name, e57.FloatNode(imf, 0.0, e57.E57_DOUBLE))
    proto.set(_SCAN_FIELDS[3], e57.IntegerNode(imf, 0, 0, 2))
    window = scan.data.window
    proto.set("rowIndex", e57.IntegerNode(imf, 0, 0, max(window.n_rows - 1, 0)))
    proto.set("columnIndex", e57.IntegerNode(imf, 0, 0, max(window.n_cols - 1, 0)))
    proto.set("intensity", e57.IntegerNode(imf, 0, 0, STRENGTH_FULL_SCALE))
    return proto


def _point_arrays(scan: RasterScan) -> dict[str, np.ndarray]:
    """The record arrays in the dtypes libE57's buffers take, contiguous."""
    d = scan.data
    return {
        "cartesianX": np.ascontiguousarray(scan.xyz[:, 0], dtype=np.float64),
        "cartesianY": np.ascontiguousarray(scan.xyz[:, 1], dtype=np.float64),
        "cartesianZ": np.ascontiguousarray(scan.xyz[:, 2], dtype=np.float64),
        "cartesianInvalidState": np.where(scan.has_return, 0, 1).astype(np.int8),
        "rowIndex": d.row.astype(np.uint16),
        "columnIndex": d.col.astype(np.uint16),
        "intensity": d.strength.astype(np.uint16),
    }
