"""One export: check the output, read the session, write the format, move the file in place."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, get_args

from controller.export.errors import ExportInputError, ExportOutputError, ExportUsageError
from controller.export.output import check_output, staged_output
from controller.export.source import SessionSource

Format = Literal["e57", "las", "ply", "pcd", "xyz"]
FORMATS: tuple[str, ...] = get_args(Format)
# What each format's files end in; xyz is any of cloud_io's text clouds (.csv is comma separated)
EXTENSIONS: dict[str, tuple[str, ...]] = {
    "e57": (".e57",),
    "las": (".las",),
    "ply": (".ply",),
    "pcd": (".pcd",),
    "xyz": (".xyz", ".txt", ".csv"),
}


@dataclass(frozen=True)
class ExportResult:
    """What was written: the file, its format, how many points and scans, what was left out."""

    path: Path
    format: str
    points: int
    scans: int
    state: str
    left_out: list[str] = field(default_factory=list)


def format_for(out: Path, fmt: str | None) -> str:
    """The format to write: ``fmt``, or the one ``out``'s extension names.

    Raises
    ------
    ExportUsageError
        When the extension names no format, or another one than ``fmt``.
    """
    suffix = out.suffix.lower()
    named = next((f for f, exts in EXTENSIONS.items() if suffix in exts), None)
    if fmt is None:
        if named is None:
            raise ExportUsageError(
                f"--out {out}: cannot tell the format from {suffix or 'no extension'!r}; "
                f"add --format ({'|'.join(FORMATS)})"
            )
        return named
    if fmt not in EXTENSIONS:
        raise ExportUsageError(f"--format {fmt}: not one of {', '.join(FORMATS)}")
    if named != fmt:
        raise ExportUsageError(
            f"--out {out} does not end in {' or '.join(EXTENSIONS[fmt])}, the extension of "
            f"--format {fmt}: name the file accordingly"
        )
    return fmt


def export_session(
    session_dir: Path,
    out: Path,
    fmt: str | None = None,
    *,
    force: bool = False,
    binary: bool = True,
) -> ExportResult:
    """Write the session at ``session_dir`` to ``out`` in ``fmt`` (default: from the extension).

    E57 holds every raster, one scan each; the other formats hold the merged model with its
    per-point attributes. ``binary`` picks binary or ascii PLY and PCD. The session is only read.

    Raises
    ------
    ExportUsageError
        A format the extension contradicts, or an existing ``out`` without ``force``.
    ExportInputError
        Not a session, a damaged model, no merged model (all but E57), no raster (E57).
    ExportOutputError
        ``out`` cannot be written; an existing file is left as it was.
    """
    out = Path(out)
    fmt = format_for(out, fmt)
    if not binary and fmt not in ("ply", "pcd"):
        raise ExportUsageError(f"--ascii is for ply and pcd; {fmt} has one encoding: drop it")
    check_output(out, force=force)
    source = SessionSource.open(Path(session_dir))
    if fmt == "e57":
        return _export_e57(source, out)
    cloud = source.merged()
    try:
        if fmt == "las":
            from controller.export.las import write_las

            with staged_output(out) as tmp:
                write_las(tmp, cloud, source.manifest)
        else:
            from selscan.cloud_io import write_cloud

            write_cloud(out, cloud.points, cloud.attributes, binary=binary)
    except OSError as err:
        raise ExportOutputError(f"cannot write {out}: {err.strerror or err}") from err
    return ExportResult(out, fmt, len(cloud), 1, source.state, source.left_out)


def _export_e57(source: SessionSource, out: Path) -> ExportResult:
    from controller.export.e57 import write_e57

    scans = source.rasters()
    if not scans:
        root = source.store.root
        raise ExportInputError(
            f"{root}: no raster stored yet (state {source.state!r}); run or resume the session "
            f"first: `selscan resume {root}`"
        )
    try:
        with staged_output(out) as tmp:
            write_e57(tmp, source, scans)
    except OSError as err:
        if isinstance(err, ExportOutputError):
            raise
        raise ExportOutputError(f"cannot write {out}: {err.strerror or err}") from err
    points = sum(int(s.has_return.sum()) for s in scans)
    return ExportResult(out, "e57", points, len(scans), source.state, source.left_out)
