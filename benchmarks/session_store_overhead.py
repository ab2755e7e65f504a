"""What crash safety costs: a raster consumed bare vs stored chunk by chunk (fsync per row).

Runs the same window on the in-process emulator (``scansim://``, noise on) three ways, side by
side in one process, and prints rays per second and the ratio to the bare raster:

- bare: iterate the driver's blocks and drop them;
- store: every block written as an atomic chunk file (temp + fsync + rename + dir fsync), as a
  session does;
- session: a whole ``start_session`` (coarse scan, GNG, ROIs, fine scans, merge), for scale.

    .venv/bin/python benchmarks/session_store_overhead.py [--step DEG] [--repeat N]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from controller.config import validate_config
from controller.session import driver_from_config, start_session
from controller.session_keys import RasterKey
from controller.store import SessionStore
from selscan.windows import ScanWindow
from sim_device.urlhandler import register_url_handler

URL = "scansim://?scene=door&seed=1"
PAN, TILT = (-22.0, 24.0), (-22.0, 22.0)


def bare(window: ScanWindow) -> float:
    driver = driver_from_config(validate_config({"driver": {"url": URL}}))
    with driver:
        start = time.perf_counter()
        n = sum(len(b) for b in driver.raster(window))
        return n / (time.perf_counter() - start)


def stored(window: ScanWindow, root: Path) -> float:
    driver = driver_from_config(validate_config({"driver": {"url": URL}}))
    store = SessionStore.create(root, {})
    store.begin_raster(RasterKey.COARSE, window)
    with driver:
        start = time.perf_counter()
        n = 0
        for block in driver.raster(window):
            store.write_chunk(RasterKey.COARSE, block)
            n += len(block)
        return n / (time.perf_counter() - start)


def session(root: Path) -> tuple[float, int]:
    config = validate_config(
        {"driver": {"url": URL}, "output": {"dir": str(root)},
         RasterKey.COARSE: {"pan_deg": list(PAN), "tilt_deg": list(TILT), "step_deg": 1.0},
         "fine": {"step_deg": 0.25}}
    )  # fmt: skip
    start = time.perf_counter()
    outcome = start_session(config)
    return time.perf_counter() - start, int(outcome.result["points_total"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=0.5, help="raster step, degrees")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    register_url_handler()
    window = ScanWindow.square(PAN, TILT, args.step)
    print(f"window {window.n_cols} x {window.n_rows} = {window.n_points} rays, door scene")
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            b = bare(window)
            s = stored(window, Path(tmp) / f"s{i}")
            print(f"run {i}: bare {b:,.0f} rays/s   stored {s:,.0f} rays/s   ratio {s / b:.3f}")
        seconds, points = session(Path(tmp) / "session")
        print(f"whole session (coarse 1 deg, fine 0.25 deg): {seconds:.2f} s wall, {points} points")


if __name__ == "__main__":
    main()
