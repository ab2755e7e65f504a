"""Whole sessions under every fault the emulator injects: they complete, or stop and resume.

Each test names the outcome it expects and checks it:

- **completes**: the session ends ``done`` and its merged model is array-equal to the
  fault-free session's (same seed, same noise): no point lost, none duplicated, none changed;
- **stops, then resumes**: once the retry budget is spent the session ends ``failed`` with a
  message naming the fault, keeps what it acquired, and ``resume_session`` on a healthy head
  completes it with the fault-free model.

The in-process emulator (``scansim://``) runs the matrix in seconds; ``test_cli_session_*``
run ``selscan run`` against a ``sim-device`` process over a real pty.
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from emulator_fixtures import sim_device_process

from controller.config import SessionConfig, validate_config
from controller.exit_codes import ExitCode
from controller.session import SessionOutcome, resume_session, start_session
from controller.store import SessionStore
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import Timeouts
from selscan.cloud_io import read_cloud
from selscan.windows import ScanWindow
from sim_device.link import Outgoing
from sim_device.urlhandler import register_url_handler
from sim_device.urlhandler.protocol_scansim import open_link, release

register_url_handler()

PAN, TILT = (-14.0, 14.0), (-10.0, 10.0)  # the figurine, 15 x 11 coarse rays
FAST = Timeouts(frame_margin_s=0.3, query_s=0.5, drain_max_s=1.0, reconnect_s=5.0)


def url(query: str = "", name: str = "") -> str:
    return f"scansim://{name}?scene=figurine&seed=3&noise=0.5,100" + (f"&{query}" if query else "")


def config(out: Path, device: str, **retry: Any) -> SessionConfig:
    return validate_config(
        {
            "seed": 5,
            "driver": {"url": device},
            "coarse": {"pan_deg": list(PAN), "tilt_deg": list(TILT), "step_deg": 2.0},
            "fine": {"step_deg": 1.0},
            "roi": {"margin_deg": 0.5},
            "retry": {"max_attempts": 4, "backoff_s": 0.0, **retry},
            "output": {"dir": str(out)},
        }
    )


class Drivers:
    """Builds serial drivers with test timeouts and keeps them, to read their counters."""

    def __init__(self, timeouts: Timeouts = FAST) -> None:
        self.timeouts = timeouts
        self.built: list[SerialScannerDriver] = []

    def __call__(self, cfg: SessionConfig) -> SerialScannerDriver:
        self.built.append(SerialScannerDriver(cfg.driver.url, timeouts=self.timeouts))
        return self.built[-1]

    @property
    def recoveries(self) -> int:
        return sum(d.resumes + d.reconnects for d in self.built)


def merged(session: Path) -> dict[str, np.ndarray]:
    cloud = read_cloud(session / "merged.ply")
    return {"xyz": cloud.points, **cloud.attributes}


def assert_same_model(got: Path, want: Path) -> None:
    a, b = merged(got), merged(want)
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    rows = np.stack([a["pan"], a["tilt"], a["level"]], axis=1)
    assert len(np.unique(rows, axis=0)) == len(rows), "a point was stored twice"


def events(session: Path) -> list[dict[str, Any]]:
    return SessionStore(session).read_events()


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "session"
    outcome = start_session(config(out, url()), driver_factory=Drivers())
    assert outcome.state == "done", outcome.error
    return out


def run(out: Path, device: str, drivers: Drivers, **retry: Any) -> SessionOutcome:
    return start_session(config(out, device, **retry), driver_factory=drivers)


# ----------------------------------------------------------------- completes


@pytest.mark.parametrize(
    "fault",
    [
        pytest.param("corrupt=0.0001", id="corrupt-1e-4"),
        pytest.param("corrupt=0.001", id="corrupt-1e-3"),
        pytest.param("drop=0.01", id="drop-1pct"),
    ],
)
def test_link_noise_completes_with_the_fault_free_model(
    reference: Path, tmp_path: Path, fault: str, caplog: pytest.LogCaptureFixture
) -> None:
    """Expected: completes. Garbled or lost bytes cost retries and resumes, never data."""
    caplog.set_level(logging.WARNING, logger="drivers")
    outcome = run(tmp_path / "s", url(fault), Drivers())
    assert outcome.state == "done", outcome.error
    assert_same_model(tmp_path / "s", reference)
    if fault != "corrupt=0.0001":  # 1e-4 may hit no byte of a session this small
        assert caplog.records, "no fault was noticed: the test did not test anything"


@pytest.mark.slow  # about 10 s: every one of the session's replies waits 120 ms
def test_replies_delayed_near_the_timeout_complete(reference: Path, tmp_path: Path) -> None:
    """Expected: completes. Every reply comes 120 ms late against a 150 ms reply timeout."""
    drivers = Drivers(Timeouts(query_s=0.15, frame_margin_s=0.3, drain_max_s=1.0))
    outcome = run(tmp_path / "s", url("delay_ms=120"), drivers)
    assert outcome.state == "done", outcome.error
    assert_same_model(tmp_path / "s", reference)


def _bytes_until_first_raster_ack(name: str) -> int:
    """Bytes a fresh head sends in a session up to its first ``$RS`` acknowledgement."""
    probe = url(name=name)
    link = open_link(probe)
    marks: list[int] = []
    receive = link.receive

    def spy(data: bytes) -> Outgoing:
        out = receive(data)
        if b"$RS" in data and not marks:
            marks.append(link.faults._sent)
        return out

    link.receive = spy  # type: ignore[method-assign]
    try:
        with SerialScannerDriver(probe, timeouts=FAST) as driver:
            driver.device_seconds()
            for _ in driver.raster(ScanWindow.square(PAN, TILT, 2.0)):
                break
    finally:
        release(name)
    assert marks, "the probe session sent no $RS"
    return marks[0]


@pytest.mark.parametrize("where", ["mid-raster", "mid-move"])
def test_link_cut_completes_with_the_fault_free_model(
    reference: Path, tmp_path: Path, where: str
) -> None:
    """Expected: completes. The driver (or the session's retry) reopens the port, finds the
    head as it was and resumes the row.

    mid-raster: the link dies 3000 bytes into the session (inside the coarse stream), then
    again on the next two connections; mid-move: right after the head acknowledged the first
    ``$RS``, i.e. while it moves to the first row and before any frame.
    """
    name = f"cut-{where}"
    if where == "mid-raster":
        cuts = "3000,2000,2500"
    else:
        cuts = str(_bytes_until_first_raster_ack(name + "-probe"))
    drivers = Drivers()
    try:
        outcome = run(tmp_path / "s", url(f"link_drop_after_bytes={cuts}", name), drivers)
    finally:
        release(name)
    assert outcome.state == "done", outcome.error
    retries = [e for e in events(tmp_path / "s") if e["kind"] == "retry"]
    assert drivers.recoveries + len(retries) >= 1, "the link cut was never noticed"
    assert_same_model(tmp_path / "s", reference)


def test_power_cycle_mid_session_completes(reference: Path, tmp_path: Path) -> None:
    """Expected: completes. The head reboots half way (laser off, clock 0); the driver or the
    session's retry switches it on again and resumes where the data stops."""
    ref_s = json.loads((reference / "manifest.json").read_text())["device_seconds"]
    name = "power-cycle-session"
    drivers = Drivers()
    try:
        device = url(f"power_cycle_after_s={ref_s / 2:.3f}", name)
        outcome = run(tmp_path / "s", device, drivers)
        assert open_link(device).device.power_cycles == 1  # type: ignore[attr-defined]
    finally:
        release(name)
    assert outcome.state == "done", outcome.error
    assert_same_model(tmp_path / "s", reference)


def test_a_few_device_fault_replies_are_retried(reference: Path, tmp_path: Path) -> None:
    """Expected: completes. Two laser faults on ``$RS`` (the laser goes off) are retried."""
    outcome = run(tmp_path / "s", url("fail_command=%24RS:2"), Drivers())
    assert outcome.state == "done", outcome.error
    retries = [e for e in events(tmp_path / "s") if e["kind"] == "retry"]
    assert len(retries) == 2
    assert all("E201" in e["error"] or "Laser fault" in e["error"] for e in retries)
    assert_same_model(tmp_path / "s", reference)


# ----------------------------------------------------------------- stops, then resumes


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        pytest.param("fail_command=%24RS", "Laser fault", id="device-fault-every-time"),
        pytest.param("fail_command=PP", "Axis fault", id="axis-fault-every-time"),
        pytest.param("corrupt=0.2", "", id="link-unusable"),
    ],
)
def test_retry_budget_spent_stops_then_resume_completes(
    reference: Path, tmp_path: Path, fault: str, message: str
) -> None:
    """Expected: stops (exit 4, the fault named, data kept), then resume completes it."""
    out = tmp_path / "s"
    outcome = run(out, url(fault), Drivers(), max_attempts=2)
    assert outcome.state == "failed"
    assert outcome.exit_code == ExitCode.DEVICE
    assert message in str(outcome.error)
    kinds = [e["kind"] for e in events(out)]
    assert "retry_exhausted" in kinds or "retry" in kinds or fault == "corrupt=0.2"
    assert "safe_stop" in kinds
    manifest = SessionStore(out).read_manifest()
    assert manifest["state"] == "failed"
    assert not (out / "merged.ply").exists()
    again = resume_session(out, device_url=url(), driver_factory=Drivers())
    assert again.state == "done", again.error
    assert_same_model(out, reference)


# ----------------------------------------------------------------- over a real pty

CLI_WINDOW = ["--pan=-14:14", "--tilt=-10:10", "--coarse-step", "2", "--fine-step", "1.0"]


def selscan(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "controller", *args],
        capture_output=True, text=True, timeout=240, check=False,
    )  # fmt: skip


@pytest.fixture(scope="module")
def cli_reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cliref") / "session"
    with sim_device_process("--scene", "figurine", "--listen", "pty", "--seed", "4") as (_, urls):
        done = selscan("run", "--device", urls[0], *CLI_WINDOW, "--seed", "5", "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.pty
@pytest.mark.parametrize(
    "faults",
    [
        pytest.param(["--corrupt", "0.001"], id="corrupt-1e-3", marks=pytest.mark.slow),
        pytest.param(["--link-drop-after-bytes", "4000,3000"], id="link-cut"),
    ],
)
def test_cli_session_over_a_pty_completes_under_faults(
    cli_reference: Path, tmp_path: Path, faults: list[str]
) -> None:
    """Expected: completes (exit 0) with the fault-free model, through the real CLI and pty."""
    out = tmp_path / "s"
    args = ["--scene", "figurine", "--listen", "pty", "--seed", "4", *faults]
    with sim_device_process(*args) as (_, urls):
        done = selscan("run", "--device", urls[0], *CLI_WINDOW, "--seed", "5", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert_same_model(out, cli_reference)


@pytest.mark.pty
def test_cli_session_stops_on_a_dead_head_and_resume_completes(
    cli_reference: Path, tmp_path: Path
) -> None:
    """Expected: stops. ``$RS`` always fails: exit 4, the fault and `selscan resume` named;
    resume on a healthy head completes with the fault-free model."""
    out = tmp_path / "s"
    args = ["--scene", "figurine", "--listen", "pty", "--seed", "4"]
    with sim_device_process(*args, "--fail-command", "$RS") as (_, urls):
        done = selscan("run", "--device", urls[0], *CLI_WINDOW, "--seed", "5", "--out", str(out))
    assert done.returncode == int(ExitCode.DEVICE)
    assert "Laser fault" in done.stderr
    assert f"selscan resume {out}" in done.stderr
    with sim_device_process(*args) as (_, urls):
        resumed = selscan("resume", str(out), "--device", urls[0])
    assert resumed.returncode == 0, resumed.stderr
    assert_same_model(out, cli_reference)
