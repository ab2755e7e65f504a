"""SIGKILL the controller at 20 seeded random moments of a session; resume completes each.

One ``sim-device`` process over a pty serves every run. Each kill lands when the session's
event log reaches a randomly drawn length (plus a random few milliseconds), i.e. anywhere in
connecting, coarse scanning, modelling, planning, the fine rasters or the merge. After every
kill each file in the session directory must parse whole, and ``selscan resume`` must produce
the uninterrupted run's merged model, array for array.

Five moments run by default; all 20 are marked ``slow`` (run with ``SELSCAN_SLOW=1`` or
``--run-slow``; CI runs them).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from emulator_fixtures import sim_device_process
from session_files import check_session_files

from selscan.cloud_io import read_cloud

pytestmark = pytest.mark.pty

KILLS = 20
DEFAULT_KILLS = 5
ARGS = ["--pan=-14:14", "--tilt=-10:10", "--coarse-step", "2", "--fine-step", "1.0",
        "--seed", "5"]  # fmt: skip


def controller(*args: str) -> list[str]:
    return [sys.executable, "-m", "controller", *args]


@pytest.fixture(scope="module")
def head() -> Iterator[str]:
    with sim_device_process("--scene", "figurine", "--listen", "pty", "--seed", "6") as (_, u):
        yield u[0]


@pytest.fixture(scope="module")
def reference(head: str, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    out = tmp_path_factory.mktemp("ref") / "session"
    done = subprocess.run(
        controller("run", "--device", head, *ARGS, "--out", str(out)),
        capture_output=True, text=True, timeout=240, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return out, len((out / "events.jsonl").read_text().splitlines())


def event_count(out: Path) -> int:
    try:
        return (out / "events.jsonl").read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


def kill_at(head: str, out: Path, events: int, extra_s: float) -> int:
    """Start ``selscan run``, SIGKILL it once the log has ``events`` lines; returns the count."""
    proc = subprocess.Popen(
        controller("run", "--device", head, *ARGS, "--out", str(out)),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while event_count(out) < events and proc.poll() is None:
            assert time.monotonic() < deadline, "the session never got there"
            time.sleep(0.002)
        time.sleep(extra_s)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    return event_count(out)


def moments() -> list[object]:
    params: list[object] = []
    for i in range(KILLS):
        marks = () if i < DEFAULT_KILLS else (pytest.mark.slow,)
        params.append(pytest.param(i, id=f"kill-{i:02d}", marks=marks))
    return params


@pytest.mark.parametrize("moment", moments())
def test_sigkill_at_a_random_moment_then_resume(
    head: str, reference: tuple[Path, int], tmp_path: Path, moment: int
) -> None:
    ref, ref_events = reference
    rng = np.random.default_rng([20261213, moment])
    events = int(rng.integers(1, ref_events))
    extra_s = float(rng.uniform(0.0, 0.03))
    out = tmp_path / "s"
    seen = kill_at(head, out, events, extra_s)
    assert (out / "manifest.json").is_file(), f"killed after {seen} events: no manifest"
    counts = check_session_files(out)
    assert counts.get("json", 0) >= 1
    resumed = subprocess.run(
        controller("resume", str(out), "--device", head),
        capture_output=True, text=True, timeout=240, check=False,
    )  # fmt: skip
    assert resumed.returncode == 0, f"killed at event {seen}: {resumed.stderr}"
    counts = check_session_files(out)
    assert counts.get("tmp", 0) == 0, "resume left temporary files behind"
    got, want = read_cloud(out / "merged.ply"), read_cloud(ref / "merged.ply")
    np.testing.assert_array_equal(got.points, want.points)
    assert got.attributes.keys() == want.attributes.keys()
    for key in got.attributes:
        np.testing.assert_array_equal(got.attributes[key], want.attributes[key], err_msg=key)
