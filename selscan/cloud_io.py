"""Read and write (x, y, z) point clouds as PLY, PCD and XYZ/CSV/TXT, with per-point attributes.

A scan is more than its coordinates: the controller stores per-point ``range``, ``strength``,
``pan``, ``tilt``, ``level``, ``roi_id`` or ``step`` beside x, y, z, so every format here
carries extra scalar columns both ways (PLY vertex properties, PCD fields, named text columns).

Every malformed input raises :class:`CloudFormatError` (a ``ValueError``) whose message names
the file and the problem: a missing or unreadable file, an unknown format, rows with NaN or inf
coordinates (refused unless ``drop_nonfinite=True``), fewer than 3 points, or a row with the
wrong number of columns. Only the coordinates must be finite: an attribute such as ``range``
may hold ``inf`` for "no return".

Writing is atomic: the file is written beside its target and moved in place with
:func:`os.replace`, so a reader never sees half a cloud and an old file survives a failed write.

PCD ``ascii`` and ``binary`` are parsed here; ``binary_compressed`` (LZF) is read through
Open3D's tensor reader, which keeps the scalar fields. Open3D is imported only for that case, to
keep the CLI start fast. Coordinates are written as 8-byte floats so a round trip is exact; PCL
and ``open3d.t.io`` read such binary PCD files, but Open3D's legacy ``open3d.io.read_point_cloud``
returns zeros for 8-byte binary PCD fields (measured with Open3D 0.20): give that reader PLY or
ascii PCD.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

CLOUD_EXTENSIONS: tuple[str, ...] = (".ply", ".pcd", ".xyz", ".csv", ".txt")
MIN_POINTS = 3
_TEXT_EXTENSIONS = (".xyz", ".csv", ".txt")
_ATTRIBUTE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_XYZ = ("x", "y", "z")

PathLike = str | os.PathLike[str]
Attributes = Mapping[str, npt.ArrayLike]
_Columns = dict[str, npt.NDArray[np.generic]]


class CloudFormatError(ValueError):
    """A point cloud file that cannot be used; the message names the file and the problem."""

    def __init__(self, path: PathLike, problem: str) -> None:
        super().__init__(f"{os.fspath(path)}: {problem}")
        self.path = os.fspath(path)
        self.problem = problem


@dataclass(frozen=True)
class PointCloud:
    """A cloud read from a file.

    Attributes
    ----------
    points : (n, 3) float64
        Coordinates, all finite.
    attributes : dict of str to (n,) array
        Extra per-point scalars in file order, with the dtype the file stored.
    dropped_nonfinite : int
        Rows dropped because a coordinate was NaN or inf (only with ``drop_nonfinite=True``).
    """

    points: npt.NDArray[np.float64]
    attributes: dict[str, npt.NDArray[np.generic]] = field(default_factory=dict)
    dropped_nonfinite: int = 0

    def __len__(self) -> int:
        """Number of points."""
        return int(self.points.shape[0])


# --------------------------------------------------------------------------- public API


def read_cloud(path: PathLike, *, drop_nonfinite: bool = False) -> PointCloud:
    """Read a cloud from a ``.ply``, ``.pcd``, ``.xyz``, ``.csv`` or ``.txt`` file.

    Parameters
    ----------
    path
        The file; its extension (case-insensitive) picks the format.
    drop_nonfinite
        Drop rows whose coordinates hold NaN or inf and report how many in
        ``PointCloud.dropped_nonfinite``, instead of refusing the file.

    Raises
    ------
    CloudFormatError
        The file is missing, unreadable, of an unknown format or malformed, has non-finite
        coordinates (without ``drop_nonfinite``) or holds fewer than 3 points.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if not path.exists():
        raise CloudFormatError(path, "no such file; check the path")
    if path.is_dir():
        raise CloudFormatError(path, "is a directory, not a point cloud file")
    if ext not in CLOUD_EXTENSIONS:
        raise CloudFormatError(
            path,
            f"unknown point cloud format {ext or '(no extension)'!r}; "
            f"use one of {', '.join(CLOUD_EXTENSIONS)}",
        )
    try:
        if ext == ".ply":  # plyfile maps binary files into memory: no copy through bytes
            table = _read_ply(path)
        else:
            data = path.read_bytes()
            table = _read_pcd(path, data) if ext == ".pcd" else _read_text(path, data)
    except OSError as err:
        raise CloudFormatError(path, f"cannot be read: {err.strerror or err}") from err
    return _finish(path, table, drop_nonfinite)


def read_points(path: PathLike, *, drop_nonfinite: bool = False) -> npt.NDArray[np.float64]:
    """Read only the (n, 3) float64 coordinates of a cloud; see :func:`read_cloud`."""
    return read_cloud(path, drop_nonfinite=drop_nonfinite).points


def write_cloud(
    path: PathLike,
    points: npt.ArrayLike,
    attributes: Attributes | None = None,
    *,
    binary: bool = True,
) -> None:
    """Write a cloud atomically, in the format its extension names.

    Coordinates are stored as float64 so that a round trip is exact. Integer attributes keep
    an integer type (PLY has no 64-bit integers: int64 values are stored as int32 and must fit).

    Parameters
    ----------
    path
        Target file, ``.ply``, ``.pcd``, ``.xyz``, ``.csv`` or ``.txt``.
    points : (n, 3) float
        Coordinates.
    attributes
        Extra per-point scalars, each of length n, named like identifiers (not x, y or z).
    binary
        Binary PLY/PCD (the default) or ascii; text formats ignore it.

    Raises
    ------
    ValueError
        Bad shapes, names or attribute values, or an unknown extension.
    OSError
        The file cannot be written (the old file, if any, is left untouched).
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in CLOUD_EXTENSIONS:
        raise ValueError(
            f"{path}: unknown point cloud format {ext or '(no extension)'!r}; "
            f"use one of {', '.join(CLOUD_EXTENSIONS)}"
        )
    table = _build_table(points, attributes or {})
    if ext == ".ply":
        writer: Callable[[IO[bytes]], None] = lambda f: _write_ply(f, table, binary)  # noqa: E731
    elif ext == ".pcd":
        writer = lambda f: _write_pcd(f, table, binary)  # noqa: E731
    else:
        writer = lambda f: _write_text(f, table, "," if ext == ".csv" else " ")  # noqa: E731
    with atomic_open(path) as handle:
        writer(handle)


# --------------------------------------------------------------------------- shared helpers


# A parsed file before validation: column name -> (n,) array; x, y, z first. ``row_label``
# turns a 0-based row index into the place a user finds it ("line 7", "point 7").
@dataclass
class _Table:
    columns: _Columns
    row_label: Callable[[int], str] = lambda i: f"point {i + 1}"


def _finish(path: Path, table: _Table, drop_nonfinite: bool) -> PointCloud:
    missing = [c for c in _XYZ if c not in table.columns]
    if missing:
        raise CloudFormatError(path, f"has no {'/'.join(missing)} coordinate column")
    points = np.column_stack([np.asarray(table.columns[c], dtype=np.float64) for c in _XYZ])
    points = points.reshape(-1, 3)
    attributes = {k: np.asarray(v) for k, v in table.columns.items() if k not in _XYZ}
    bad = ~np.isfinite(points).all(axis=1)
    n_bad = int(bad.sum())
    if n_bad and not drop_nonfinite:
        first = table.row_label(int(np.flatnonzero(bad)[0]))
        raise CloudFormatError(
            path,
            f"{n_bad} row(s) with NaN or inf coordinates (first at {first}); "
            "remove them or pass drop_nonfinite=True (CLI: --drop-nonfinite) to drop them",
        )
    if n_bad:
        keep = ~bad
        points = points[keep]
        attributes = {k: v[keep] for k, v in attributes.items()}
    if points.shape[0] < MIN_POINTS:
        dropped = f" after dropping {n_bad} non-finite row(s)" if n_bad else ""
        raise CloudFormatError(
            path,
            f"holds {points.shape[0]} point(s){dropped}; a cloud needs at least {MIN_POINTS}",
        )
    return PointCloud(np.ascontiguousarray(points), attributes, n_bad)


def _build_table(points: npt.ArrayLike, attributes: Attributes) -> _Columns:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {pts.shape}")
    columns: _Columns = {c: pts[:, i] for i, c in enumerate(_XYZ)}
    for name, values in attributes.items():
        if not _ATTRIBUTE_NAME.match(name) or name.lower() in _XYZ:
            raise ValueError(f"attribute name {name!r} must be an identifier other than x, y and z")
        arr = np.asarray(values)
        if arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        if arr.shape != (pts.shape[0],):
            raise ValueError(
                f"attribute {name!r} has shape {arr.shape}, expected ({pts.shape[0]},)"
            )
        if arr.dtype.kind not in "iuf":
            raise ValueError(f"attribute {name!r} must be numeric, got dtype {arr.dtype}")
        columns[name] = arr
    return columns


@contextlib.contextmanager
def atomic_open(path: PathLike) -> Iterator[IO[bytes]]:
    """Open ``path`` for binary writing so that it appears complete or not at all.

    The data goes to a temporary file in the same directory, is flushed to disk, and then
    replaces ``path`` with :func:`os.replace`; on any error the temporary file is removed and
    an existing ``path`` is left untouched. The new file gets the mode an ordinary ``open``
    would give it (the old file's mode when replacing one).
    """
    target = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        os.chmod(tmp_name, _mode_for(target))
        with os.fdopen(fd, "wb") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp_name)
        raise


def _mode_for(target: Path) -> int:
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _storage_dtype(
    name: str, arr: npt.NDArray[np.generic], *, allow_64bit_int: bool
) -> np.dtype[Any]:
    """The on-disk dtype for a column: float64 coordinates; PLY lacks 64-bit integers."""
    kind, size = arr.dtype.kind, arr.dtype.itemsize
    if kind == "f":
        return np.dtype("<f8") if size >= 8 else np.dtype("<f4")
    if size < 8 or allow_64bit_int:
        return arr.dtype.newbyteorder("<")
    narrow = np.dtype("<i4") if kind == "i" else np.dtype("<u4")
    info = np.iinfo(narrow)
    if arr.size and (arr.min() < info.min or arr.max() > info.max):
        raise ValueError(f"attribute {name!r} does not fit in {narrow.name}, which PLY stores")
    return narrow


# --------------------------------------------------------------------------- PLY


def _read_ply(path: Path) -> _Table:
    import plyfile  # here, not at module level: only PLY needs it

    try:
        ply = plyfile.PlyData.read(str(path))
    except (plyfile.PlyParseError, ValueError, EOFError, IndexError, UnicodeDecodeError) as err:
        raise CloudFormatError(path, f"is not a valid PLY file: {err}") from err
    if "vertex" not in ply:
        raise CloudFormatError(path, "PLY file has no 'vertex' element")
    vertices = ply["vertex"].data
    columns: _Columns = {}
    for name in vertices.dtype.names or ():
        column = vertices[name]
        if column.dtype == object:  # a list property such as vertex_indices: not a scalar
            continue
        columns[name] = np.array(column, dtype=column.dtype.newbyteorder("="))
    return _Table(columns)


def _write_ply(handle: IO[bytes], columns: _Columns, binary: bool) -> None:
    import plyfile

    dtype = [(k, _storage_dtype(k, v, allow_64bit_int=False)) for k, v in columns.items()]
    n = columns["x"].shape[0]
    table = np.zeros(n, dtype=dtype)
    for name, values in columns.items():
        table[name] = values
    element = plyfile.PlyElement.describe(table, "vertex")
    ply = plyfile.PlyData([element], text=not binary, byte_order="<")
    if binary:
        ply.write(handle)
        return
    # plyfile's own ascii writer formats row by row through numpy (minutes per million
    # points); its header plus our row formatter gives the same file much faster.
    handle.write((ply.header + "\n").encode("ascii"))
    _write_rows(handle, {k: table[k] for k in columns}, " ")


# --------------------------------------------------------------------------- PCD

_PCD_TYPES = {"F": "f", "I": "i", "U": "u"}
_PCD_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT")


def _read_pcd(path: Path, data: bytes) -> _Table:
    header, header_lines, body = _split_pcd_header(path, data)
    fields, dtype, n_points, encoding = _pcd_layout(path, header)
    if encoding == "binary_compressed":
        return _read_pcd_with_open3d(path, fields, n_points)
    label: Callable[[int], str] = _point_label
    if encoding == "ascii":
        rows = _numeric_rows(path, body, first_line=header_lines + 1, allow_header=False)
        records = _pcd_ascii_records(path, rows.values, fields, dtype, n_points)
        label = rows.label
    else:
        need = n_points * dtype.itemsize
        if len(body) < need:
            raise CloudFormatError(
                path,
                f"PCD binary data is truncated: POINTS {n_points} need {need} bytes, "
                f"found {len(body)}",
            )
        records = np.frombuffer(body, dtype=dtype, count=n_points)
    columns = {
        name: np.array(records[name], dtype=records[name].dtype.newbyteorder("="))
        for name in fields
        if records[name].ndim == 1 and not name.startswith("_")
    }
    return _Table(columns, label)


def _split_pcd_header(path: Path, data: bytes) -> tuple[dict[str, list[str]], int, bytes]:
    header: dict[str, list[str]] = {}
    offset = 0
    n_lines = 0
    while offset < len(data):
        end = data.find(b"\n", offset)
        end = len(data) if end < 0 else end
        raw = data[offset:end]
        offset = end + 1
        n_lines += 1
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError as err:
            raise CloudFormatError(path, f"PCD header line {n_lines} is not ascii text") from err
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        header[key.upper()] = values
        if key.upper() == "DATA":
            return header, n_lines, data[offset:]
    raise CloudFormatError(path, "is not a valid PCD file: no DATA line in the header")


def _pcd_layout(
    path: Path, header: dict[str, list[str]]
) -> tuple[list[str], np.dtype[np.void], int, str]:
    missing = [k for k in ("FIELDS", "SIZE", "TYPE") if k not in header]
    if missing:
        raise CloudFormatError(path, f"PCD header lacks {', '.join(missing)}")
    fields = header["FIELDS"]
    sizes, types = header["SIZE"], header["TYPE"]
    counts = header.get("COUNT", ["1"] * len(fields))
    if not len(fields) == len(sizes) == len(types) == len(counts):
        raise CloudFormatError(path, "PCD header FIELDS, SIZE, TYPE and COUNT differ in length")
    try:
        items = []
        for name, size, kind, count in zip(fields, sizes, types, counts, strict=True):
            base = np.dtype(f"<{_PCD_TYPES[kind.upper()]}{int(size)}")
            items.append((name, base, (int(count),)) if int(count) > 1 else (name, base))
        dtype = np.dtype(items)
        width = int(header.get("WIDTH", ["0"])[0])
        height = int(header.get("HEIGHT", ["1"])[0])
        n_points = int(header.get("POINTS", [str(width * height)])[0])
    except (KeyError, ValueError, TypeError) as err:
        raise CloudFormatError(path, f"PCD header is malformed: {err}") from err
    encoding = header["DATA"][0].lower() if header["DATA"] else ""
    if encoding not in ("ascii", "binary", "binary_compressed"):
        raise CloudFormatError(
            path, f"PCD DATA {encoding!r} is unknown; expected ascii, binary or binary_compressed"
        )
    return fields, dtype, n_points, encoding


def _read_pcd_with_open3d(path: Path, fields: list[str], n_points: int) -> _Table:
    """Read LZF-compressed PCD through Open3D's tensor reader, which keeps the extra fields."""
    from selscan.o3d import open3d

    cloud = open3d().t.io.read_point_cloud(str(path), format="pcd")
    point = cloud.point
    if "positions" not in point or point["positions"].shape[0] != n_points:
        raise CloudFormatError(
            path, f"Open3D could not decode this binary_compressed PCD (POINTS {n_points})"
        )
    positions = point["positions"].numpy().astype(np.float64)
    columns: _Columns = {c: positions[:, i] for i, c in enumerate(_XYZ)}
    for name in fields:
        if name not in _XYZ and name in point and point[name].numpy().shape[1:] in ((), (1,)):
            columns[name] = point[name].numpy().reshape(-1)
    return _Table(columns)


def _write_pcd(handle: IO[bytes], columns: _Columns, binary: bool) -> None:
    dtypes = [_storage_dtype(k, v, allow_64bit_int=True) for k, v in columns.items()]
    n = columns["x"].shape[0]
    kinds = {"f": "F", "i": "I", "u": "U"}
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(columns)}\n"
        f"SIZE {' '.join(str(d.itemsize) for d in dtypes)}\n"
        f"TYPE {' '.join(kinds[d.kind] for d in dtypes)}\n"
        f"COUNT {' '.join('1' for _ in dtypes)}\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n"
        f"DATA {'binary' if binary else 'ascii'}\n"
    )
    handle.write(header.encode("ascii"))
    if binary:
        table = np.zeros(n, dtype=list(zip(columns, dtypes, strict=True)))
        for name, values in columns.items():
            table[name] = values
        handle.write(table.tobytes())
    else:
        _write_rows(handle, columns, " ")


# --------------------------------------------------------------------------- XYZ / CSV / TXT


@dataclass(frozen=True)
class _Rows:
    values: npt.NDArray[np.float64]  # (n, width)
    names: list[str] | None  # from a header line, if there was one
    line_numbers: list[int]

    def label(self, i: int) -> str:
        return f"line {self.line_numbers[i]}"


def _point_label(i: int) -> str:
    return f"point {i + 1}"


def _read_text(path: Path, data: bytes) -> _Table:
    rows = _numeric_rows(path, data, first_line=1, allow_header=True)
    width = rows.values.shape[1]
    names = rows.names
    if names is None:
        names = [*_XYZ, *(f"col{i}" for i in range(3, width))]
    elif all(c in [n.lower() for n in names] for c in _XYZ):
        names = [n.lower() if n.lower() in _XYZ else n for n in names]
    else:  # a header without x, y, z names: the first three columns are the coordinates
        names = [*_XYZ, *names[3:]]
    return _Table({name: rows.values[:, i] for i, name in enumerate(names)}, rows.label)


def _numeric_rows(path: Path, data: bytes, *, first_line: int, allow_header: bool) -> _Rows:
    """Parse comma or whitespace separated numbers, skipping blank and ``#`` comment lines."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise CloudFormatError(path, f"is not a text file (byte {err.start} is not UTF-8)") from err
    numbered = [
        (i + first_line, line.strip())
        for i, line in enumerate(text.splitlines())
        if line.strip() and not line.lstrip().startswith(("#", "//"))
    ]
    delimiter = "," if numbered and "," in numbered[0][1] else None
    names = _header_names(numbered[0][1], delimiter) if numbered and allow_header else None
    if names is not None:
        numbered = numbered[1:]
    line_numbers = [n for n, _ in numbered]
    lines = [s for _, s in numbered]
    values = _loadtxt(path, lines, line_numbers, delimiter, len(names) if names else None)
    return _Rows(values, names, line_numbers)


def _pcd_ascii_records(
    path: Path,
    values: npt.NDArray[np.float64],
    fields: list[str],
    dtype: np.dtype[np.void],
    n_points: int,
) -> npt.NDArray[np.void]:
    counts = [int(np.prod(dtype[f].shape)) if dtype[f].shape else 1 for f in fields]
    if values.shape[0] and values.shape[1] != sum(counts):
        raise CloudFormatError(
            path, f"PCD rows hold {values.shape[1]} values, but FIELDS need {sum(counts)}"
        )
    if values.shape[0] != n_points:
        raise CloudFormatError(
            path, f"PCD header says POINTS {n_points}, but the file holds {values.shape[0]} rows"
        )
    records = np.zeros(n_points, dtype=dtype)
    col = 0
    for name, count in zip(fields, counts, strict=True):
        records[name] = values[:, col : col + count].reshape(records[name].shape)
        col += count
    return records


def _header_names(line: str, delimiter: str | None) -> list[str] | None:
    tokens = [t.strip().strip("\"'") for t in line.split(delimiter)]
    try:
        [float(t) for t in tokens]
    except ValueError:
        return tokens
    return None


def _loadtxt(
    path: Path, lines: list[str], line_numbers: list[int], delimiter: str | None, width: int | None
) -> npt.NDArray[np.float64]:
    if not lines:
        return np.zeros((0, width or 3))
    expected = width or len(lines[0].split(delimiter))
    if expected < 3:
        where = "the header" if width else f"line {line_numbers[0]}"
        raise CloudFormatError(path, f"{where} has {expected} column(s); x, y, z need 3")
    try:
        values: npt.NDArray[np.float64] | None = np.loadtxt(
            lines, delimiter=delimiter, dtype=np.float64, ndmin=2
        )
    except ValueError:
        values = None
    if values is not None and values.shape[1] == expected:
        return values
    for number, line in zip(line_numbers, lines, strict=True):
        tokens = line.split(delimiter)
        if len(tokens) != expected:
            raise CloudFormatError(
                path, f"line {number} has {len(tokens)} column(s), expected {expected}"
            )
        for token in tokens:
            try:
                float(token)
            except ValueError:
                raise CloudFormatError(
                    path, f"line {number}: {token.strip()!r} is not a number"
                ) from None
    raise CloudFormatError(path, "could not parse the numeric rows")  # pragma: no cover


def _write_text(handle: IO[bytes], columns: _Columns, delimiter: str) -> None:
    if delimiter == "," or len(columns) > 3:
        handle.write((delimiter.join(columns) + "\n").encode("ascii"))
    _write_rows(handle, columns, delimiter)


def _write_rows(handle: IO[bytes], columns: _Columns, delimiter: str) -> None:
    # One %-format per row over Python scalars: about 4x faster than numpy.savetxt.
    fmt = delimiter.join("%d" if v.dtype.kind in "iu" else "%.17g" for v in columns.values())
    rows = zip(*(v.tolist() for v in columns.values()), strict=True)
    text = "\n".join(map(fmt.__mod__, rows))
    handle.write((text + "\n" if text else "").encode("ascii"))
