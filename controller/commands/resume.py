"""``selscan resume DIR``: continue an interrupted, aborted or failed session."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from controller.commands._help import LineKeepingHelpFormatter, exit_code_epilog
from controller.commands.ui import add_run_flags, live_starter


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``resume`` subcommand."""
    p = subparsers.add_parser(
        "resume",
        help="continue a session from its last completed row or ROI",
        description=(
            "Continue the session in DIR with its stored configuration: completed stages are "
            "loaded, a raster continues from its first missing row. The result equals an "
            "uninterrupted run's (same seed, same noise)."
        ),
        epilog=exit_code_epilog(),
        formatter_class=LineKeepingHelpFormatter,
    )
    p.add_argument("session_dir", type=Path, metavar="DIR", help="the session directory")
    p.add_argument("--device", metavar="URL", help="the device's URL now, if it changed")
    p.add_argument(
        "--rebuild",
        action="store_true",
        help="remake a done session's merged model (and any damaged model or plan) from its "
        "stored rasters, without the head",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    add_run_flags(p)
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Resume the session."""
    # lazy: the session stack (pydantic, numba, statemachine) costs ~1 s at start-up
    from controller.commands._session_cli import execute
    from controller.session import SessionOutcome, resume_session

    def starter(**kwargs: Any) -> SessionOutcome:
        return resume_session(
            args.session_dir, device_url=args.device, rebuild=args.rebuild, **kwargs
        )

    if args.ui is not None:
        return execute("resume", live_starter(starter, args.ui, args.ui_remote), args.json)
    return execute("resume", starter, args.json)
