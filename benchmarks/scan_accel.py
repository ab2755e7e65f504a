"""How a session's device seconds depend on the acceleration: the device-time model on a plan.

Runs the door session of issue 11 once on the emulator (``selscan run --pan=-22:24
--tilt=-22:22 --coarse-step 1 --fine-step 0.25``, default settings), reads its rasters back
(the snapped coarse window, the fine windows in scan order) and predicts, with
:func:`selscan.device_time.plan_time` fed the head's reported timing, the seconds of the same
plan at other accelerations (both axes), in stop-and-shoot and continuous serpentine mode at
the top speed. The emulator does not model a stalled motor: these are what the head would take
if it held the acceleration.

Run ``python benchmarks/scan_accel.py`` (about a minute).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from scan_time import stored_windows

from controller.config import validate_config
from controller.session import start_session
from controller.stage_time import timing_under
from drivers.interface import CONTINUOUS, STOP_AND_SHOOT, ScanSettings
from drivers.serial_driver import SerialScannerDriver
from selscan.device_time import plan_time
from selscan.windows import ScanWindow
from sim_device.urlhandler import register_url_handler

URL = "scansim://?scene=door"
ACCELS_POS_S2 = (2000, 5000, 10000, 20000, 50000, 100000)


def door_plan(mode: str = CONTINUOUS) -> tuple[list[ScanWindow], list[ScanWindow], float]:
    """The coarse window and the fine windows of the door session, as it scanned them, and
    its device seconds on the emulated head's clock (``mode``, the other settings default)."""
    with tempfile.TemporaryDirectory(prefix="selscan-accel-") as tmp:
        root = Path(tmp) / "s"
        config = validate_config(
            {
                "driver": {"url": URL},
                "coarse": {"pan_deg": [-22, 24], "tilt_deg": [-22, 22], "step_deg": 1.0},
                "fine": {"step_deg": 0.25},
                "scan": {"mode": mode},
                "output": {"dir": str(root)},
            }
        )
        outcome = start_session(config)
        if outcome.state != "done":
            raise RuntimeError(f"the door session ended {outcome.state}: {outcome.error}")
        coarse, fine = stored_windows(root)
    return [coarse], fine, float(outcome.result["device_seconds"])


def main() -> int:
    register_url_handler()
    coarse, fine, continuous_s = door_plan()
    _, stop_fine, stop_s = door_plan(STOP_AND_SHOOT)
    same = "the same" if stop_fine == fine else "another"
    print(
        f"door session, measured on the emulated head ($CK): stop-and-shoot {stop_s:.1f} s, "
        f"continuous serpentine {continuous_s:.1f} s ({stop_s / continuous_s:.1f}x faster; "
        f"{same} fine plan)"
    )
    with SerialScannerDriver(URL) as driver:
        info = driver.identify()
    if info.timing is None or info.motion_bounds is None:
        raise RuntimeError("the emulated head reports no timing")
    top = info.motion_bounds.top_speed_deg_s
    dpp = info.timing.pan.deg_per_pos
    print(
        "| acceleration, positions/s^2 (deg/s^2) | stop-and-shoot: coarse + fine s | "
        "continuous serpentine: coarse + fine s | continuous vs stop-and-shoot |"
    )
    print("|---|---:|---:|---:|")
    for accel in ACCELS_POS_S2:
        cells = []
        totals = []
        for mode, serpentine in ((STOP_AND_SHOOT, False), (CONTINUOUS, True)):
            settings = ScanSettings(mode, serpentine, top, accel * dpp)
            timing = timing_under(info.timing, settings)
            c = plan_time(coarse, timing, settings.mode_bits).seconds
            f = plan_time(fine, timing, settings.mode_bits, (0, 0)).seconds
            cells.append(f"{c:.0f} + {f:.0f} = {c + f:.0f}")
            totals.append(c + f)
        print(
            f"| {accel} ({accel * dpp:.0f}) | {cells[0]} | {cells[1]} | "
            f"{totals[0] / totals[1]:.1f}x faster |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
