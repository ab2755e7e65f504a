"""How a session's device seconds depend on the acceleration, measured on the emulator.

Runs the door session of issue 11 (``selscan run --pan=-22:24 --tilt=-22:22 --coarse-step 1
--fine-step 0.25``, default settings but ``[scan] mode`` and ``accel_deg_s2``) at each
acceleration, in stop-and-shoot and continuous serpentine mode at the top speed, beside the
dense raster of the same window at the fine step with the same settings (the head's clock,
``$CK``). Each session plans its fine level for the acceleration it runs at (the time-aware
plan). The emulator does not model a stalled motor: these are what the head would take if it
held the acceleration (README, "Scan modes").

Run ``python benchmarks/scan_accel.py`` (a few minutes).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from scan_time import ISSUE_COARSE, ISSUE_FINE, ISSUE_PAN, ISSUE_TILT

from controller.config import validate_config
from controller.session import start_session
from drivers.interface import CONTINUOUS, STOP_AND_SHOOT, ScanSettings
from drivers.serial_driver import SerialScannerDriver
from selscan.windows import ScanWindow
from sim_device.urlhandler import register_url_handler

URL = "scansim://?scene=door"
PAN, TILT, COARSE, FINE = ISSUE_PAN, ISSUE_TILT, ISSUE_COARSE, ISSUE_FINE  # the issue's door
ACCELS_POS_S2 = (2000, 5000, 10000, 20000, 50000, 100000)


def door_session(mode: str, accel_deg_s2: float) -> tuple[float, float]:
    """The door session's coarse and fine device seconds on the emulated head's clock."""
    with tempfile.TemporaryDirectory(prefix="selscan-accel-") as tmp:
        config = validate_config(
            {
                "driver": {"url": URL},
                "coarse": {"pan_deg": list(PAN), "tilt_deg": list(TILT), "step_deg": COARSE},
                "fine": {"step_deg": FINE},
                "scan": {"mode": mode, "accel_deg_s2": accel_deg_s2},
                "output": {"dir": str(Path(tmp) / "s")},
            }
        )
        outcome = start_session(config)
        if outcome.state != "done":
            raise RuntimeError(f"the door session ended {outcome.state}: {outcome.error}")
        total = float(outcome.result["device_seconds"])
        coarse = float(outcome.store.read_manifest()["stages"]["coarse"]["device_seconds"])
    return coarse, total - coarse


def dense_seconds(settings: ScanSettings) -> float:
    """The dense raster of the door window at the fine step, with ``settings``."""
    with SerialScannerDriver(URL) as driver:
        driver.set_scan(settings)
        before = driver.device_seconds()
        for _ in driver.raster(ScanWindow.square(PAN, TILT, FINE)):
            pass
        return driver.device_seconds() - before


def main() -> int:
    register_url_handler()
    with SerialScannerDriver(URL) as driver:
        info = driver.identify()
    if info.timing is None or info.motion_bounds is None:
        raise RuntimeError("the emulated head reports no timing")
    top = info.motion_bounds.top_speed_deg_s
    dpp = info.timing.pan.deg_per_pos
    print(
        "| acceleration, positions/s^2 (deg/s^2) | stop-and-shoot: coarse + fine = session s "
        "(dense s, share) | continuous serpentine: coarse + fine = session s (dense s, share) "
        "| continuous vs stop-and-shoot |"
    )
    print("|---|---:|---:|---:|")
    for accel in ACCELS_POS_S2:
        cells, totals = [], []
        for mode, serpentine in ((STOP_AND_SHOOT, False), (CONTINUOUS, True)):
            coarse, fine = door_session(mode, accel * dpp)
            dense = dense_seconds(ScanSettings(mode, serpentine, top, accel * dpp))
            total = coarse + fine
            share = 100 * total / dense
            cells.append(f"{coarse:.0f} + {fine:.0f} = {total:.0f} ({dense:.0f}, {share:.0f} %)")
            totals.append(total)
        label = f"{accel} ({accel * dpp:.0f})" + (", factory" if accel == 2000 else "")
        print(
            f"| {label} | {cells[0]} | {cells[1]} | {totals[0] / totals[1]:.1f}x faster |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
