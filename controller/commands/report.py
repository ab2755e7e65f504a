"""``selscan report DIR``: the session's figures (after the paper's Figs. 2-5) in one HTML page."""

from __future__ import annotations

import argparse
from pathlib import Path

from controller.errors import CliError, SessionStorageError
from controller.exit_codes import ExitCode


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``report`` subcommand."""
    p = subparsers.add_parser(
        "report",
        help="render a session's figures and numbers into one self-contained report.html",
        description=(
            "Read DIR (nothing in it is changed) and write report.html, with the figures "
            "embedded, plus one PNG per figure: the coarse cloud, the GNG map, its high-density "
            "areas, the regions of interest and the merged model coloured by level. Works on "
            "unfinished sessions too: stages not reached yet are named as missing."
        ),
    )
    p.add_argument("session_dir", type=Path, metavar="DIR", help="the session directory")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="OUTDIR",
        help="where to write report.html and the PNGs (default: DIR/report)",
    )
    p.add_argument(
        "--renderer",
        choices=("auto", "open3d", "matplotlib"),
        default="auto",
        help="auto: Open3D offscreen when it works here, else matplotlib (default)",
    )
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Write the report and print where it is."""
    # lazy: the report pulls in numpy and the renderers (open3d/matplotlib)
    from controller.report import (
        RendererUnavailable,
        ReportInputError,
        ReportOutputError,
        write_report,
    )

    try:
        report = write_report(args.session_dir, args.out, args.renderer)
    except ReportInputError as err:
        raise CliError(str(err), ExitCode.INPUT) from err
    except ReportOutputError as err:
        raise CliError(str(err), ExitCode.STORAGE) from err
    except RendererUnavailable as err:
        raise CliError(str(err), ExitCode.USAGE) from err
    except SessionStorageError as err:
        raise CliError(str(err), ExitCode.INPUT) from err
    print(f"report   {report.html}")
    print(f"figures  {len(report.figures)} PNG ({', '.join(p.name for p in report.figures)})")
    print(f"renderer {report.renderer}")
    for item in report.missing:
        print(f"missing  {item}")
    return int(ExitCode.OK)
