"""``selscan run --ui`` and ``selscan ui`` as an operator starts them: separate processes.

``run --ui`` drives ``sim-device`` over a real pty with the console beside it; ``ui`` serves a
finished session and a folder of them. The console's address rules are checked here too: it
binds to loopback unless told otherwise, and then it asks for a token.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "system"))

from emulator_fixtures import sim_device_process
from session_helpers import assert_same_model

pytestmark = pytest.mark.pty
pytest.importorskip("viser")
URL = re.compile(r"console at (http://\S+)")


def selscan(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "controller", *args],
        capture_output=True, text=True, timeout=timeout, check=False,
    )  # fmt: skip


def run_args(url: str, out: Path, *extra: str) -> list[str]:
    return ["run", "--device", url, "--pan=-24:24", "--tilt=-21:21", "--coarse-step", "2",
            "--fine-step", "1.0", "--seed", "5", "--out", str(out), *extra]  # fmt: skip


def get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as reply:
            return reply.status, reply.read()
    except urllib.error.HTTPError as err:
        return err.code, err.read()


@pytest.fixture(scope="module")
def door() -> Iterator[str]:
    with sim_device_process("--scene", "door", "--listen", "pty", "--seed", "1") as (_, urls):
        yield urls[0]


@pytest.fixture(scope="module")
def finished(door: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plain") / "session"
    done = selscan(*run_args(door, out), "--json")
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture
def ui_server(request: pytest.FixtureRequest) -> Iterator[list[subprocess.Popen[str]]]:
    procs: list[subprocess.Popen[str]] = []
    yield procs
    for p in procs:
        if p.poll() is None:
            p.terminate()
            p.wait(20)


def serve(procs: list[subprocess.Popen[str]], *args: str) -> tuple[str, list[str]]:
    """Start ``selscan ui ARGS`` and return its URL and its first stderr lines."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "controller", "ui", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    procs.append(proc)
    assert proc.stderr is not None
    lines = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line)
        if match := URL.search(line):
            if "token" in match.group(1):
                lines.append(proc.stderr.readline())
            return match.group(1), lines
    raise AssertionError(f"no console URL printed: {lines}")


def test_run_with_ui_prints_the_url_first_and_gives_the_same_model(
    door: str, finished: Path, tmp_path: Path
):
    out = tmp_path / "with-ui"
    done = selscan(*run_args(door, out, "--ui", "127.0.0.1:0"), "--json")
    assert done.returncode == 0, done.stderr
    first = done.stderr.splitlines()[0]
    assert URL.search(first), done.stderr  # before anything else, so before the head moves
    assert json.loads(done.stdout)["state"] == "done"  # stdout stays the one JSON object
    assert_same_model(out, finished)


def test_resume_with_ui_finishes_an_aborted_session(door: str, finished: Path, tmp_path: Path):
    out = tmp_path / "aborted"
    proc = subprocess.Popen(
        [sys.executable, "-m", "controller", *run_args(door, out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while not list((out / "rasters").glob("*/rows-*.npz")) and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)  # aborts at once, the head made safe
    proc.communicate(timeout=60)
    assert json.loads((out / "manifest.json").read_text())["state"] in ("aborted", "done")
    done = selscan("resume", str(out), "--ui", "127.0.0.1:0", "--json")
    assert done.returncode == 0, done.stderr
    assert URL.search(done.stderr.splitlines()[0])
    assert_same_model(out, finished)


def test_ui_serves_a_finished_session_and_its_status(finished: Path, ui_server: list):
    url, _ = serve(ui_server, str(finished), "--listen", "127.0.0.1:0")
    status, body = get(url + "api/status")
    assert status == 200
    expected = json.loads(selscan("status", str(finished), "--json").stdout)
    assert json.loads(body) == expected
    status, page = get(url)
    assert status == 200
    assert b"<html" in page.lower()
    status, merged = get(url + "files/merged.ply")
    assert status == 200
    assert merged == (finished / "merged.ply").read_bytes()
    assert get(url + "files/manifest.py")[0] == 404
    assert get(url + "files/../../etc/passwd")[0] == 404


def test_ui_lists_a_folder_of_sessions(finished: Path, ui_server: list):
    url, _ = serve(ui_server, str(finished.parent), "--listen", "127.0.0.1:0")
    status, body = get(url + "api/sessions")
    assert status == 200
    listed = json.loads(body)
    assert [s["name"] for s in listed] == [finished.name]
    assert listed[0]["state"] == "done"
    status, body = get(url + "api/status?session=nope")
    assert status == 404
    assert b"/api/sessions" in body


def test_a_remote_address_needs_the_flag_and_then_a_token(finished: Path, ui_server: list):
    refused = selscan("ui", str(finished), "--listen", "0.0.0.0:0")
    assert refused.returncode == 2
    assert "--remote" in refused.stderr
    assert "Traceback" not in refused.stderr
    url, lines = serve(ui_server, str(finished), "--listen", "0.0.0.0:0", "--remote")
    token = url.split("token=")[1]
    assert any(token in line and "access token" in line for line in lines)
    base = url.split("?")[0].replace("0.0.0.0", "127.0.0.1")
    assert get(base + "api/status")[0] == 403
    assert get(base + "api/status?token=wrong")[0] == 403
    assert get(base + f"api/status?token={token}")[0] == 200


@pytest.mark.parametrize(
    ("address", "message"),
    [("127.0.0.1:99999", "outside 0..65535"), ("127.0.0.1:http", "not a number")],
)
def test_bad_console_addresses_are_named(door: str, tmp_path: Path, address: str, message: str):
    done = selscan(*run_args(door, tmp_path / "s", "--ui", address))
    assert done.returncode == 2
    assert message in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "s").exists()  # refused before anything was created
