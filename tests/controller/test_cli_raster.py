"""``selscan raster`` end to end on the in-process emulator (``scansim://``)."""

from __future__ import annotations

import json
from pathlib import Path
from unittest.mock import ANY

import numpy as np
import pytest

from controller.cli import main
from controller.exit_codes import ExitCode

urlhandler = pytest.importorskip("sim_device.urlhandler")

SCENE = "scansim://?scene=door&seed=1&noise=0"


@pytest.fixture(autouse=True)
def _scansim() -> None:
    urlhandler.register_url_handler()


def test_raster_writes_a_ply_and_reports_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from selscan.cloud_io import read_cloud

    out = tmp_path / "uniform.ply"
    argv = ["raster", "--device", SCENE, "--pan=-4:4", "--tilt=-2:2", "--step", "1"]
    assert main([*argv, "--out", str(out), "--json"]) == ExitCode.OK
    summary = json.loads(capsys.readouterr().out)
    assert summary["rays"] == 9 * 5
    assert 0 < summary["points"] <= summary["rays"]
    assert summary["device_seconds"] > 0
    assert summary["out"] == str(out)
    cloud = read_cloud(out)
    assert len(cloud) == summary["points"]
    assert set(cloud.attributes) == {"range", "strength", "pan", "tilt"}
    norms = np.linalg.norm(cloud.points, axis=1)
    np.testing.assert_allclose(norms, cloud.attributes["range"], rtol=1e-9)
    assert np.all(cloud.points[:, 2] > 0)  # the door stands in front of the scanner (+Z)
    assert cloud.attributes["pan"].min() == pytest.approx(-4.0, abs=0.03)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--pan=5:-5", "--tilt=0:1", "--step", "1"], "MIN must not exceed MAX"),
        (["--pan=a:b", "--tilt=0:1", "--step", "1"], "MIN:MAX"),
        (["--pan=0:1", "--tilt=0:1", "--step", "0"], "step must be positive"),
        (["--pan=0:1", "--tilt=0:1", "--step", "1", "--driver", "nope"], "no scanner driver"),
        (["--pan=0:1", "--tilt=0:1", "--step", "1", "--out", "x.txt"], "FILE.ply"),
        (["--pan=0:170", "--tilt=0:1", "--step", "1"], "outside the travel limits"),
        (
            ["--pan=0:1", "--tilt=0:1", "--step", "1", "--option", "baudrate=nan"],
            "driver option 'baudrate=nan': nan is not a finite number",
        ),
    ],
)
def test_bad_input_is_a_usage_error(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["raster", "--device", SCENE, *args]) == ExitCode.USAGE
    assert message in capsys.readouterr().err


def test_device_fault_keeps_the_rows_already_received(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "partial.ply"
    device = f"{SCENE}&link_drop_after_bytes=3000"
    argv = ["raster", "--device", device, "--pan=-4:4", "--tilt=-3:3", "--step", "0.25"]
    code = main([*argv, "--out", str(out), "--option", "max_reconnects=0"])
    err = capsys.readouterr().err
    assert code == ExitCode.DEVICE, err
    assert "--start-row" in err
    from selscan.cloud_io import read_cloud

    saved = read_cloud(out)
    assert 0 < len(saved) < 33 * 25
    assert saved.attributes["tilt"].min() == pytest.approx(-3.0, abs=0.03)


@pytest.mark.parametrize(
    ("where", "message"),
    [
        ("missing/folder/out.ply", "No such file or directory"),
        ("a_file/out.ply", "Not a directory"),
        ("a_dir", "it is a directory"),
    ],
)
def test_unwritable_out_is_refused_before_the_device_is_opened(
    tmp_path: Path, where: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "a_file").write_text("not a folder")
    (tmp_path / "a_dir.ply").mkdir()
    out = tmp_path / (where if where != "a_dir" else "a_dir.ply")
    # A device that cannot be opened: reaching it would end with exit 4, not 6.
    device = str(tmp_path / "no-such-tty")
    argv = ["raster", "--device", device, "--pan=-1:1", "--tilt=0:1", "--step", "1"]
    assert main([*argv, "--out", str(out)]) == ExitCode.STORAGE
    err = capsys.readouterr().err
    assert f"cannot write {out}" in err
    assert message in err
    assert list((tmp_path / "a_dir.ply").iterdir()) == []  # no temp file left behind


def test_writable_check_leaves_no_file(tmp_path: Path) -> None:
    from controller.commands.raster import check_writable

    check_writable(tmp_path / "cloud.ply")
    assert list(tmp_path.iterdir()) == []


def test_raster_snaps_to_head_positions_and_reports_the_step(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """0.25 deg is 5 positions (0.2571 deg): the head must not scan past the window's edge."""
    from selscan.cloud_io import read_cloud

    out = tmp_path / "snapped.ply"
    argv = ["raster", "--device", SCENE, "--pan", "-3:3", "--tilt", "-1:1", "--step", "0.25"]
    assert main([*argv, "--out", str(out), "--json"]) == ExitCode.OK
    summary = json.loads(capsys.readouterr().out)
    resolution = 185.1428 / 3600  # the emulated PTU's degrees per position
    assert summary["pan_step_deg"] == pytest.approx(5 * resolution, rel=1e-4)
    assert summary["tilt_step_deg"] == pytest.approx(5 * resolution, rel=1e-4)
    # 6 deg at 0.2571 deg: 24 columns (unsnapped, 25 columns reached 3.17 deg)
    assert summary["rays"] == 24 * 8
    assert summary["pan_deg"][1] <= 3.0
    pan = read_cloud(out).attributes["pan"]
    assert pan.max() <= 3.0 + resolution / 2
    assert pan.min() >= -3.0 - resolution / 2


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("999", "--start-row 999 is past the window's last row (4: 5 rows"),
        ("-3", "--start-row -3: a row number is 0 or more"),
    ],
)
def test_start_row_outside_the_window_is_a_usage_error(
    row: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["raster", "--device", SCENE, "--pan=-4:4", "--tilt=-2:2", "--step", "1"]
    assert main([*argv, "--start-row", row]) == ExitCode.USAGE
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_out_is_not_overwritten_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "door.ply"
    out.write_bytes(b"the mesh sim-device exported")
    argv = ["raster", "--device", SCENE, "--pan", "-2:2", "--tilt=-1:1", "--step", "1"]
    assert main([*argv, "--out", str(out)]) == ExitCode.USAGE
    assert f"--out {out} exists and is kept" in capsys.readouterr().err
    assert out.read_bytes() == b"the mesh sim-device exported"
    assert main([*argv, "--out", str(out), "--force"]) == ExitCode.OK
    assert out.read_bytes().startswith(b"ply")


def test_negative_ranges_take_a_space_as_well_as_an_equals_sign(
    capsys: pytest.CaptureFixture[str],
) -> None:
    spaced = ["raster", "--device", SCENE, "--pan", "-2:2", "--tilt", "-1.5:-0.5", "--step", "1"]
    joined = ["raster", "--device", SCENE, "--pan=-2:2", "--tilt=-1.5:-0.5", "--step", "1"]
    assert main([*spaced, "--json"]) == ExitCode.OK
    first = json.loads(capsys.readouterr().out)
    assert main([*joined, "--json"]) == ExitCode.OK
    assert json.loads(capsys.readouterr().out) == {**first, "device_seconds": ANY}
    assert first["tilt_deg"][1] <= -0.5
