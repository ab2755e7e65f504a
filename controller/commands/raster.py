"""``selscan raster``: acquire one uniform pan/tilt raster into a PLY file.

The uniform scan users take by hand, and the baseline that selective scans are compared
against. The driver is chosen by name (``--driver``, default ``serial``) from the
``selscan.drivers`` entry points and opened on ``--device`` (any pyserial URL for the serial
driver). The PLY holds xyz in metres in the scanner frame (only shots with a return) and the
vertex properties ``range`` (m), ``strength``, ``pan`` and ``tilt`` (degrees).

If the device fails or the operator interrupts, the rows already received are still written,
and the message says which row to resume from (``--start-row``). An ``--out`` that cannot be
written is refused before the scanner is opened, so no acquisition is lost to it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from controller.commands._angles import min_max
from controller.errors import CliError
from controller.exit_codes import ExitCode
from drivers.errors import LimitError, ScannerError

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from drivers.interface import DeviceInfo, SampleBlock, ScannerDriver, ScanSettings
    from selscan.windows import ScanWindow


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``raster`` subcommand."""
    p = subparsers.add_parser(
        "raster",
        help="acquire one uniform pan/tilt raster window into a PLY",
        description=(
            "Scan the window --pan MIN:MAX x --tilt MIN:MAX (degrees) at --step degrees with "
            "the scanner on --device and write the returns as a PLY (xyz in metres, scanner "
            "frame; range, strength, pan, tilt as vertex properties). The step and the window "
            "are snapped to the head's motor positions, as in a session."
        ),
    )
    p.add_argument("--device", required=True, metavar="URL", help="device path or pyserial URL")
    p.add_argument("--driver", default="serial", metavar="NAME", help="driver (default serial)")
    p.add_argument(
        "--allow-import-path",
        action="store_true",
        help="let --driver be package.module:Class (imports and runs that code: trust it)",
    )
    p.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="driver option, repeatable (e.g. --option link_baud=460800)",
    )
    p.add_argument("--pan", required=True, metavar="MIN:MAX", help="pan range in degrees")
    p.add_argument("--tilt", required=True, metavar="MIN:MAX", help="tilt range in degrees")
    p.add_argument("--step", required=True, type=float, metavar="DEG", help="step in degrees")
    p.add_argument(
        "--mode",
        choices=("continuous", "stop-and-shoot"),
        help="raster mode (default: continuous serpentine at the head's top speed where it "
        "supports it, else stop-and-shoot; with --option mode=N and no --mode the driver's "
        "own mode bits stand)",
    )
    p.add_argument("--start-row", type=int, default=0, metavar="N", help="resume from row N")
    p.add_argument("--out", type=Path, metavar="FILE.ply", help="write the cloud here")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=handle)


def parse_range(text: str, what: str) -> tuple[float, float]:
    """``MIN:MAX`` in degrees."""
    try:
        low, high = min_max(text)
    except ValueError:
        raise CliError(f"--{what} must be MIN:MAX in degrees, e.g. --{what} -10:10") from None
    if not low <= high:
        raise CliError(f"--{what} {text}: MIN must not exceed MAX")
    return low, high


@dataclass
class Acquired:
    """What a raster brought back so far, and the window as the head scans it."""

    blocks: list[SampleBlock] = field(default_factory=list)
    device_seconds: float = 0.0
    window: ScanWindow | None = None
    info: DeviceInfo | None = None
    scan: ScanSettings | None = None

    @property
    def rays(self) -> int:
        """Shots fired."""
        return sum(len(b) for b in self.blocks)

    def next_row(self, start_row: int) -> int:
        """Where a resume would start."""
        return int(self.blocks[-1].row[0]) + 1 if self.blocks else start_row


def handle(args: argparse.Namespace) -> int:
    """Run ``selscan raster``."""
    # lazy, here and below: the drivers and selscan load numpy (~0.15 s at start-up)
    from drivers.registry import UnknownDriverError, create_driver, parse_option
    from selscan.windows import ScanWindow

    pan = parse_range(args.pan, "pan")
    tilt = parse_range(args.tilt, "tilt")
    if args.start_row < 0:
        raise CliError(f"--start-row {args.start_row}: a row number is 0 or more")
    if args.out is not None and args.out.suffix.lower() != ".ply":
        raise CliError(f"--out {args.out}: the raster is written as PLY; name it FILE.ply")
    if args.out is not None:
        check_writable(args.out, overwrite=args.force)
    try:
        request = ScanWindow.square(pan, tilt, args.step)
        options = dict(parse_option(text) for text in args.option)
        driver = create_driver(
            args.driver, args.device, options, allow_import_path=args.allow_import_path
        )
    except (UnknownDriverError, ValueError) as err:
        raise CliError(str(err)) from err
    acquired = Acquired()
    mode = args.mode.replace("-", "_") if args.mode else None
    keep_driver_mode = mode is None and "mode" in options
    try:
        _acquire(
            driver, request, args.start_row, acquired, None if keep_driver_mode else mode or ""
        )
    except LimitError as err:
        raise CliError(f"{err}") from err
    except (ScannerError, KeyboardInterrupt) as err:
        out = _write(args.out, acquired)
        row = acquired.next_row(args.start_row)
        saved = f"; {acquired.rays} rays saved to {out}" if out else ""
        rows = acquired.window.n_rows if acquired.window is not None else 0
        hint = f"; resume with --start-row {row}" if acquired.blocks and row < rows else ""
        if isinstance(err, KeyboardInterrupt):
            raise CliError(f"interrupted{saved}{hint}", ExitCode.ABORTED) from None
        raise CliError(f"{args.device}: {err}{saved}{hint}", ExitCode.DEVICE) from err
    out = _write(args.out, acquired)
    _report(args, acquired, out)
    return int(ExitCode.OK)


def check_writable(out: Path, *, overwrite: bool = False) -> None:
    """Refuse an ``--out`` that cannot be written, or exists, before anything is acquired.

    The cloud is written only after the raster, so a folder that is missing or read-only would
    otherwise cost the whole acquisition. Opening (and removing) a temporary file next to the
    target tests exactly what the atomic write will need. An existing file (another scan, the
    mesh ``sim-device --export`` wrote) is kept unless ``overwrite``.

    Raises
    ------
    controller.errors.CliError
        With exit code ``STORAGE`` (6), naming the path and the system error; ``USAGE`` (2)
        for an existing file without ``overwrite``.
    """
    hint = "choose a writable folder or create it first"
    if out.is_dir():
        raise CliError(f"cannot write {out}: it is a directory; name a FILE.ply", ExitCode.STORAGE)
    if out.exists() and not overwrite:
        raise CliError(
            f"--out {out} exists and is kept: choose another file, or add --force to overwrite it"
        )
    try:
        fd, name = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    except OSError as err:
        reason = err.strerror or str(err)
        raise CliError(f"cannot write {out}: {reason}; {hint}", ExitCode.STORAGE) from err
    os.close(fd)
    os.unlink(name)


def head_window(request: ScanWindow, info: DeviceInfo) -> ScanWindow:
    """``request`` snapped to the head's positions, exactly as a session snaps its coarse scan.

    The head stops only on whole positions, so a 0.25 deg step on a 0.0514 deg head is 5
    positions (0.2571 deg); unsnapped, the driver would keep the row and column counts at that
    step and scan past the window's far edge (see :mod:`selscan.device_grid`).
    """
    from selscan.device_grid import session_grid

    grid = session_grid(
        (request.pan_min_deg, request.pan_max_deg),
        (request.tilt_min_deg, request.tilt_max_deg),
        request.pan_step_deg,
        (),
        info.pan.resolution_deg,
        info.tilt.resolution_deg,
    )
    return grid.coarse_window


def _acquire(
    driver: ScannerDriver,
    request: ScanWindow,
    start_row: int,
    acquired: Acquired,
    mode: str | None = "",
) -> None:
    """Identify, set the scan mode (``mode`` None: the driver's own), raster the window.

    ``mode`` ``""`` is the default: what a session's ``[scan]`` defaults to on this head.
    """
    with driver:
        acquired.info = driver.identify()
        if mode is not None:
            acquired.scan = _scan_settings(acquired.info, mode or None)
            acquired.info = driver.set_scan(acquired.scan)
        window = acquired.window = head_window(request, acquired.info)
        if start_row >= window.n_rows:
            raise CliError(
                f"--start-row {start_row} is past the window's last row ({window.n_rows - 1}: "
                f"{window.n_rows} rows at the head's {window.tilt_step_deg:.6g} deg step); "
                "give a row from the message of the interrupted raster"
            )
        before = driver.device_seconds()
        try:
            for block in driver.raster(window, start_row=start_row):
                acquired.blocks.append(block)
        finally:
            try:
                acquired.device_seconds = driver.device_seconds() - before
            except Exception:  # the clock must not mask the raster's own error
                acquired.device_seconds = float("nan")


def _scan_settings(info: DeviceInfo, mode: str | None) -> ScanSettings:
    """A session's ``[scan]`` resolution for one stage with ``mode`` (None: the default)."""
    from controller.config import ScanLevelConfig, scan_settings
    from controller.errors import ConfigError

    try:
        return scan_settings(ScanLevelConfig.model_validate({"mode": mode}), info, key="--mode")
    except ConfigError as err:
        raise CliError(str(err).replace("--mode.mode", "--mode")) from err


def _points(
    acquired: Acquired,
) -> tuple[npt.NDArray[np.float64], dict[str, npt.NDArray[np.float64]]]:
    import numpy as np

    from selscan.geometry import points_from_polar

    def column(name: str) -> npt.NDArray[np.float64]:
        if not acquired.blocks:
            return np.zeros(0)
        return np.concatenate([getattr(b, name) for b in acquired.blocks]).astype(np.float64)

    pan, tilt, range_m = column("pan_deg"), column("tilt_deg"), column("range_m")
    offset = acquired.info.beam_offset_m if acquired.info else (0.0, 0.0, 0.0)
    keep = np.isfinite(range_m)
    xyz = points_from_polar(pan[keep], tilt[keep], range_m[keep], offset).reshape(-1, 3)
    attributes = {
        "range": range_m[keep],
        "strength": column("strength")[keep],
        "pan": pan[keep],
        "tilt": tilt[keep],
    }
    return xyz, attributes


def _write(out: Path | None, acquired: Acquired) -> Path | None:
    from selscan.cloud_io import write_cloud

    if out is None or not acquired.blocks:
        return None
    xyz, attributes = _points(acquired)
    try:
        write_cloud(out, xyz, attributes)
    except OSError as err:
        raise CliError(f"cannot write {out}: {err}", ExitCode.STORAGE) from err
    return out


def _report(args: argparse.Namespace, acquired: Acquired, out: Path | None) -> None:
    xyz, _ = _points(acquired)
    w = acquired.window
    summary: dict[str, object] = {
        "points": int(xyz.shape[0]),
        "rays": acquired.rays,
        "device_seconds": round(acquired.device_seconds, 6),
        "out": str(out) if out is not None else None,
    }
    if acquired.scan is not None:
        summary |= {"mode": acquired.scan.mode, "serpentine": acquired.scan.serpentine}
    if w is not None:  # the window as the head scanned it, after snapping
        summary |= {
            "pan_step_deg": w.pan_step_deg,
            "tilt_step_deg": w.tilt_step_deg,
            "pan_deg": [w.pan_min_deg, w.pan_max_deg],
            "tilt_deg": [w.tilt_min_deg, w.tilt_max_deg],
        }
    if args.json:
        print(json.dumps(summary))
        return
    where = f", written to {out}" if out else " (no --out: nothing written)"
    print(
        f"{summary['points']} points from {summary['rays']} rays in "
        f"{summary['device_seconds']} s of device time{where}",
        file=sys.stdout,
    )
    if w is not None and not math.isclose(w.pan_step_deg, args.step, rel_tol=1e-9):
        print(
            f"step {args.step:g} deg scanned at {w.pan_step_deg:.6g} deg (pan) / "
            f"{w.tilt_step_deg:.6g} deg (tilt), whole head positions",
            file=sys.stdout,
        )
