"""``selscan run``: a complete selective scanning session from a config file and flags."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from controller.commands._angles import min_max
from controller.commands._help import LineKeepingHelpFormatter, exit_code_epilog
from controller.commands.ui import add_run_flags, live_starter


def _range(text: str) -> tuple[float, float]:
    try:
        return min_max(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected MIN:MAX in degrees, e.g. -20:20; got {text!r}"
        ) from None


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``run`` subcommand."""
    p = subparsers.add_parser(
        "run",
        help="run a selective scanning session (coarse scan, GNG, ROIs, fine scans, merge)",
        description=(
            "Run a complete session and write it to its own directory. Flags override the "
            "config file. Ctrl-C once pauses at the next safe point, twice aborts; an aborted "
            "or failed session continues with `selscan resume DIR`."
        ),
        epilog=exit_code_epilog(),
        formatter_class=LineKeepingHelpFormatter,
    )
    p.add_argument("--config", type=Path, metavar="FILE", help="session TOML file")
    p.add_argument("--driver", metavar="NAME", help="driver name (default: serial)")
    p.add_argument(
        "--allow-import-path",
        action="store_true",
        help="let the driver be package.module:Class (imports and runs that code: trust it)",
    )
    p.add_argument("--device", metavar="URL", help="device path or pyserial URL")
    p.add_argument("--pan", type=_range, metavar="MIN:MAX", help="coarse pan window, degrees")
    p.add_argument("--tilt", type=_range, metavar="MIN:MAX", help="coarse tilt window, degrees")
    p.add_argument("--coarse-step", type=float, metavar="DEG", help="coarse raster step")
    p.add_argument("--fine-step", type=float, metavar="DEG", help="first fine level's step")
    p.add_argument("--levels", type=int, metavar="N", help="fine levels (default 1)")
    p.add_argument("--seed", type=int, metavar="S", help="seed of the GNG training")
    p.add_argument("--out", metavar="DIR", help="session directory (must not exist yet)")
    p.add_argument(
        "--mode",
        choices=("continuous", "stop-and-shoot"),
        help="raster mode of every stage (default: continuous serpentine where the head "
        "supports it, else stop-and-shoot; [scan] in the config)",
    )
    p.add_argument(
        "--max-device-seconds",
        type=float,
        metavar="S",
        help="device-time budget: refuse any stage whose estimate exceeds what is left",
    )
    p.add_argument(
        "--yes",
        action="store_true",
        help="run a coarse stage estimated over 4 device hours (refused without it)",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="connect, identify the head, plan and estimate the coarse stage, print it; no move",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    add_run_flags(p)
    p.set_defaults(handler=handle)


def overrides_from(args: argparse.Namespace) -> dict[str, object]:
    """The dotted config keys the flags set."""
    return {
        "driver.name": args.driver,
        "driver.url": args.device,
        "driver.allow_import_path": True if args.allow_import_path else None,
        "coarse.pan_deg": list(args.pan) if args.pan else None,
        "coarse.tilt_deg": list(args.tilt) if args.tilt else None,
        "coarse.step_deg": args.coarse_step,
        "fine.step_deg": args.fine_step,
        "levels": args.levels,
        "seed": args.seed,
        "output.dir": args.out,
        "scan.mode": args.mode.replace("-", "_") if args.mode else None,
        "budget.device_seconds": args.max_device_seconds,
        "budget.confirm_long_coarse": True if args.yes else None,
    }


def handle(args: argparse.Namespace) -> int:
    """Load the config, then run the session."""
    # lazy: the session stack (pydantic, numba, statemachine) costs ~1 s at start-up
    from controller.commands._session_cli import EstimatePrinter, execute
    from controller.config import load_config
    from controller.session import SessionOutcome, start_session

    if args.dry_run:
        return dry_run(args)

    def starter(**kwargs: Any) -> SessionOutcome:
        config = load_config(args.config, overrides_from(args))
        listeners = [*kwargs.pop("listeners", ()), EstimatePrinter("run")]
        return start_session(config, listeners=listeners, **kwargs)

    if args.ui is not None:
        return execute("run", live_starter(starter, args.ui, args.ui_remote), args.json)
    return execute("run", starter, args.json)


def dry_run(args: argparse.Namespace) -> int:
    """Connect, identify, plan and estimate the coarse stage, print it; nothing moves.

    Exits 0 with the estimate; ``refused`` says what the budget or the 4-hour guard would
    say of it (the real run would exit 2).
    """
    from controller.coarse_passes import (
        estimated_before,
        first_pass_of,
        rows_between_of,
        second_pass_cues,
    )
    from controller.coarse_rows import coarse_raster_on
    from controller.config import check_against_device, load_config
    from controller.errors import CliError, ConfigError
    from controller.exit_codes import ExitCode
    from controller.session import driver_from_config
    from controller.stage_time import check_stage, estimate_stage, session_scans
    from drivers.errors import ScannerError

    try:
        config = load_config(args.config, overrides_from(args))
        driver = driver_from_config(config)
        with driver:
            info = driver.identify()
            grid = check_against_device(config, info)
    except ConfigError as err:
        raise CliError(str(err)) from err
    except ScannerError as err:
        raise CliError(f"{config.driver.url}: {err}", ExitCode.DEVICE) from err
    settings = session_scans(config, info)["coarse"]
    window, _ = coarse_raster_on(config, grid, info, settings)
    first, note = first_pass_of(config, window, info.timing is not None)
    cues = second_pass_cues(config)
    windows, detail = estimated_before(window, first, config.coarse.probe_gaps, cues)
    estimate = estimate_stage("coarse", windows, info, settings, detail=detail)
    refused = None
    try:
        check_stage(estimate, config, 0.0)
    except ConfigError as err:
        refused = str(err)
    if args.json:
        print(
            json.dumps(
                {
                    "coarse_rays": estimate.rays,
                    "coarse_device_seconds_estimate": estimate.to_dict()["device_seconds_estimate"],
                    "coarse_passes": 1 if first is None else 2,
                    "rows_between": None if first is None else rows_between_of(cues),
                    "note": note,
                    **estimate.settings.to_dict(),
                    "device": info.model,
                    "refused": refused,
                }
            )
        )
    else:
        print(f"{info.model}: {estimate.describe()}")
        if note:
            print(f"note: {note}")
        if refused:
            print(f"a run would refuse it: {refused}")
    return int(ExitCode.OK)
