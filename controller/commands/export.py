"""``selscan export DIR``: a session as E57, LAS 1.4, PLY, PCD or XYZ for the tools of the field."""

from __future__ import annotations

import argparse
from pathlib import Path

from controller.errors import CliError, SessionStorageError
from controller.exit_codes import ExitCode

FORMATS = ("e57", "las", "ply", "pcd", "xyz")  # controller.export.FORMATS, without importing it


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``export`` subcommand."""
    p = subparsers.add_parser(
        "export",
        help="write a session as E57 (every raster), LAS 1.4, PLY, PCD or XYZ (the merged model)",
        description=(
            "Read DIR (nothing in it is changed, and no lock is taken: a finished, interrupted "
            "or running session can be exported) and write one file. e57: one structured scan "
            "per raster (the coarse scan, then each fine window) with its row/column grid, "
            "intensity, an identity pose (the scanner frame: +Z along the beam at pan=tilt=0, "
            "+Y up, metres) and the session's metadata. las (1.4), ply, pcd, xyz: the merged "
            "model with its per-point level, roi_id, step, pan and tilt."
        ),
    )
    p.add_argument("session_dir", type=Path, metavar="DIR", help="the session directory")
    p.add_argument("--out", type=Path, required=True, metavar="FILE", help="the file to write")
    p.add_argument(
        "--format",
        choices=FORMATS,
        default=None,
        help="the format (default: from the extension of --out: .e57 .las .ply .pcd .xyz)",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument(
        "--ascii", action="store_true", help="ascii instead of binary PLY or PCD (larger, slower)"
    )
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Export and print what was written."""
    # lazy: the writers pull in numpy, laspy and libE57
    from controller.export import (
        ExportInputError,
        ExportOutputError,
        ExportUsageError,
        export_session,
    )

    try:
        result = export_session(
            args.session_dir, args.out, args.format, force=args.force, binary=not args.ascii
        )
    except ExportUsageError as err:
        raise CliError(str(err), ExitCode.USAGE) from err
    except ExportOutputError as err:
        raise CliError(str(err), ExitCode.STORAGE) from err
    except (ExportInputError, SessionStorageError) as err:
        raise CliError(str(err), ExitCode.INPUT) from err
    what = f"{result.scans} scans, " if result.format == "e57" else ""
    print(f"export   {result.path} ({result.format}, {what}{result.points} points)")
    print(f"session  {args.session_dir} (state {result.state})")
    for item in result.left_out:
        print(f"left out {item}")
    return int(ExitCode.OK)
