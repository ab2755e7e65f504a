"""A coarse window with (almost) no returns is a named configuration error, not a crash.

The door scene seen at pan 100..110, tilt 25..30 deg: every ray misses. The session stops right
after the coarse scan with exit code 2 and a message naming the window and what to do, keeps the
coarse scan, and a resume says the same thing without scanning again. The coarse stage's first
pass (every other row: 2 of the 3 rows, 10 of the window's 15 rays) returns nothing, so its
second pass shoots no row.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from session_helpers import WrappedDriver, scansim_url, small_config

from controller.cli import main
from controller.errors import EmptyScanError
from controller.exit_codes import ExitCode
from controller.session import driver_from_config, resume_session, start_session
from controller.session_keys import RasterKey
from controller.store import SessionStore

EMPTY = {"pan_deg": [100.0, 110.0], "tilt_deg": [25.0, 30.0], "step_deg": 2.0}


def _message_is_helpful(message: str) -> None:
    assert "the coarse scan got 0 return(s) from 10 rays" in message
    assert "pan 100:110, tilt 25:30 deg" in message
    assert "aim the head at the object" in message
    assert "check the window" in message
    assert "selscan resume" not in message


def test_an_empty_coarse_window_stops_with_a_named_error(tmp_path: Path) -> None:
    out = tmp_path / "s"
    outcome = start_session(small_config(out, coarse=EMPTY))
    assert isinstance(outcome.error, EmptyScanError)
    assert outcome.exit_code == ExitCode.USAGE
    _message_is_helpful(str(outcome.error))
    # Consistent: failed right after the coarse scan, which is kept whole; nothing after it ran.
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["state"] == "failed"
    assert (manifest["history"][-1]["from"], manifest["history"][-1]["to"]) == (
        "coarse_scanning",
        "failed",
    )
    assert manifest["stages"]["coarse"]["points"] == 0
    assert manifest["stages"]["coarse"]["rays"] == 10
    raster = SessionStore(out).read_raster(RasterKey.COARSE)
    assert raster.complete
    assert len(raster) == 10
    assert [k for k in SessionStore(out).rasters() if k.is_coarse] == [RasterKey.COARSE]
    assert not (out / "models").exists()
    assert not (out / "plans" / "level-1.json").exists()
    assert SessionStore(out).read_second_pass() == ()  # no row between is near a return
    assert not (out / "merged.ply").exists()
    assert manifest["runs"][-1]["error"].startswith("EmptyScanError: the coarse scan got 0")


def test_resume_says_the_same_without_scanning_again(tmp_path: Path) -> None:
    out = tmp_path / "s"
    start_session(small_config(out, coarse=EMPTY))
    wrapped: list[WrappedDriver] = []

    def factory(config):  # type: ignore[no-untyped-def]
        wrapped.append(WrappedDriver(driver_from_config(config)))
        return wrapped[-1]

    again = resume_session(out, driver_factory=factory)
    assert isinstance(again.error, EmptyScanError)
    assert again.exit_code == ExitCode.USAGE
    _message_is_helpful(str(again.error))
    assert wrapped[0].rasters == 0  # the stored coarse scan is complete: nothing is rescanned
    assert json.loads((out / "manifest.json").read_text())["state"] == "failed"


def test_the_cli_exits_2_with_the_message_and_no_resume_hint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s"
    code = main(["run", "--device", scansim_url("door"), "--pan=100:110", "--tilt=25:30",
                 "--coarse-step", "2", "--fine-step", "0.5", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == ExitCode.USAGE
    _message_is_helpful(err)
    assert "selscan resume" not in err
    assert "Traceback" not in err


def test_a_one_ray_window_with_a_return_is_not_said_to_miss_the_object(tmp_path: Path) -> None:
    """A window of one ray on the door gets a return: too few rays, but it does not miss."""
    out = tmp_path / "s"
    one_ray = {"pan_deg": [0.0, 0.5], "tilt_deg": [0.0, 0.5], "step_deg": 2.0}
    outcome = start_session(small_config(out, coarse=one_ray))
    assert isinstance(outcome.error, EmptyScanError)
    message = str(outcome.error)
    assert "the coarse scan got 1 return(s) from 1 rays" in message
    assert "misses" not in message
    assert "holds only 1 ray(s) on it: widen the window" in message
    assert "make the step smaller (coarse.step_deg, --coarse-step)" in message
