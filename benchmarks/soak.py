"""Soak: long simulated scanning with faults on; memory stays bounded, no descriptor leaks.

Runs whole selscan sessions back to back in one process against the in-process emulator
(``scansim://``) with link faults switched on (byte corruption, dropped replies and frames,
a link cut per session), until at least ``--windows`` fine windows (the rasters the ROIs are
planned into) have been scanned. Each session's
merged model is checked against a fault-free reference run of the same seed (it must be
equal). Prints, per session, the ROIs, retries and the process's resident memory and open
file descriptors, then the figures at the start (after the first, warm-up session) and at
the end.

    .venv/bin/python benchmarks/soak.py                 # 400 fine windows
    .venv/bin/python benchmarks/soak.py --windows 60    # a short run
    .venv/bin/python benchmarks/soak.py --one-session   # one long session, hundreds of ROIs

``--one-session`` runs a single long session instead: the paper's ROI rule (which finds many
small regions) over two levels, so that one session plans and scans hundreds of ROIs under the
same faults, with memory and descriptors read before and after it.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from controller.config import SessionConfig, validate_config
from controller.session import start_session
from controller.store import SessionStore
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import Timeouts
from selscan.cloud_io import read_cloud
from sim_device.urlhandler import register_url_handler
from sim_device.urlhandler.protocol_scansim import release

FAST = Timeouts(frame_margin_s=0.3, query_s=0.5, drain_max_s=1.0, reconnect_s=5.0)
FAULTS = "corrupt=0.0001&drop=0.002&link_drop_after_bytes=20000"


def rss_mb() -> float:
    """Resident set size now (MiB), from /proc."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (MiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def open_fds() -> int:
    """File descriptors this process holds open."""
    return len(os.listdir("/proc/self/fd"))


def config(out: Path, url: str, seed: int) -> SessionConfig:
    return validate_config(
        {
            "seed": seed,
            "driver": {"url": url},
            "coarse": {"pan_deg": [-24.0, 24.0], "tilt_deg": [-21.0, 21.0], "step_deg": 2.0},
            "fine": {"step_deg": 0.5},
            "roi": {"margin_deg": 0.5},
            "retry": {"max_attempts": 6, "backoff_s": 0.0},
            "output": {"dir": str(out)},
        }
    )


BUILT: list[SerialScannerDriver] = []


def factory(cfg: SessionConfig) -> SerialScannerDriver:
    BUILT.append(SerialScannerDriver(cfg.driver.url, timeouts=FAST))
    return BUILT[-1]


def recoveries() -> int:
    """Raster resumes and link reconnects the drivers of the last session made."""
    count = sum(d.resumes + d.reconnects for d in BUILT)
    BUILT.clear()
    return count


def same_model(a: Path, b: Path) -> bool:
    ca, cb = read_cloud(SessionStore(a).merged_path), read_cloud(SessionStore(b).merged_path)
    return np.array_equal(ca.points, cb.points) and all(
        np.array_equal(ca.attributes[k], cb.attributes[k]) for k in ca.attributes
    )


def fine_windows(session_dir: Path) -> int:
    """How many fine windows the session scanned (its fine rasters, as the store lists them)."""
    return sum(not key.is_coarse for key in SessionStore(session_dir).rasters())


def session(work: Path, i: int, faults: str) -> tuple[Path, int, int, int, float]:
    """Run session ``i``: its directory, ROIs, fine windows, recoveries, wall seconds.

    Recoveries count the session's retries and its drivers' raster resumes and reconnects.
    """
    name = f"soak-{i}-{'f' if faults else 'clean'}"
    url = f"scansim://{name}?scene=door&seed=3&noise=0.5,100" + (f"&{faults}" if faults else "")
    out = work / name
    start = time.perf_counter()
    try:
        outcome = start_session(config(out, url, seed=5), driver_factory=factory)
    finally:
        release(name)
    if outcome.state != "done":
        raise SystemExit(f"session {i} ended {outcome.state}: {outcome.error}")
    retries = sum(1 for e in SessionStore(out).read_events() if e["kind"] == "retry")
    retries += recoveries()
    windows = fine_windows(out)
    return out, int(outcome.result["rois"]), windows, retries, time.perf_counter() - start


def one_long_session(levels: int) -> int:
    """One session with hundreds of ROIs under faults; memory and descriptors around it."""
    work = Path(tempfile.mkdtemp(prefix="selscan-soak-"))
    name = "soak-long"
    url = f"scansim://{name}?scene=door&seed=3&noise=0.5,100&{FAULTS}"
    cfg = config(work / name, url, seed=5).model_dump()
    cfg["levels"] = levels
    cfg["coarse"]["step_deg"] = 0.8
    cfg["roi"] = {"strategy": "paper", "options": {"min_nodes": 2}, "margin_deg": 0.5}
    session(work, 0, "")  # warm-up: open3d, the scene and the compiled kernels load here
    recoveries()
    start_rss, start_fds = rss_mb(), open_fds()
    began = time.perf_counter()
    try:
        outcome = start_session(validate_config(cfg), driver_factory=factory)
    finally:
        release(name)
    try:
        if outcome.state != "done":
            print(f"the session ended {outcome.state}: {outcome.error}", file=sys.stderr)
            return 1
        windows = fine_windows(work / name)
        print(f"one session, {levels} levels: {outcome.result['rois']} ROIs in {windows} fine "
              f"windows, {outcome.result['points_total']} points, {recoveries()} recoveries, "
              f"wall {time.perf_counter() - began:.1f} s")  # fmt: skip
        print(f"RSS before {start_rss:.1f} MiB, after {rss_mb():.1f} MiB, "
              f"peak {peak_rss_mb():.1f} MiB")  # fmt: skip
        print(f"open file descriptors before {start_fds}, after {open_fds()}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--windows", type=int, default=400, help="stop after this many fine-scanned windows"
    )
    parser.add_argument(
        "--one-session", action="store_true", help="one long session with hundreds of ROIs"
    )
    parser.add_argument("--levels", type=int, default=2, help="levels of --one-session")
    args = parser.parse_args(argv)
    register_url_handler()
    if args.one_session:
        return one_long_session(args.levels)
    work = Path(tempfile.mkdtemp(prefix="selscan-soak-"))
    try:
        reference, _, _, _, _ = session(work, 0, "")
        print(f"{'session':>7} {'ROIs':>5} {'windows':>7} {'total':>6} {'recover':>7} "
              f"{'wall s':>7} {'RSS MiB':>8} {'fds':>4}  model")  # fmt: skip
        total = rois_total = sessions = 0
        start_rss = start_fds = 0.0
        rss_trace: list[float] = []
        began = time.perf_counter()
        while total < args.windows:
            sessions += 1
            out, rois, windows, retries, wall = session(work, sessions, FAULTS)
            total += windows
            rois_total += rois
            equal = same_model(out, reference)
            shutil.rmtree(out)  # keep the disk flat; memory and descriptors are what we watch
            rss, fds = rss_mb(), open_fds()
            rss_trace.append(rss)
            if sessions == 1:
                start_rss, start_fds = rss, fds
            verdict = "equal" if equal else "DIFFERENT"
            print(f"{sessions:>7} {rois:>5} {windows:>7} {total:>6} {retries:>7} {wall:>7.2f} "
                  f"{rss:>8.1f} {fds:>4}  {verdict}", flush=True)  # fmt: skip
            if not equal:
                print("a session under faults gave another model", file=sys.stderr)
                return 1
        elapsed = time.perf_counter() - began
        print()
        print(f"sessions {sessions}, ROIs {rois_total} in {total} fine-scanned windows, "
              f"wall {elapsed:.1f} s")  # fmt: skip
        growth = rss_trace[-1] - start_rss
        print(f"RSS after the first session {start_rss:.1f} MiB, at the end {rss_trace[-1]:.1f} "
              f"MiB (growth {growth:+.1f} MiB); peak {peak_rss_mb():.1f} MiB")  # fmt: skip
        half = rss_trace[len(rss_trace) // 2 :]
        print(f"RSS over the second half: min {min(half):.1f}, max {max(half):.1f} MiB")
        print(f"open file descriptors after the first session {start_fds:.0f}, at the end "
              f"{open_fds()}")  # fmt: skip
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
