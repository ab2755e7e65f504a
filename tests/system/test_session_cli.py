"""The operator CLI end to end: `selscan run/resume/status` against `sim-device` over a real pty.

Every session here is a separate controller process talking to an emulator process, as an
operator's would. SIGKILL, SIGINT and stdin play the operator and the crashes.
"""

from __future__ import annotations

import json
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

from controller.session_result import RESULT_KEYS
from selscan.cloud_io import read_cloud

pytestmark = pytest.mark.pty

WINDOWS = {
    "door": ("-24:24", "-21:21"),
    "chair": ("-24:24", "-21:21"),
    "figurine": ("-14:14", "-10:10"),
}


def session_args(url: str, out: Path, scene: str = "door", *extra: str) -> list[str]:
    pan, tilt = WINDOWS[scene]
    return ["run", "--device", url, f"--pan={pan}", f"--tilt={tilt}", "--coarse-step", "2",
            "--fine-step", "1.0", "--seed", "5", "--out", str(out), *extra]  # fmt: skip


def selscan(*args: str, timeout: float = 240, **kwargs) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "controller", *args],
        capture_output=True, text=True, timeout=timeout, check=False, **kwargs,
    )  # fmt: skip


def popen(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "controller", *args],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip


def chunks(out: Path, prefix: str = "") -> int:
    folder = out / "rasters"
    if not folder.is_dir():
        return 0
    return sum(
        1 for d in folder.iterdir() if d.name.startswith(prefix) for _ in d.glob("rows-*.npz")
    )


def wait_for(condition, proc: subprocess.Popen[str], timeout: float = 120) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return
        if proc.poll() is not None:
            raise AssertionError(f"controller ended early: {proc.communicate()}")
        time.sleep(0.01)
    proc.kill()
    raise AssertionError("condition not reached in time")


def assert_same_merged(a: Path, b: Path) -> None:
    ca, cb = read_cloud(a / "merged.ply"), read_cloud(b / "merged.ply")
    np.testing.assert_array_equal(ca.points, cb.points)
    assert ca.attributes.keys() == cb.attributes.keys()
    for key in ca.attributes:
        np.testing.assert_array_equal(ca.attributes[key], cb.attributes[key], err_msg=key)


def assert_no_torn_files(out: Path) -> None:
    for path in out.rglob("*"):
        if path.suffix == ".npz" and path.parent.parent.name == "rasters":
            with np.load(path) as data:
                assert data["row"].size > 0
        elif path.suffix == ".json":
            json.loads(path.read_text())
        elif path.name.endswith(".tmp"):
            pass  # an interrupted write's temp file: ignored and cleaned by resume


@pytest.fixture(scope="module")
def door() -> Iterator[str]:
    with sim_device_process("--scene", "door", "--listen", "pty", "--seed", "1") as (_, urls):
        yield urls[0]


@pytest.fixture(scope="module")
def reference(door: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "session"
    done = selscan(*session_args(door, out), "--json")
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.parametrize("scene", ["door", "chair", "figurine"])
def test_complete_session_on_every_scene(scene: str, tmp_path: Path):
    out = tmp_path / "s"
    with sim_device_process("--scene", scene, "--listen", "pty", "--seed", "2") as (_, urls):
        done = selscan(*session_args(urls[0], out, scene), "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert tuple(result) == RESULT_KEYS
    assert result["state"] == "done"
    assert result["points_total"] == result["points_coarse"] + result["points_fine"]
    assert Path(result["merged"]).is_file()
    status = selscan("status", str(out), "--json")
    assert status.returncode == 0
    assert json.loads(status.stdout)["state"] == "done"


def test_two_levels_over_pty(door: str, tmp_path: Path):
    out = tmp_path / "s"
    done = selscan(*session_args(door, out), "--levels", "2", "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["levels"] == 2
    merged = read_cloud(result["merged"])
    assert set(np.unique(merged.attributes["level"])) == {0, 1, 2}


@pytest.mark.parametrize(
    ("prefix", "count"),
    [("coarse", 3), ("L1-", 1), ("L1-", 12)],
    ids=["mid-coarse", "first-fine-block", "mid-fine"],
)
def test_sigkill_then_resume_gives_the_uninterrupted_model(
    door: str, reference: Path, tmp_path: Path, prefix: str, count: int
):
    out = tmp_path / "s"
    proc = popen(*session_args(door, out))
    try:
        wait_for(lambda: chunks(out, prefix) >= count, proc)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert_no_torn_files(out)
    status = selscan("status", str(out))
    assert status.returncode == 0
    assert "selscan resume" in status.stdout
    resumed = selscan("resume", str(out), "--device", door, "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout)["state"] == "done"
    assert_same_merged(out, reference)


def test_ctrl_c_pauses_and_enter_resumes(door: str, reference: Path, tmp_path: Path):
    out = tmp_path / "s"
    proc = popen(*session_args(door, out))
    try:
        wait_for(lambda: chunks(out, "coarse") >= 2, proc)
        proc.send_signal(signal.SIGINT)
        assert proc.stderr is not None
        seen = ""
        while "Press Enter" not in seen:
            line = proc.stderr.readline()
            assert line, f"no pause prompt; stderr so far: {seen}"
            seen += line
        assert "pausing at the next safe point" in seen
        _, err = proc.communicate(input="\n", timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    kinds = [json.loads(x)["kind"] for x in (out / "events.jsonl").read_text().splitlines()]
    assert "paused" in kinds
    assert "resumed" in kinds
    assert_same_merged(out, reference)


@pytest.mark.parametrize("signals", [(signal.SIGINT, signal.SIGINT), (signal.SIGTERM,)])
def test_ctrl_c_twice_or_sigterm_aborts_and_resume_completes(
    door: str, reference: Path, tmp_path: Path, signals: tuple[int, ...]
):
    out = tmp_path / "s"
    proc = popen(*session_args(door, out), "--json")
    try:
        wait_for(lambda: chunks(out, "L1-") >= 2, proc)
        for sig in signals:
            proc.send_signal(sig)
            time.sleep(0.05)
        out_text, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 5, err
    cause = "aborted by SIGTERM (" if signals == (signal.SIGTERM,) else "aborted by the operator"
    assert cause in err
    result = json.loads(out_text)
    assert result["state"] == "aborted"
    kinds = [json.loads(x)["kind"] for x in (out / "events.jsonl").read_text().splitlines()]
    assert "safe_stop" in kinds
    assert chunks(out, "L1-") >= 2
    resumed = selscan("resume", str(out), "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert_same_merged(out, reference)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--fine-step", "3"], "must be smaller than coarse.step_deg"),
        (["--pan=-179:179"], "outside the travel limits"),
        (["--pan", "x"], "expected MIN:MAX"),
    ],
)
def test_bad_settings_are_named(door: str, tmp_path: Path, args: list[str], message: str):
    done = selscan(*session_args(door, tmp_path / "s"), *args)
    assert done.returncode == 2
    assert message in done.stderr


def test_unknown_config_key_is_named(tmp_path: Path):
    config = tmp_path / "bad.toml"
    config.write_text("[fine]\nstep = 0.1\n")
    done = selscan("run", "--config", str(config), "--json")
    assert done.returncode == 2
    assert "unknown key 'fine.step'" in done.stderr
    assert json.loads(done.stdout)["state"] == "not_started"


def test_example_config_validates(tmp_path: Path):
    example = selscan("config", "--example")
    assert example.returncode == 0
    path = tmp_path / "example.toml"
    path.write_text(example.stdout)
    checked = selscan("config", "--check", str(path))
    assert checked.returncode == 0, checked.stderr


def test_diagram_prints_mermaid():
    done = selscan("diagram")
    assert done.returncode == 0
    assert "fine_scanning --> fine_scanning" in done.stdout


def test_composite_driver_by_configuration_alone(tmp_path: Path):
    out = tmp_path / "s"
    with sim_device_process(
        "--scene", "figurine", "--listen", "pty", "--rangefinder-listen", "pty", "--seed", "1"
    ) as (_, urls):
        config = tmp_path / "composite.toml"
        config.write_text(
            f'[driver]\nname = "composite"\nurl = "{urls[0]}"\n'
            f'options = {{ rangefinder = "{urls[1]}", settle_s = 0.002 }}\n'
            "[coarse]\npan_deg = [-5.0, 5.0]\ntilt_deg = [-3.0, 3.0]\nstep_deg = 1.0\n"
            "[fine]\nstep_deg = 0.5\n"
        )
        done = selscan("run", "--config", str(config), "--out", str(out), "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["state"] == "done"
    assert result["points_coarse"] > 0
    assert result["points_fine"] > 0
    assert result["points_total"] == result["points_coarse"] + result["points_fine"]
    merged = read_cloud(Path(result["merged"]))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["driver"]["name"] == "composite"
    # The merged model holds coarse and fine points (coarse ones inside a rescanned window go).
    assert len(merged.points) == manifest["points_merged"] > 0
    assert set(np.unique(merged.attributes["level"]).tolist()) == {0, 1}
    # The identity is the composite's: the PTU's axes with the LWNX rangefinder's name and serial.
    device = manifest["device"]
    assert device["protocol_version"] == "PTU+LWNX"
    assert device["extra"]["rangefinder"] == "LW20"
    assert device["model"] == "PTU + LW20"
    assert device["serial"].startswith("LW20-")
    assert device["firmware"].startswith(f"PTU {device['extra']['ptu_version']}; LW20 ")
    assert device["pan"]["resolution_deg"] > 0


def test_resume_on_a_restarted_emulator_at_a_new_url(reference: Path, tmp_path: Path):
    out = tmp_path / "s"
    with sim_device_process("--scene", "door", "--listen", "pty", "--seed", "1") as (_, first):
        proc = popen(*session_args(first[0], out))
        try:
            wait_for(lambda: chunks(out, "L1-") >= 4, proc)
            proc.send_signal(signal.SIGKILL)
            proc.communicate(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
    with sim_device_process("--scene", "door", "--listen", "pty", "--seed", "1") as (_, second):
        resumed = selscan("resume", str(out), "--device", second[0], "--json")
    assert resumed.returncode == 0, resumed.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert [r["device_url"] for r in manifest["runs"]] == [first[0], second[0]]
    assert_same_merged(out, reference)
