"""How long the time-aware fine plan takes on the host, for levels of growing size.

A level of ``n`` random windows (3-40 x 1-30 fine poses, spread over a 3000 x 1500 grid, owned
by 50 regions) is planned by :func:`selscan.fine_sweeps.sweep_regions` for the emulated
PTU-D46 (top speed, factory acceleration, continuous serpentine, columns allowed). The head
waits while a session plans, so this is head time too.

Run ``python benchmarks/plan_speed.py`` (about a minute).
"""

from __future__ import annotations

import time

import numpy as np

from selscan.device_time import AxisTiming, HeadTiming
from selscan.fine_sweeps import sweep_regions
from selscan.planning import Plan, PlannedWindow
from selscan.sweep_plan import FineGrid

RES = 185.1428 / 3600
HEAD = HeadTiming(AxisTiming(2900, 2000, RES, 2900), AxisTiming(2900, 2000, RES, 2900))
GRID = FineGrid(0.0, 0.0, 2 * RES, 2 * RES)


def random_level(n: int, rng: np.random.Generator) -> Plan:
    """``n`` random windows of 50 regions."""
    windows = []
    for k in range(n):
        p, t = int(rng.integers(0, 3000)), int(rng.integers(0, 1500))
        w, h = int(rng.integers(3, 40)), int(rng.integers(1, 30))
        windows.append(PlannedWindow(k % 50, GRID.window((p, p + w, t, t + h))))
    return Plan(tuple(windows), tuple(range(50)))


def main() -> int:
    print("| windows | wanted poses | plan s (host) | shape chosen | model s of the level |")
    print("|---:|---:|---:|---|---:|")
    for n in (100, 400):
        plan = random_level(n, np.random.default_rng(0))
        started = time.perf_counter()
        swept = sweep_regions(plan, GRID, HEAD, 3, columns=True)
        elapsed = time.perf_counter() - started
        poses = sum(w.window.n_points for w in plan.windows)
        print(
            f"| {n} | {poses:,} | {elapsed:.2f} | {swept.sweep.shape} | "
            f"{swept.sweep.seconds:.1f} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
