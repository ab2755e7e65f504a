"""A head that goes away mid-session (issue 13, item 5): the real cause, the next command, and a
closing summary that counts what is stored.

The head is the emulator on TCP in this process, so the test can take it down at a chosen fine
block: its listening socket closes, so every reconnect is refused, as after ``kill`` of
``sim-device``. The CLI runs in-process too (``controller.cli.main``), with a driver that has
a short reconnect time.
"""

from __future__ import annotations

import contextlib
import errno
import json
import re
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from controller import session
from controller.cli import main
from controller.config import SessionConfig
from controller.errors import SessionStorageError
from controller.exit_codes import ExitCode
from controller.store import SessionStore
from controller.stored_counts import stored_counts
from drivers.interface import DeviceInfo, SampleBlock, ScannerDriver
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import Timeouts
from selscan.cloud_io import read_cloud
from selscan.windows import ScanWindow
from sim_device.faults import FaultInjector
from sim_device.link import DeviceLink
from sim_device.options import EmulatorOptions, build_scanner
from sim_device.rangefinder import NoiseModel
from sim_device.transports import TcpServer

WINDOW = [
    "--pan=-14:14",
    "--tilt=-10:10",
    "--coarse-step",
    "2",
    "--fine-step",
    "1.0",
    "--seed",
    "5",
]
SHORT = Timeouts(frame_margin_s=0.3, query_s=0.5, drain_max_s=1.0, reconnect_s=1.0)


class Head:
    """The emulated head on TCP, served by a thread until :meth:`kill`."""

    def __init__(self) -> None:
        options = EmulatorOptions(scene="figurine", seed=4, noise=NoiseModel(0.5, 100))
        device = build_scanner(options)
        self.server = TcpServer(DeviceLink(device, device.faults or FaultInjector()))
        self.url = self.server.url
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self.server.serve_forever, args=(self._stop,), daemon=True
        )
        self._thread.start()

    def kill(self) -> None:
        """Take the head away: the client's connection closes and reconnects are refused.

        The serving thread closes the listening socket as it ends, so once it has ended no
        connection can be queued on it.
        """
        self._stop.set()
        self._thread.join(timeout=5)
        assert not self._thread.is_alive(), "the emulator did not stop"


@contextlib.contextmanager
def head() -> Iterator[Head]:
    h = Head()
    try:
        yield h
    finally:
        h.kill()


class KillsTheHead:
    """A real serial driver that takes the head away after ``blocks`` blocks of a fine raster."""

    def __init__(self, inner: ScannerDriver, kill: Any, blocks: int = 2) -> None:
        self.inner, self.kill, self.blocks, self.rasters = inner, kill, blocks, 0

    def raster(self, window: ScanWindow, *, start_row: int = 0) -> Iterator[SampleBlock]:
        self.rasters += 1
        fine = self.rasters > 1  # the first raster of a fresh session is the coarse scan
        for i, block in enumerate(self.inner.raster(window, start_row=start_row)):
            if fine and i == self.blocks:
                self.kill()
            yield block

    def open(self) -> DeviceInfo:
        return self.inner.open()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def short_reconnects(kill: Any = None) -> Any:
    def factory(config: SessionConfig) -> ScannerDriver:
        driver = SerialScannerDriver(config.driver.url, timeouts=SHORT)
        return driver if kill is None else KillsTheHead(driver, kill)  # type: ignore[return-value]

    return factory


def summary_points(stdout: str) -> tuple[int, int]:
    match = re.search(r"points\s+(\d+) coarse \+ (\d+) fine", stdout)
    assert match, stdout
    return int(match.group(1)), int(match.group(2))


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "s"
    with head() as h:
        assert main(["run", "--device", h.url, *WINDOW, "--out", str(out)]) == 0
    return out


def test_a_lost_head_names_the_cause_and_the_next_command_and_counts_what_is_stored(
    reference: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    out = tmp_path / "s"
    with head() as h:
        monkeypatch.setattr(session, "driver_from_config", short_reconnects(h.kill))
        code = main(["run", "--device", h.url, *WINDOW, "--out", str(out)])
        run = capsys.readouterr()
        assert code == ExitCode.DEVICE, run.err
        assert "the driver is not open" not in run.err
        assert re.search(
            r"selscan run: failed: .*link.* lost.*reopening the link failed: "
            r"cannot open .*Connection refused",
            run.err,
        ), run.err
        assert f"`selscan resume {out} --device {h.url}`" in run.err
        counts = stored_counts(SessionStore(out))
        assert counts.points_fine > 0, "the head went away before a fine block was stored"
        assert summary_points(run.out) == (counts.points_coarse, counts.points_fine)
        manifest = json.loads((out / "manifest.json").read_text())
        assert (manifest["points_coarse"], manifest["points_fine"]) == (
            counts.points_coarse,
            counts.points_fine,
        )
        assert main(["status", str(out), "--json"]) == 0
        status = json.loads(capsys.readouterr().out)
        assert (status["points_coarse"], status["points_fine"]) == summary_points(run.out)

        # the head is still away: resume names the refusal and --device, and counts the same
        monkeypatch.setattr(session, "driver_from_config", short_reconnects())
        assert main(["resume", str(out)]) == ExitCode.DEVICE
        again = capsys.readouterr()
        assert "Connection refused" in again.err
        assert f"--device {h.url}" in again.err
        assert summary_points(again.out) == summary_points(run.out)

    with head() as back:  # the head is back at another address
        assert main(["resume", str(out), "--device", back.url]) == 0
    got, want = read_cloud(out / "merged.ply"), read_cloud(reference / "merged.ply")
    assert (got.points == want.points).all()
    assert summary_points(capsys.readouterr().out) == (
        stored_counts(SessionStore(out)).points_coarse,
        stored_counts(SessionStore(out)).points_fine,
    )


def test_the_summary_after_a_full_disk_counts_what_is_stored(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The disk fills at the sixth fine chunk: from then on every write fails (the manifest's
    too), yet the summary is the rows stored, not the zeros of a manifest never rewritten."""
    out = tmp_path / "s"
    full = {"fine_chunks": 0}

    def failing(real: Any, name: str) -> Any:
        def write(self: SessionStore, *args: Any, **kwargs: Any) -> Any:
            if name == "write_chunk" and not args[0].is_coarse:
                full["fine_chunks"] += 1
            if full["fine_chunks"] > 5:
                err = OSError(errno.ENOSPC, "No space left on device")
                raise SessionStorageError(f"{self.root}: cannot write: {err.strerror}") from err
            return real(self, *args, **kwargs)

        return write

    for name in ("write_chunk", "write_manifest", "append_event", "write_segment_time"):
        monkeypatch.setattr(SessionStore, name, failing(getattr(SessionStore, name), name))
    with head() as h:
        monkeypatch.setattr(session, "driver_from_config", short_reconnects())
        code = main(["run", "--device", h.url, *WINDOW, "--out", str(out)])
    monkeypatch.undo()
    printed = capsys.readouterr()
    assert code == ExitCode.STORAGE, printed.err
    assert "No space left on device" in printed.err
    assert (
        f"make room on its disk (or make it writable), then continue with `selscan resume {out}`"
        in printed.err
    )
    counts = stored_counts(SessionStore(out))
    assert counts.points_fine > 0
    assert summary_points(printed.out) == (counts.points_coarse, counts.points_fine)
    assert json.loads((out / "manifest.json").read_text())["state"] == "fine_scanning"
