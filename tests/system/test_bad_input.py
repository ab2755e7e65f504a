"""Each bad input of docs/errors.md through the CLI (in-process): its exact message and exit.

``docs/errors.md`` names, next to each entry, the test that checks it;
``test_every_entry_of_errors_md_names_an_existing_test`` keeps that list honest.
"""

from __future__ import annotations

import ast
import contextlib
import io
import json
import os
import pty
import re
import tty
from pathlib import Path

import pytest
import serial
from emulator_fixtures import sim_device_process

from controller.cli import main
from controller.errors import ConfigError
from controller.exit_codes import ExitCode
from controller.session import resume_session, start_session
from drivers.serial_driver import SerialScannerDriver
from drivers.serial_link import Timeouts
from sim_device.urlhandler import register_url_handler

from test_fault_sessions import Drivers, config, url  # isort: skip

register_url_handler()
ROOT = Path(__file__).resolve().parents[2]
WINDOW = ["--pan=-14:14", "--tilt=-10:10", "--coarse-step", "2", "--fine-step", "1"]
QUICK = Timeouts(query_s=0.2, drain_max_s=0.5, reconnect_s=1.0)


def selscan(*argv: str) -> tuple[int, str]:
    """Run the CLI in this process; (exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(list(argv))
    return code, err.getvalue()


# ----------------------------------------------------------------- config


def test_missing_config_file(tmp_path: Path) -> None:
    code, err = selscan("run", "--config", str(tmp_path / "nope.toml"), *WINDOW)
    assert code == ExitCode.USAGE
    assert f"{tmp_path / 'nope.toml'}: config file not found" in err


def test_config_that_is_not_toml(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[coarse\nstep_deg = 1\n")
    code, err = selscan("config", "--check", str(path))
    assert code == ExitCode.USAGE
    assert f"{path}: not valid TOML: Expected ']' at the end of a table declaration" in err


def test_config_value_out_of_range(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[retry]\nmax_attempts = 0\n")
    code, err = selscan("config", "--check", str(path))
    assert code == ExitCode.USAGE
    assert f"{path}: invalid configuration: retry.max_attempts:" in err


def test_no_device_url(tmp_path: Path) -> None:
    code, err = selscan("run", *WINDOW, "--out", str(tmp_path / "s"))
    assert code == ExitCode.USAGE
    assert "driver.url is not set: give the device with --device URL or [driver] url = ..." in err


# ----------------------------------------------------------------- clouds and meshes


def test_missing_cloud(tmp_path: Path) -> None:
    code, err = selscan("model", str(tmp_path / "none.ply"))
    assert code == ExitCode.INPUT
    assert f"{tmp_path / 'none.ply'}: no such file; check the path" in err


def test_corrupt_cloud(tmp_path: Path) -> None:
    path = tmp_path / "torn.ply"
    header = b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\n"
    path.write_bytes(header + b"end_header\n\x00\x01")
    code, err = selscan("model", str(path))
    assert code == ExitCode.INPUT
    assert f"{path}: is not a valid PLY file: element 'vertex': row 0: early end-of-file" in err


# ----------------------------------------------------------------- the device


def test_unreachable_device(tmp_path: Path) -> None:
    code, err = selscan("run", "--device", "/dev/ttyNOPE0", *WINDOW, "--out", str(tmp_path / "s"))
    assert code == ExitCode.DEVICE
    assert "cannot open '/dev/ttyNOPE0'" in err
    assert "check the device path or URL, that the head is powered and connected" in err


def _connect_error(device: str, **options: object) -> str:
    driver = SerialScannerDriver(device, timeouts=QUICK, retries=0, **options)  # type: ignore[arg-type]
    with pytest.raises(Exception) as caught:  # noqa: PT011 - the message is what is checked
        driver.open()
    driver.close()
    return str(caught.value)


def test_wrong_baud_rate() -> None:
    message = _connect_error(url(), baudrate=9600)
    assert message.startswith(f"no selscan head answers on {url()} at 9600 baud")
    assert "the port's rate is the head's (driver option baudrate; a head powers up at 115200)" in (
        message
    )
    assert "not another device's" in message


def test_a_different_device_answering() -> None:
    """An LW20 rangefinder's port given as the head's: nothing answers the head's protocol."""
    args = ("--scene", "figurine", "--listen", "pty", "--rangefinder-listen", "pty")
    with sim_device_process(*args) as (_, urls):
        message = _connect_error(urls[1])
    assert message.startswith(f"no selscan head answers on {urls[1]} at 115200 baud")
    assert "this port is the head's, not another device's" in message


def test_port_in_use(tmp_path: Path) -> None:
    master, slave = pty.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    holder = serial.Serial(path, exclusive=True)
    try:
        code, err = selscan("run", "--device", path, *WINDOW, "--out", str(tmp_path / "s"))
    finally:
        holder.close()
        os.close(master)
        os.close(slave)
    assert code == ExitCode.DEVICE
    assert f"{path} is in use by another program (it holds the port's lock)" in err


# ----------------------------------------------------------------- session directories


@pytest.mark.parametrize(
    ("make", "message", "exit_code"),
    [
        (None, "{d}: no such session directory", ExitCode.INPUT),
        ("x.txt", "{d}: not a selscan session (no manifest.json)", ExitCode.INPUT),
        ("manifest.json", "{d}/manifest.json: damaged manifest:", ExitCode.INPUT),
    ],
    ids=["missing", "not-a-session", "torn-manifest"],
)
def test_resume_of_a_directory_that_is_not_a_session(
    tmp_path: Path, make: str | None, message: str, exit_code: ExitCode
) -> None:
    folder = tmp_path / "d"
    if make is not None:
        folder.mkdir()
        (folder / make).write_text("{torn")
    code, err = selscan("resume", str(folder))
    assert code == exit_code
    assert message.format(d=folder) in err


@pytest.mark.parametrize("content", ["{torn", "[1, 2]", ""])
def test_a_damaged_manifest_is_unreadable_input_to_every_command(
    tmp_path: Path, content: str
) -> None:
    """resume exited 6 (a store that cannot be written) where status and report exited 3."""
    folder = tmp_path / "d"
    folder.mkdir()
    (folder / "manifest.json").write_text(content)
    for command in (["resume"], ["status"], ["report", "--out", str(tmp_path / "r")]):
        code, err = selscan(*command, str(folder))
        assert code == ExitCode.INPUT, (command, err)
        assert f"{folder}/manifest.json: damaged manifest:" in err, (command, err)


def test_run_into_an_existing_session(tmp_path: Path) -> None:
    out = tmp_path / "s"
    assert selscan("run", "--device", url(), *WINDOW, "--out", str(out))[0] == 0
    code, err = selscan("run", "--device", url(), *WINDOW, "--out", str(out))
    assert code == ExitCode.STORAGE
    assert f"{out} already holds a session: continue it with `selscan resume {out}`" in err


# ----------------------------------------------------------------- resuming with other settings


def _failed_session(out: Path) -> None:
    outcome = start_session(
        config(out, url("fail_command=%24RS"), max_attempts=1), driver_factory=Drivers()
    )
    assert outcome.state == "failed"


def test_resume_with_a_changed_config(tmp_path: Path) -> None:
    out = tmp_path / "s"
    _failed_session(out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"]["fine"]["step_deg"] = 0.5
    (out / "manifest.json").write_text(json.dumps(manifest))
    code, err = selscan("resume", str(out), "--device", url())
    assert code == ExitCode.USAGE
    assert "the configuration was changed since the session started (fine)" in err
    assert "restore them or start a new session" in err


def test_resume_on_a_different_head(tmp_path: Path) -> None:
    out = tmp_path / "s"
    _failed_session(out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["device"]["serial"] = "SH1-000777"  # as if another unit had started it
    (out / "manifest.json").write_text(json.dumps(manifest))
    outcome = resume_session(out, device_url=url(), driver_factory=Drivers())
    assert outcome.state == "failed"
    assert isinstance(outcome.error, ConfigError)
    assert outcome.exit_code == ExitCode.USAGE
    assert str(outcome.error).startswith(
        "this session was acquired with SELSCAN-H1 SH1-000777, but SELSCAN-H1 SH1-000001 answers"
    )
    assert not list((out / "rasters").glob("L1-*")), "nothing was scanned on the wrong head"


# ----------------------------------------------------------------- the list itself


def _test_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}


def test_every_entry_of_errors_md_names_an_existing_test() -> None:
    text = (ROOT / "docs" / "errors.md").read_text()
    entries = re.split(r"^### ", text, flags=re.M)[1:]
    assert len(entries) >= 20, "docs/errors.md lost its entries"
    for entry in entries:
        title = entry.splitlines()[0]
        refs = re.findall(r"`(tests/[\w/]+\.py)::(test_\w+)`", entry)
        assert refs, f"errors.md entry {title!r} names no test"
        for file, name in refs:
            assert (ROOT / file).is_file(), f"{title!r}: {file} does not exist"
            assert name in _test_names(ROOT / file), f"{title!r}: no {name} in {file}"
