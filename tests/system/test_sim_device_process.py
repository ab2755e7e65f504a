"""The ``sim-device`` process: startup line, serving a real pty and TCP, signals, scenes, export."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from emulator_fixtures import emulator, sim_device_process

from drivers.composite import CompositeScannerDriver
from drivers.errors import DeviceConnectionError, DeviceTimeoutError
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import Timeouts
from selscan.o3d import open3d
from selscan.windows import ScanWindow
from sim_device.cli import build_parser

SMALL = ScanWindow.square((-1.0, 1.0), (-1.0, 1.0), 0.5)


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sim_device", *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


@pytest.mark.pty
def test_pty_startup_line_then_a_raster_then_sigterm() -> None:
    with sim_device_process("--scene", "figurine", "--noise", "0") as (proc, lines):
        url = lines[0]
        assert url.startswith("/dev/pts/")
        before = os.stat(url)
        with SerialScannerDriver.from_url(url) as driver:
            assert driver.identify().model == "SELSCAN-H1"
            blocks = list(driver.raster(SMALL))
        assert sum(len(b) for b in blocks) == SMALL.n_points
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        assert proc.stderr is not None
        assert "Traceback" not in proc.stderr.read()
    assert _released(url, before), "the pty is released"


def _released(path: str, before: os.stat_result) -> bool:
    """The pty is gone (its number may already serve another process: a new node then)."""
    try:
        after = os.stat(path)
    except FileNotFoundError:
        return True
    return (after.st_ino, after.st_ctime_ns) != (before.st_ino, before.st_ctime_ns)


def test_tcp_startup_line_names_the_real_port_and_sigint_exits_cleanly() -> None:
    with sim_device_process("--scene", "figurine", "--listen", "tcp://127.0.0.1:0") as (
        proc,
        lines,
    ):
        url = lines[0]
        assert url.startswith("socket://127.0.0.1:")
        assert int(url.rsplit(":", 1)[1]) > 0
        with SerialScannerDriver.from_url(url) as driver:
            driver.move_to(0.5, 0.0)
            assert np.isfinite(driver.measure().range_m)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0


def test_link_drop_and_reconnect_to_the_same_process() -> None:
    """The driver reconnects by itself, or raises and a new connection resumes: no data lost."""
    args = ("--scene", "figurine", "--noise", "0", "--listen", "tcp://127.0.0.1:0")
    window = ScanWindow.square((-2.0, 2.0), (-2.0, 2.0), 0.25)
    fast = Timeouts(frame_margin_s=0.3, query_s=0.5, drain_max_s=1.0)
    with emulator("scansim", "figurine") as same_head_in_process:
        with SerialScannerDriver.from_url(same_head_in_process.url) as driver:
            reference = list(driver.raster(window))
    with sim_device_process(*args, "--link-drop-after-bytes", "1500") as (proc, lines):
        got = []
        try:
            with SerialScannerDriver.from_url(lines[0], timeouts=fast) as first:
                for block in first.raster(window):
                    got.append(block)
        except (DeviceConnectionError, DeviceTimeoutError):
            assert proc.poll() is None, "the emulator keeps running after the link drop"
            with SerialScannerDriver.from_url(lines[0], timeouts=fast) as second:
                got += list(second.raster(window, start_row=len(got)))
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        assert proc.stderr is not None
        log = proc.stderr.read()
    assert "cut by fault injection" in log
    assert log.count("client connected") >= 2
    assert len(got) == len(reference)
    for a, b in zip(reference, got, strict=True):
        assert np.array_equal(a.range_m, b.range_m, equal_nan=True)


def test_composite_against_the_two_device_process() -> None:
    with sim_device_process(
        "--scene",
        "figurine",
        "--listen",
        "tcp://127.0.0.1:0",
        "--rangefinder-listen",
        "tcp://127.0.0.1:0",
    ) as (_, lines):
        ptu_url, rf_url = lines
        with CompositeScannerDriver(ptu_url, rangefinder=rf_url, settle_s=0.0) as driver:
            assert "LW20" in driver.identify().model
            blocks = list(driver.raster(ScanWindow.square((0.0, 1.0), (0.0, 1.0), 1.0)))
    assert sum(len(b) for b in blocks) == 4
    assert np.isfinite(np.concatenate([b.range_m for b in blocks])).any()


def test_list_scenes() -> None:
    result = run("--list-scenes")
    assert result.returncode == 0
    names = [line.split()[0] for line in result.stdout.splitlines()]
    assert names == ["door", "chair", "figurine"]


def test_export_writes_the_ground_truth(tmp_path: Path) -> None:
    out = tmp_path / "figurine.ply"
    result = run("--scene", "figurine", "--export", str(out))
    assert result.returncode == 0, result.stderr
    mesh = open3d().io.read_triangle_mesh(str(out))
    assert len(mesh.triangles) > 1000


def test_place_auto_is_applied_printed_and_recorded(tmp_path: Path) -> None:
    out, record = tmp_path / "placed.ply", tmp_path / "placement.json"
    result = run(
        "--scene", "chair", "--place", "auto", "--size", "0.5", "--distance", "2.0",
        "--export", str(out), "--placement-json", str(record),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "transform" in result.stderr
    placement = json.loads(record.read_text())
    assert placement["diagonal_m"] == pytest.approx(0.5)
    mesh = open3d().io.read_triangle_mesh(str(out))
    lo, hi = np.asarray(mesh.get_min_bound()), np.asarray(mesh.get_max_bound())
    assert np.linalg.norm(hi - lo) == pytest.approx(0.5, rel=1e-4)
    assert (lo + hi)[2] / 2 == pytest.approx(2.0, abs=1e-6)


@pytest.mark.parametrize(
    ("content", "message"),
    [(None, "mesh"), (b"", "mesh"), (b"ply\nformat ascii 1.0\nend_header\n", "mesh")],
)
def test_bad_meshes_are_named(tmp_path: Path, content: bytes | None, message: str) -> None:
    path = tmp_path / "broken.ply"
    if content is not None:
        path.write_bytes(content)
    result = run("--mesh", str(path))
    assert result.returncode == 3
    assert str(path) in result.stderr
    assert message in result.stderr.lower()
    assert "Traceback" not in result.stderr


@pytest.mark.parametrize(
    "args",
    [
        ("--scene", "sofa"),
        ("--scene", "figurine", "--listen", "tcp://0.0.0.0:1"),
        ("--scene", "figurine", "--corrupt", "2"),
        ("--scene", "figurine", "--fail-command", "PP:x"),
        ("--scene", "figurine", "--fail-command", "LM"),
        ("--scene", "figurine", "--size", "1"),
        ("--scene", "figurine", "--place", "auto", "--size", "1"),
        ("--scene", "figurine", "--place", "auto", "--size", "1", "--distance", "0.2"),
        (),
    ],
)
def test_bad_options_are_usage_errors(args: tuple[str, ...]) -> None:
    start = time.monotonic()
    result = run(*args)
    assert result.returncode == 2
    assert result.stderr.startswith("sim-device: ")
    assert "Traceback" not in result.stderr
    assert time.monotonic() - start < 30


def test_help_documents_every_option() -> None:
    result = run("--help")
    assert result.returncode == 0
    for action in build_parser()._actions:
        for flag in action.option_strings:
            assert flag in result.stdout
