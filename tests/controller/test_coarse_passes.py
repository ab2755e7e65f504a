"""The coarse stage in two passes (``[coarse] two_pass``), on the emulated head.

The first pass shoots every other coarse row, the second the rows between only where the first
returned (``[coarse] second_pass = "returns"``): fewer rays and less head time for the same
regions; or only where the first pass's rows show a cue (``"cues"``, the default): fewer still,
for the same feature completeness; a session interrupted in either pass resumes to the model an
uninterrupted one makes; a session begun before two passes existed ends in one, and one begun
before the cues plans its rows between where the first pass returned.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller import job as job_module
from controller import level_plan
from controller.coarse_passes import rows_between_form, rows_between_words, second_pass_note
from controller.commands.status import collect
from controller.errors import ConfigError
from controller.exit_codes import ExitCode
from controller.report.data import load_session
from controller.report.figures import coarse_figure
from controller.resume_checks import config_digests
from controller.session import driver_from_config, resume_session, start_session
from controller.session_keys import ModelKey, RasterKey
from controller.store import SessionStore
from selscan.cloud_io import read_cloud
from selscan.coarse_fill import every_row_between
from selscan.evaluation import GroundTruth, evaluate_cloud
from selscan.fill_cues import FillCues
from selscan.windows import ScanWindow
from sim_device.scenes import build_scene
from tests.controller.session_helpers import (
    AbortAfterCoarse,
    WrappedDriver,
    assert_same_model,
    small_config,
)

SCENE = "figurine"  # a small object in its window: the rows between hold background
RES = 185.1428 / 3600
#: Coarse and fine steps of 20 and 5 positions: the coarse rows are shot at the fine pan step
#: too (``[coarse] dense_rows``), as by default wherever the fine step divides the coarse one.
STEPS = {"coarse__step_deg": 20 * RES, "fine__step_deg": 5 * RES}


def _events(out: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]


def _manifest(out: Path) -> dict[str, Any]:
    return json.loads((out / "manifest.json").read_text())


def _selections(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The strategy's own plans (its windows before the sweeps, which start where the coarse
    stage left the head: the passes change that), as the sessions select them."""
    seen: list[Any] = []
    real = level_plan.make_strategy

    class Recorded:
        def __init__(self, strategy: Any) -> None:
            self.strategy = strategy

        def __getattr__(self, name: str) -> Any:
            return getattr(self.strategy, name)

        def select(self, *args: Any, **kwargs: Any) -> Any:
            result = self.strategy.select(*args, **kwargs)
            seen.append(result.plan)
            return result

    def recorded(name: str, options: dict[str, Any]) -> Any:
        return Recorded(real(name, options))

    monkeypatch.setattr(level_plan, "make_strategy", recorded)
    return seen


def _run(out: Path, **overrides: Any) -> dict[str, Any]:
    outcome = start_session(small_config(out, SCENE, **{**STEPS, **overrides}))
    assert outcome.state == "done", outcome.error
    return _manifest(out)


def test_two_passes_shoot_fewer_rays_in_less_time_for_the_same_regions(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    two, one = tmp_path / "two", tmp_path / "one"
    selections = _selections(monkeypatch)
    # Without probe columns (tests/controller/test_probe_columns_session.py has them): the
    # same regions only if the second pass holds nothing the one pass lacks.
    m_two = _run(two, coarse__probe_gaps=False, coarse__second_pass="returns")
    m_one = _run(one, coarse__two_pass=False)
    first = json.loads((two / "rasters" / "coarse" / "window.json").read_text())
    whole = json.loads((one / "rasters" / "coarse" / "window.json").read_text())
    assert first["tilt_step_deg"] == pytest.approx(2 * whole["tilt_step_deg"])
    assert first["pan_step_deg"] == whole["pan_step_deg"] == 5 * RES
    assert (two / "rasters" / "coarse-W001" / "window.json").exists()
    assert not list(one.glob("rasters/coarse-W*"))
    c_two, c_one = m_two["stages"]["coarse"], m_one["stages"]["coarse"]
    assert c_two["rays"] < 0.9 * c_one["rays"]
    assert c_two["device_seconds"] < c_one["device_seconds"]
    # The rows between hold the same returns where they were shot: the same regions.
    assert c_two["points"] == c_one["points"]
    assert len(selections) == 2
    assert selections[0].windows
    assert selections[0] == selections[1]
    # The coarse cloud is in raster order, so the map trains on its returns as in one pass.
    maps = [SessionStore.open(out).read_model(ModelKey.COARSE) for out in (two, one)]
    assert maps[0] is not None
    assert maps[1] is not None
    np.testing.assert_array_equal(maps[0][0].nodes, maps[1][0].nodes)
    # Both estimates cover the whole stage: first at most, then within 5 % of the clock.
    coarse = [e for e in _events(two) if e["kind"] == "estimate" and e["stage"] == "coarse"]
    assert len(coarse) == 2
    assert "at most" in coarse[0]["detail"]
    assert coarse[0]["device_seconds_estimate"] >= coarse[1]["device_seconds_estimate"]
    seconds = c_two["device_seconds"]
    assert coarse[1]["device_seconds_estimate"] == pytest.approx(seconds, rel=0.05)
    summary = next(e for e in _events(two) if e["kind"] == "stage_summary")
    assert summary["passes"] == 2
    # The coarse cloud holds the returns of both passes, and the report and status say so.
    assert len(read_cloud(two / "clouds" / "coarse.ply").points) == c_two["points"]
    view = load_session(two)
    assert view.coarse.shape[0] == c_two["points"]
    assert view.coarse_rays == c_two["rays"]
    assert f"rows {20 * RES:.4g} deg apart, shot every {5 * RES:.4g} deg, in two passes" in (
        coarse_figure(view).caption
    )
    status = collect(two)
    assert status["coarse_second_pass"] == len(list(two.glob("rasters/coarse-W*"))) >= 1
    assert collect(one)["coarse_second_pass"] == 0


class AbortInSecondPass:
    """Aborts the session once the second pass's second raster has begun (its first is whole)."""

    job: Any = None

    def attach(self, job: Any) -> None:
        self.job = job

    def on_job_event(self, event: dict[str, Any]) -> None:
        if event["kind"] == "block" and event.get("key") == RasterKey.coarse_pass(2).name:
            self.job.request_abort()


def test_a_resume_shoots_the_second_pass_as_first_planned(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    _run(whole)
    listener = AbortInSecondPass()
    config = small_config(cut, SCENE, **STEPS)
    assert start_session(config, listeners=[listener], on_job=listener.attach).state == "aborted"
    plan = json.loads((cut / "plans" / "coarse-second-pass.json").read_text())
    assert len(plan["windows"]) >= 2
    assert collect(cut)["coarse_second_pass"] == len(plan["windows"])
    # A first-pass chunk damaged on disk is set aside and shot again; the second pass is not
    # planned again from the new shots (nor from the head's timing now): it is read back.
    chunk = sorted((cut / "rasters" / "coarse").glob("rows-*.npz"))[0]
    chunk.write_bytes(chunk.read_bytes()[:100])

    def planned_again(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the second pass was planned again")

    monkeypatch.setattr(job_module, "second_pass", planned_again)
    again = resume_session(cut)
    assert again.state == "done", again.error
    assert list((cut / "quarantine").rglob("*.npz"))
    assert_same_model(whole, cut)


def test_a_window_too_short_for_two_passes_is_shot_in_one_and_says_so(tmp_path: Path) -> None:
    out = tmp_path / "s"
    _run(out, coarse__tilt_deg=[-1.5, 0.5])  # two coarse rows of 1.03 deg
    assert not list(out.glob("rasters/coarse-W*"))
    notes = [e["message"] for e in _events(out) if e["kind"] == "note"]
    assert any("has 2 row(s), so it is shot in one pass" in n for n in notes), notes


@pytest.mark.parametrize("stop", [AbortInSecondPass, AbortAfterCoarse])
def test_a_session_stopped_in_the_coarse_stage_resumes_to_the_same_model(
    tmp_path: Path, stop: type
) -> None:
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    _run(whole)
    listener = stop()
    config = small_config(cut, SCENE, **STEPS)
    outcome = start_session(config, listeners=[listener], on_job=listener.attach)
    assert outcome.state == "aborted"
    assert (cut / "rasters" / "coarse-W001").exists()
    assert resume_session(cut).state == "done"
    assert_same_model(whole, cut)


def test_a_session_begun_before_two_passes_is_finished_in_one(tmp_path: Path) -> None:
    out = tmp_path / "old"
    listener = AbortAfterCoarse()
    config = small_config(out, SCENE, **STEPS, coarse__two_pass=False)
    assert start_session(config, listeners=[listener], on_job=listener.attach).state == "aborted"
    manifest = _manifest(out)
    del manifest["config"]["coarse"]["two_pass"]  # as a selscan before two passes wrote it
    manifest["config_digests"] = config_digests(manifest["config"])
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert resume_session(out).state == "done"
    assert not list(out.glob("rasters/coarse-W*"))
    reference = tmp_path / "ref"
    _run(reference, coarse__two_pass=False)
    assert_same_model(reference, out)


def test_second_pass_raster_keys_name_and_parse_themselves() -> None:
    key = RasterKey.coarse_pass(3)
    assert key.name == "coarse-W003"
    assert key.is_coarse
    assert RasterKey.parse("coarse-W003") == key
    assert RasterKey.parse("coarse-W000") is None
    assert RasterKey.parse("coarse-W3") is None
    assert RasterKey.parse("coarse") == RasterKey.COARSE
    with pytest.raises(ValueError, match="from 1"):
        RasterKey.coarse_pass(0)


def test_a_rebuild_without_the_head_remakes_the_model_from_both_passes(tmp_path: Path) -> None:
    out = tmp_path / "s"
    _run(out)
    merged = out / "merged.ply"
    original = merged.read_bytes()
    merged.unlink()
    (out / "plans" / "level-1.json").unlink()  # planned again from both passes' rows

    def no_head(config: Any) -> Any:
        raise AssertionError("the rebuild asked for the head's driver")

    outcome = resume_session(out, rebuild=True, driver_factory=no_head)
    assert outcome.state == "done", outcome.error
    assert merged.read_bytes() == original


def _cut_in_second_pass(out: Path) -> dict[str, Any]:
    listener = AbortInSecondPass()
    config = small_config(out, SCENE, **STEPS)
    assert start_session(config, listeners=[listener], on_job=listener.attach).state == "aborted"
    return json.loads((out / "plans" / "coarse-second-pass.json").read_text())


@pytest.mark.parametrize(
    "damage",
    [
        lambda plan: "{not json",
        lambda plan: json.dumps({"windows": 5}),
        lambda plan: json.dumps(  # a raster moved off the grid of the rows between
            {"windows": [{**plan["windows"][0], "tilt_min_deg": 0.01234}, *plan["windows"][1:]]}
        ),
        lambda plan: json.dumps({"windows": [{**plan["windows"][0], "by_columns": True}]}),
    ],
)
def test_a_damaged_second_pass_plan_is_set_aside_and_planned_again(
    tmp_path: Path, damage: Any
) -> None:
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    _run(whole)
    plan = _cut_in_second_pass(cut)
    (cut / "plans" / "coarse-second-pass.json").write_text(damage(plan))
    again = resume_session(cut)
    assert again.state == "done", again.error
    assert list((cut / "quarantine").rglob("coarse-second-pass.json*"))
    assert json.loads((cut / "plans" / "coarse-second-pass.json").read_text()) == plan
    assert_same_model(whole, cut)


def test_a_second_pass_plan_that_drops_a_begun_raster_is_refused_by_name(tmp_path: Path) -> None:
    cut = tmp_path / "cut"
    plan = _cut_in_second_pass(cut)
    edited = {"windows": plan["windows"][:1]}  # valid, but coarse-W002 is already begun
    (cut / "plans" / "coarse-second-pass.json").write_text(json.dumps(edited))
    again = resume_session(cut)
    assert again.state == "failed"
    message = str(again.error)
    assert "coarse-second-pass.json" in message
    assert "rasters/coarse-W002" in message
    assert "restore the plan" in message
    assert again.exit_code != 0


class AbortInFirstPass:
    """Aborts the session at the first pass's first block (its second pass not planned)."""

    job: Any = None

    def attach(self, job: Any) -> None:
        self.job = job

    def on_job_event(self, event: dict[str, Any]) -> None:
        if event["kind"] == "block" and event.get("key") == RasterKey.COARSE.name:
            self.job.request_abort()


class Untimed(WrappedDriver):
    """The emulated head, as one that reports no timing."""

    def open(self) -> Any:
        return dataclasses.replace(self.inner.open(), timing=None)

    def identify(self) -> Any:
        return dataclasses.replace(self.inner.identify(), timing=None)


def test_a_second_pass_left_unplanned_needs_a_head_that_reports_timing(tmp_path: Path) -> None:
    out = tmp_path / "s"
    listener = AbortInFirstPass()
    config = small_config(out, SCENE)  # coarse rows at the coarse step: no timing needed there
    assert start_session(config, listeners=[listener], on_job=listener.attach).state == "aborted"
    again = resume_session(out, driver_factory=lambda c: Untimed(driver_from_config(c)))
    assert isinstance(again.error, ConfigError)
    assert "second pass is not planned yet, but the head reports no timing" in str(again.error)
    assert again.exit_code == ExitCode.USAGE
    assert not (out / "plans" / "coarse-second-pass.json").exists()
    assert resume_session(out).state == "done"  # on a head that reports it, it goes on


def _feature_completeness(out: Path, scene: str) -> float:
    """The merged model's feature completeness at tau = 0.25 % D against the scene's mesh."""
    mesh = build_scene(scene)
    truth = GroundTruth(mesh.vertices, mesh.triangles, seed=0, max_samples=100_000)
    points = np.asarray(read_cloud(out / "merged.ply").points, dtype=np.float64)
    return 100 * evaluate_cloud(points, truth).at(0.0025).feature_completeness


def test_the_cue_second_pass_skips_smooth_parts_for_the_same_feature_completeness(
    tmp_path: Path,
) -> None:
    # The door's panels are flat: between two first-pass rows across a panel, the row between
    # adds a sample no cue would flag.
    cues, returns = tmp_path / "cues", tmp_path / "returns"
    m_cues = _run_scene(cues, "door")
    m_returns = _run_scene(returns, "door", coarse__second_pass="returns")
    assert m_cues["config"]["coarse"]["second_pass"] == "cues"  # the default, recorded
    c_cues, c_returns = m_cues["stages"]["coarse"], m_returns["stages"]["coarse"]
    assert c_cues["rays"] < 0.9 * c_returns["rays"]
    assert c_cues["device_seconds"] < c_returns["device_seconds"]
    # The rows between are where the two differ (the first passes are the same).
    assert len(_second_pass_poses(cues)) < 0.8 * len(_second_pass_poses(returns))
    # The session is faster, and its model as complete on the door's features.
    assert m_cues["device_seconds"] < m_returns["device_seconds"]
    fc_cues = _feature_completeness(cues, "door")
    fc_returns = _feature_completeness(returns, "door")
    assert fc_cues >= fc_returns - 1.0
    status = collect(cues)
    assert status["coarse_second_pass"] >= 1
    assert status["coarse_rows_between"] == "cues"  # recorded with the plan
    assert collect(returns)["coarse_rows_between"] == "returns"
    assert "show an edge, a crease" in coarse_figure(load_session(cues)).caption
    # A plan stored before the form was recorded was planned where the first pass returned.
    plan_path = cues / "plans" / "coarse-second-pass.json"
    plan = json.loads(plan_path.read_text())
    del plan["rows_between"]
    plan_path.write_text(json.dumps(plan))
    assert collect(cues)["coarse_rows_between"] == "returns"
    assert "where the first pass returned" in coarse_figure(load_session(cues)).caption


def test_a_second_pass_of_every_row_between_says_so() -> None:
    window = ScanWindow(0.0, 10.0, 0.0, 10.0, 0.5, 1.0)
    every = every_row_between(window)
    assert rows_between_form(window, (every,), FillCues()) == "all"
    assert rows_between_form(window, (every,), None) == "all"
    part = dataclasses.replace(every, pan_max_deg=5.0)
    assert rows_between_form(window, (part,), FillCues()) == "cues"
    assert rows_between_form(window, (part,), None) == "returns"
    assert rows_between_form(window, (), FillCues()) == "cues"
    assert "in full" in second_pass_note("all")
    assert rows_between_words(None) == rows_between_words("returns")
    assert rows_between_words("unheard of") == rows_between_words("returns")


def _run_scene(out: Path, scene: str, **overrides: Any) -> dict[str, Any]:
    outcome = start_session(small_config(out, scene, **{**STEPS, **overrides}))
    assert outcome.state == "done", outcome.error
    return _manifest(out)


def _second_pass_poses(out: Path) -> set[tuple[float, float]]:
    """The (pan, tilt) poses of a session's second-pass rows, rounded to micro-degrees."""
    poses = set()
    store = SessionStore.open(out)
    for key in store.coarse_rasters()[1:]:
        w = store.read_window(key)
        if w is None or w.by_columns:
            continue
        for t in w.tilt_values():
            for p in w.pan_values():
                poses.add((round(p, 6), round(t, 6)))
    return poses


def test_a_session_begun_before_the_cues_plans_its_rows_between_where_it_returned(
    tmp_path: Path,
) -> None:
    # Stopped after its first pass, before its second was planned, by a selscan that shot the
    # rows between wherever the first pass returned: it resumes as it began.
    reference, out = tmp_path / "ref", tmp_path / "old"
    _run_scene(reference, "door", coarse__second_pass="returns")
    listener = AbortInSecondPass()
    config = small_config(out, "door", **STEPS, coarse__second_pass="returns")
    assert start_session(config, listeners=[listener], on_job=listener.attach).state == "aborted"
    for raster in out.glob("rasters/coarse-W*"):
        shutil.rmtree(raster)
    (out / "plans" / "coarse-second-pass.json").unlink()
    manifest = _manifest(out)
    del manifest["config"]["coarse"]["second_pass"]  # as a selscan before the cues wrote it
    manifest["config_digests"] = config_digests(manifest["config"])
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert resume_session(out).state == "done"
    assert_same_model(reference, out)


def test_a_map_rule_shoots_the_rows_between_wherever_the_first_pass_returned(
    tmp_path: Path,
) -> None:
    # The paper's rule reads a map of every coarse return: the cue form would thin it where the
    # surface is smooth, so `second_pass = "cues"` shoots what "returns" does for it.
    cues, returns = tmp_path / "cues", tmp_path / "returns"
    _run_scene(cues, "door", roi__strategy="paper")
    _run_scene(returns, "door", roi__strategy="paper", coarse__second_pass="returns")
    assert _second_pass_poses(cues) == _second_pass_poses(returns)
    assert_same_model(cues, returns)
    notes = [e.get("detail") or "" for e in _events(cues) if e["kind"] == "estimate"]
    assert any("where the first pass returned" in n for n in notes), notes
    assert "where the first pass returned" in coarse_figure(load_session(cues)).caption
