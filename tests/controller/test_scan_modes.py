"""``[scan]``: modes, speeds and accelerations per stage, their defaults on the identified head,
the estimates before a stage moves and the guards that refuse one (issue 11, sections 1, 2).
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import pytest
from session_helpers import small_config

from controller.cli import main
from controller.config import check_against_device, scan_settings, validate_config
from controller.errors import ConfigError
from controller.exit_codes import ExitCode
from controller.session import start_session
from controller.stage_time import estimate_stage, session_scans
from drivers.composite import CompositeScannerDriver
from drivers.interface import CONTINUOUS, STOP_AND_SHOOT, DeviceInfo
from drivers.serial_driver import SerialScannerDriver
from selscan.coarse_fill import every_row_between, first_pass
from selscan.windows import ScanWindow

DEG_PER_POS = 185.1428 / 3600
TOP = 2900 * DEG_PER_POS
FACTORY_ACCEL = 2000 * DEG_PER_POS
SMALL_RUN = ["run", "--device", "scansim://?scene=door", "--pan=-14:14", "--tilt=-10:10"]
ISSUE_WIDE = ["--pan=-158:158", "--tilt=-46:31", "--coarse-step", "0.1", "--fine-step", "0.06"]


def _head_info(name: str = "scanmodes") -> DeviceInfo:
    with SerialScannerDriver(f"scansim://{name}?scene=door") as driver:
        return driver.identify()


def _selscan(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(list(argv))
    return code, out.getvalue(), err.getvalue()


def _config(**scan: Any) -> Any:
    return validate_config({"scan": scan})


# ----------------------------------------------------------------- config and defaults


def test_the_default_is_continuous_serpentine_at_the_heads_top_speed_and_own_acceleration():
    info = _head_info()
    for settings in session_scans(_config(), info).values():
        assert (settings.mode, settings.serpentine) == (CONTINUOUS, True)
        assert settings.speed_deg_s == pytest.approx(TOP)
        assert settings.accel_deg_s2 == pytest.approx(FACTORY_ACCEL)
    assert session_scans(_config(mode="stop_and_shoot"), info)["fine"].serpentine is False


def test_coarse_and_fine_overrides_take_the_table_as_their_base():
    config = _config(
        mode="continuous", accel_deg_s2=300.0, fine={"accel_deg_s2": 600.0, "serpentine": False}
    )
    scans = session_scans(config, _head_info())
    assert scans["coarse"].accel_deg_s2 == 300.0
    assert scans["coarse"].serpentine is True
    assert (scans["fine"].accel_deg_s2, scans["fine"].serpentine) == (600.0, False)
    assert scans["fine"].mode == CONTINUOUS


def test_a_config_with_only_the_driver_option_mode_keeps_that_mode():
    config = validate_config({"driver": {"options": {"mode": 0}}})
    coarse = session_scans(config, _head_info())["coarse"]
    assert (coarse.mode, coarse.serpentine) == (STOP_AND_SHOOT, False)


def test_an_unknown_mode_is_named():
    with pytest.raises(ConfigError, match=r"scan\.mode: Input should be 'continuous' or"):
        _config(mode="sweep")


@pytest.mark.parametrize(
    ("scan", "message"),
    [
        ({"sweep_speed_deg_s": 200.0}, r"scan.coarse.sweep_speed_deg_s = 200 is outside what "),
        ({"fine": {"accel_deg_s2": 6000.0}}, r"scan.fine.accel_deg_s2 = 6000 is above the accel"),
    ],
)
def test_values_beyond_the_heads_bounds_are_refused_after_identification(scan, message):
    config = validate_config({"scan": scan, "coarse": {"step_deg": 1.0}})
    with pytest.raises(ConfigError, match=message):
        check_against_device(config, _head_info())


def test_a_stop_and_shoot_head_defaults_to_it_and_refuses_continuous():
    info = _head_info()
    composite = DeviceInfo(
        "PTU + LW20", "", "", "PTU+LWNX", info.pan, info.tilt, motion_bounds=info.motion_bounds
    )
    settings = scan_settings(_config().scan.stage("coarse"), composite)
    assert (settings.mode, settings.serpentine, settings.accel_deg_s2) == (
        STOP_AND_SHOOT,
        False,
        None,
    )
    with pytest.raises(ConfigError, match="scans stop_and_shoot only"):
        check_against_device(_config(mode="continuous"), composite)
    assert CompositeScannerDriver("loop://", rangefinder="loop://") is not None


# ----------------------------------------------------------------- sessions


def test_the_manifest_records_each_rasters_mode_and_the_head_runs_it(tmp_path: Path):
    config = small_config(tmp_path / "s", scan={"fine": {"mode": "stop_and_shoot"}})
    outcome = start_session(config)
    assert outcome.state == "done"
    manifest = json.loads((tmp_path / "s" / "manifest.json").read_text())
    stages = manifest["stages"]
    assert stages["coarse"]["scan"]["mode"] == CONTINUOUS
    assert stages["coarse"]["scan"]["speed_deg_s"] == pytest.approx(TOP)
    fine = stages["fine_scanning"]
    assert fine
    assert {roi["scan"]["mode"] for roi in fine.values()} == {STOP_AND_SHOOT}
    events = [json.loads(x) for x in (tmp_path / "s" / "events.jsonl").read_text().splitlines()]
    estimates = {e["stage"]: e for e in events if e["kind"] == "estimate"}
    # The model's estimate of each stage against the head's clock.
    coarse_s = stages["coarse"]["device_seconds"]
    assert estimates["coarse"]["device_seconds_estimate"] == pytest.approx(coarse_s, rel=0.05)
    fine_s = sum(roi["device_seconds"] for roi in fine.values())
    assert estimates["fine"]["device_seconds_estimate"] == pytest.approx(fine_s, rel=0.05)


def test_run_prints_the_coarse_estimate_before_the_stage_moves(tmp_path: Path):
    steps = ["--coarse-step", "2", "--fine-step", "1", "--mode", "stop-and-shoot"]
    code, _, err = _selscan(*SMALL_RUN, *steps, "--out", str(tmp_path / "s"))
    assert code == ExitCode.OK, err
    assert "selscan run: coarse stage: 140 rays, estimated " in err
    assert "of device time, stop-and-shoot at 149.1 deg/s, 102.9 deg/s^2" in err
    stages = json.loads((tmp_path / "s" / "manifest.json").read_text())["stages"]
    assert stages["coarse"]["scan"]["mode"] == STOP_AND_SHOOT


def test_dry_run_estimates_the_coarse_stage_and_moves_nothing(tmp_path: Path):
    url = "scansim://dryrun?scene=door"
    argv = ["run", "--device", url, "--pan=-22:24", "--tilt=-22:22", "--coarse-step", "1"]
    code, out, err = _selscan(*argv, "--out", str(tmp_path / "s"), "--dry-run", "--json")
    assert code == ExitCode.OK, err
    printed = json.loads(out)
    rule = tmp_path / "paper.toml"
    rule.write_text('[roi]\nstrategy = "paper"\noptions = {}\n')
    paper = _selscan(*argv, "--config", str(rule), "--dry-run", "--json")
    assert paper[0] == ExitCode.OK, paper[2]
    assert json.loads(paper[1])["rows_between"] == "returns"  # a map rule needs every row
    info = _head_info("dryrun")
    config = validate_config(
        {"coarse": {"pan_deg": [-22, 24], "tilt_deg": [-22, 22], "step_deg": 1.0}}
    )
    window = check_against_device(config, info).coarse_window
    # In two passes: at most the first pass and every row between in full.
    first = first_pass(window)
    assert first is not None
    worst = [first, every_row_between(window)]
    expected = estimate_stage("coarse", worst, info, session_scans(config, info)["coarse"])
    assert printed["coarse_passes"] == 2
    assert printed["rows_between"] == "cues"  # the default rule reads the first pass's cues
    assert printed["note"] is None
    assert printed["coarse_rays"] == window.n_points == expected.rays
    assert printed["coarse_device_seconds_estimate"] == pytest.approx(expected.seconds, abs=1e-3)
    assert printed["mode"] == CONTINUOUS
    assert printed["refused"] is None
    assert not (tmp_path / "s").exists()
    with SerialScannerDriver(url) as driver:  # the same emulated head, as the dry run left it
        assert driver.device_seconds() == 0.0
        assert driver._require_head().read_position() == (0, 0)


def test_dry_run_says_why_a_short_window_is_shot_in_one_pass(tmp_path: Path):
    argv = ["run", "--device", "scansim://?scene=door", "--pan=-5:5", "--tilt=0:1"]
    code, out, err = _selscan(*argv, "--coarse-step", "1", "--out", str(tmp_path / "s"),
                              "--dry-run")  # fmt: skip
    assert code == ExitCode.OK, err
    assert "note: the coarse window has 2 row(s), so it is shot in one pass" in out


def test_the_issue_wide_window_is_refused_over_four_device_hours_unless_confirmed(
    tmp_path: Path,
):
    base = ["run", "--device", "scansim://?scene=door", *ISSUE_WIDE, "--mode", "stop-and-shoot"]
    code, out, _ = _selscan(*base, "--dry-run", "--json")
    printed = json.loads(out)
    assert code == ExitCode.OK
    assert printed["coarse_rays"] == 2_301_677
    assert printed["coarse_device_seconds_estimate"] > 4 * 3600
    assert "over the 4-hour guard" in printed["refused"]
    code, _, err = _selscan(*base, "--out", str(tmp_path / "s"))
    assert code == ExitCode.USAGE
    hours = printed["coarse_device_seconds_estimate"] / 3600
    assert f"coarse stage: 2,301,677 rays, estimated {hours:.1f} h (" in err
    assert "over the 4-hour guard; check the window and the coarse step" in err
    assert "run it anyway with --yes" in err
    manifest = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert "coarse" not in manifest["stages"]  # refused before the coarse raster began


def test_a_stage_over_the_device_time_budget_is_refused_with_its_estimate(tmp_path: Path):
    door = ["--pan=-22:24", "--tilt=-22:22", "--coarse-step", "1"]
    code, _, err = _selscan(
        *SMALL_RUN[:3], *door, "--max-device-seconds", "30", "--out", str(tmp_path / "s")
    )
    assert code == ExitCode.USAGE
    assert "selscan run: failed: coarse stage: 2,208 rays, estimated " in err
    assert "more than the 30.0 s left of the device-time budget (30 s, --max-device-seconds" in err


def test_a_fine_stage_over_what_is_left_is_refused(tmp_path: Path):
    # The coarse stage (33.5 device s, its door's window opening probed) fits and leaves 2.5 s,
    # which the planner turns into rays
    # at the coarse stage's seconds per ray. The fine stage crawls at 2 deg/s, stop-and-shoot:
    # the move to any region's first point alone is over what is left, so however the level
    # is trimmed nothing fits, and the guard refuses it with its estimate.
    config = small_config(
        tmp_path / "s",
        budget={"device_seconds": 36.0},
        scan={"fine": {"mode": "stop_and_shoot", "sweep_speed_deg_s": 2.0}},
        coarse__step_deg=1.0,
    )
    outcome = start_session(config)
    assert outcome.exit_code == ExitCode.USAGE
    assert "fine stage: " in str(outcome.error)
    assert "left of the device-time budget (36 s" in str(outcome.error)
    assert outcome.result["points_coarse"] > 0


def test_a_fine_stage_over_what_is_left_is_trimmed_to_the_regions_that_fit(tmp_path: Path):
    # Six regions, the first (by value) the largest. At the points the coarse stage's time per
    # ray allows, the stop-and-shoot plan is over what is left; planned again with fewer rays,
    # the largest goes over budget, the others are scanned, and the session ends in budget.
    budget = 50.0
    out = tmp_path / "s"
    stop_and_shoot = {"fine": {"mode": "stop_and_shoot"}}
    config = small_config(
        out, budget={"device_seconds": budget}, scan=stop_and_shoot, coarse__step_deg=1.0
    )
    outcome = start_session(config)
    assert outcome.state == "done", outcome.error
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["device_seconds"] <= budget
    plan = json.loads((out / "plans" / "level-1.json").read_text())
    free_out = tmp_path / "free"
    assert (
        start_session(small_config(free_out, scan=stop_and_shoot, coarse__step_deg=1.0)).state
        == "done"
    )
    free = json.loads((free_out / "plans" / "level-1.json").read_text())
    assert len(plan["rois"]) > 0
    assert sum(r["points"] for r in plan["rois"]) < sum(r["points"] for r in free["rois"])
    assert plan["over_budget"] == [free["rois"][0]["roi_id"]]
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    fine = [e for e in events if e["kind"] == "estimate" and e.get("stage") == "fine"]
    coarse_s = manifest["stages"]["coarse"]["device_seconds"]
    assert fine[0]["device_seconds_estimate"] <= budget - coarse_s


def test_window_estimate_shrinks_with_the_rows_already_stored():
    info = _head_info()
    window = ScanWindow(-10.0, 10.0, -5.0, 5.0, 1.0, 1.0)
    settings = session_scans(_config(), info)["coarse"]
    whole = estimate_stage("coarse", [window], info, settings)
    half = estimate_stage("coarse", [window], info, settings, done_rows=[window.n_rows // 2])
    assert whole.seconds is not None
    assert half.seconds == pytest.approx(whole.seconds * (1 - (window.n_rows // 2) / window.n_rows))
    assert half.rays == window.n_points - (window.n_rows // 2) * window.n_cols


def test_raster_runs_continuous_by_default_and_stop_and_shoot_on_request():
    argv = ["raster", "--device", "scansim://?scene=door&noise=0", "--pan=-6:6", "--tilt=-3:3"]
    runs = {}
    for mode in ("", "stop-and-shoot", "continuous"):
        extra = ["--mode", mode] if mode else []
        code, out, err = _selscan(*argv, "--step", "0.5", "--json", *extra)
        assert code == ExitCode.OK, err
        runs[mode] = json.loads(out)
    assert runs[""]["mode"] == runs["continuous"]["mode"] == CONTINUOUS
    assert runs["stop-and-shoot"]["mode"] == STOP_AND_SHOOT
    assert runs[""]["serpentine"] is True
    assert runs["stop-and-shoot"]["serpentine"] is False
    assert runs["stop-and-shoot"]["points"] == runs[""]["points"] > 0
    assert runs["stop-and-shoot"]["device_seconds"] > 2 * runs[""]["device_seconds"]
    # The driver option alone keeps the driver's own mode bits (tools that set them).
    code, out, _ = _selscan(*argv, "--step", "0.5", "--json", "--option", "mode=0")
    assert code == ExitCode.OK
    assert "mode" not in json.loads(out)
    assert json.loads(out)["device_seconds"] == pytest.approx(
        runs["stop-and-shoot"]["device_seconds"], rel=0.05
    )


def test_a_rebuild_without_the_head_checks_the_scan_settings_against_the_recorded_one(
    tmp_path: Path,
):
    from controller.session import resume_session

    scan = {"mode": "continuous", "sweep_speed_deg_s": 100.0, "accel_deg_s2": 500.0}
    config = small_config(tmp_path / "s", scan=scan)
    assert start_session(config).state == "done"
    merged = tmp_path / "s" / "merged.ply"
    original = merged.read_bytes()
    merged.unlink()

    def no_head(config: Any) -> Any:
        raise AssertionError("the rebuild asked for the head's driver")

    outcome = resume_session(tmp_path / "s", rebuild=True, driver_factory=no_head)
    assert outcome.state == "done", outcome.error
    assert merged.read_bytes() == original
    device = json.loads((tmp_path / "s" / "manifest.json").read_text())["device"]
    assert device["scan_modes"] == [STOP_AND_SHOOT, CONTINUOUS]
    assert device["motion_bounds"]["pan"]["max_speed_deg_s"] == pytest.approx(TOP)


def test_the_level_budget_keeps_points_and_seconds_apart():
    from controller.config import validate_config
    from controller.level_plan import level_budget

    both = validate_config({"budget": {"points": 10_000, "device_seconds": 100.0}})
    b = level_budget(both, rays_so_far=2_000, device_seconds_so_far=40.0)
    # 60 s left at the 0.02 s per ray measured so far is 3,000 rays: the strategy's budget.
    assert (b.rays, b.points, b.seconds) == (3_000, 8_000, 60.0)
    spent = level_budget(both, rays_so_far=12_000, device_seconds_so_far=40.0)
    assert (spent.rays, spent.points) == (0, 0)
    assert level_budget(validate_config({}), 2_000, 40.0) == level_budget(validate_config({}), 0, 0)
    assert level_budget(validate_config({}), 2_000, 40.0).rays is None
