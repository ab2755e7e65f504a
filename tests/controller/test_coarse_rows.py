"""Continuous coarse rows shot at the fine pan step (``[coarse] dense_rows``), emulated.

The shots cost no head time, the strategies see the coarse grid they always saw (and every
shot beside it, for the thin parts between its columns), the merged model keeps every shot,
and level 1 leaves out the poses those rows measured.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller import level_plan
from controller.session import resume_session, start_session
from tests.controller.session_helpers import (
    AbortAfterCoarse,
    assert_same_model,
    merged_arrays,
    small_config,
)

RES = 185.1428 / 3600
#: Steps of whole positions where the fine one divides the coarse one (20 and 5 positions); one
#: coarse pass (two passes with dense rows: test_coarse_passes.py).
STEPS = {"coarse__step_deg": 20 * RES, "fine__step_deg": 5 * RES, "coarse__two_pass": False}


def _run(out: Path, **overrides: Any) -> dict[str, Any]:
    outcome = start_session(small_config(out, **{**STEPS, **overrides}))
    assert outcome.state == "done", outcome.error
    return json.loads((out / "manifest.json").read_text())


def _coarse_window(out: Path) -> dict[str, Any]:
    return json.loads((out / "rasters" / "coarse" / "window.json").read_text())


def _plan(out: Path) -> dict[str, Any]:
    return json.loads((out / "plans" / "level-1.json").read_text())


def test_dense_rows_are_free_keep_the_selection_and_skip_measured_poses(tmp_path: Path) -> None:
    dense, plain = tmp_path / "dense", tmp_path / "plain"
    m_dense, m_plain = _run(dense), _run(plain, coarse__dense_rows=False)
    w_dense, w_plain = _coarse_window(dense), _coarse_window(plain)
    assert w_plain["pan_step_deg"] == w_plain["tilt_step_deg"]
    assert w_dense["pan_step_deg"] * 4 == w_plain["pan_step_deg"]
    assert w_dense["tilt_step_deg"] == w_plain["tilt_step_deg"]
    c_dense, c_plain = m_dense["stages"]["coarse"], m_plain["stages"]["coarse"]
    # Four times the shots for at most 1 % more head time (here: none).
    assert c_dense["rays"] > 3.9 * c_plain["rays"]
    assert c_dense["device_seconds"] <= c_plain["device_seconds"] * 1.01
    # The strategy saw the same coarse grid: the same regions, with the same values (the door
    # has no part thinner than a coarse step, so the thin-parts cue adds none: tested apart).
    regions = [[(r["roi_id"], r["value"]) for r in _plan(out)["rois"]] for out in (dense, plain)]
    assert regions[0] == regions[1]
    # Every coarse-row shot is in the model or was shot again by a fine window.
    model = merged_arrays(dense)
    coarse = model["level"] == 0
    assert int(coarse.sum()) > int((merged_arrays(plain)["level"] == 0).sum())
    # Level 1 rescans fewer poses, and the whole session costs less head time.
    assert sum(r["points"] for r in _plan(dense)["rois"]) < sum(
        r["points"] for r in _plan(plain)["rois"]
    )
    assert m_dense["device_seconds"] < m_plain["device_seconds"]
    tilts = np.unique(np.round(model["tilt"][coarse] / RES)).astype(int)
    assert np.all((tilts - tilts.min()) % 20 == 0)  # coarse points lie on coarse rows only


def test_stop_and_shoot_coarse_rows_stay_at_the_coarse_step(tmp_path: Path) -> None:
    # Each stop-and-shoot shot costs a step and a settle: denser rows would not be free.
    out = tmp_path / "s"
    _run(out, scan={"coarse": {"mode": "stop_and_shoot"}})
    window = _coarse_window(out)
    assert window["pan_step_deg"] == window["tilt_step_deg"]


def test_a_session_cut_after_its_dense_coarse_rows_resumes_to_the_same_model(
    tmp_path: Path,
) -> None:
    whole = tmp_path / "whole"
    _run(whole)

    cut = tmp_path / "cut"
    trigger = AbortAfterCoarse()
    config = small_config(cut, **STEPS)
    assert start_session(config, listeners=[trigger], on_job=trigger.attach).state == "aborted"
    again = resume_session(cut)
    assert again.state == "done", again.error
    assert _coarse_window(cut) == _coarse_window(whole)
    assert _plan(cut) == _plan(whole)
    assert_same_model(cut, whole)


def test_steps_that_do_not_divide_get_a_note_naming_the_coarse_step_that_would(
    tmp_path: Path,
) -> None:
    out = tmp_path / "s"
    config = small_config(out, coarse__step_deg=1.0, fine__step_deg=0.25, coarse__two_pass=False)
    outcome = start_session(config)
    assert outcome.state == "done", outcome.error
    window = _coarse_window(out)
    assert window["pan_step_deg"] == window["tilt_step_deg"]  # 19 positions, and 5 for fine
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    notes = [e["message"] for e in events if e["kind"] == "note"]
    assert any(
        "does not divide the coarse one (19)" in n and "coarse step of 20 positions" in n
        for n in notes
    ), notes


def test_the_report_says_how_the_coarse_rows_were_shot(tmp_path: Path) -> None:
    from controller.report.data import load_session
    from controller.report.figures import coarse_figure

    dense, plain = tmp_path / "dense", tmp_path / "plain"
    _run(dense)
    _run(plain, coarse__dense_rows=False)
    caption = coarse_figure(load_session(dense)).caption
    assert f"rows {20 * RES:.4g} deg apart, shot every {5 * RES:.4g} deg" in caption
    assert f", {20 * RES:.4g} deg step" in coarse_figure(load_session(plain)).caption


def test_a_rebuild_without_the_head_remakes_the_dense_row_model_byte_for_byte(
    tmp_path: Path,
) -> None:
    out = tmp_path / "s"
    _run(out)
    merged = out / "merged.ply"
    original = merged.read_bytes()
    merged.unlink()
    (out / "plans" / "level-1.json").unlink()  # planned again from the stored dense rows

    def no_head(config: Any) -> Any:
        raise AssertionError("the rebuild asked for the head's driver")

    outcome = resume_session(out, rebuild=True, driver_factory=no_head)
    assert outcome.state == "done", outcome.error
    assert merged.read_bytes() == original


def test_a_points_budget_keeps_the_coarse_rows_at_the_coarse_step(tmp_path: Path) -> None:
    # A points budget counts every ray fired: free shots would still spend it.
    out = tmp_path / "s"
    _run(out, budget={"points": 100_000})
    window = _coarse_window(out)
    assert window["pan_step_deg"] == window["tilt_step_deg"]


def test_status_says_the_coarse_rows_were_shot_at_the_fine_pan_step(
    tmp_path: Path, capsys: Any
) -> None:
    from controller.cli import main

    dense, plain = tmp_path / "dense", tmp_path / "plain"
    _run(dense)
    _run(plain, coarse__dense_rows=False)
    assert main(["status", str(dense)]) == 0
    lines = capsys.readouterr().out.splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("coarse "))
    assert lines[at + 1].strip() == f"its rows shot every {5 * RES:.6g} deg (dense rows)"
    assert main(["status", str(plain), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["coarse_shots_deg"] is None


class _Recording:
    """A strategy that records what it was given, then selects as ``inner`` does."""

    def __init__(self, inner: Any, seen: list[tuple[Any, Any]]) -> None:
        self.inner, self.seen, self.name = inner, seen, inner.name

    def select(self, scan: Any, model: Any, request: Any) -> Any:
        self.seen.append((scan, request.row_shots))
        return self.inner.select(scan, model, request)


@pytest.fixture
def seen(monkeypatch: pytest.MonkeyPatch) -> list[tuple[Any, Any]]:
    """(scan, row_shots) of every selection the sessions of a test make, in order."""
    calls: list[tuple[Any, Any]] = []
    real = level_plan.make_strategy
    monkeypatch.setattr(
        level_plan, "make_strategy", lambda name, options: _Recording(real(name, options), calls)
    )
    return calls


def test_the_strategy_is_handed_every_shot_of_the_dense_rows(
    tmp_path: Path, seen: list[tuple[Any, Any]]
) -> None:
    manifest = _run(tmp_path / "dense")
    (scan, rows), *_ = seen
    assert rows is not None
    assert rows.pan_deg.size == manifest["stages"]["coarse"]["rays"]
    assert scan.step_deg == pytest.approx(4 * rows.step_deg)  # the grid: every 4th column
    seen.clear()
    _run(tmp_path / "plain", coarse__dense_rows=False)
    assert seen
    assert seen[0][1] is None


def test_only_the_first_level_is_handed_the_rows(
    tmp_path: Path, seen: list[tuple[Any, Any]]
) -> None:
    _run(tmp_path / "two", levels=2, fine__step_deg=10 * RES)  # level 2: 5 positions
    first, *later = seen
    assert first[1] is not None
    assert later  # the second level selected on the first level's clouds, without rows
    assert all(rows is None for _, rows in later)


def test_row_bands_rescan_fewer_poses_for_the_same_regions(tmp_path: Path) -> None:
    """The rule places the door's silhouettes and steps by the dense rows (``row_bands``, on by
    default): the same regions, fewer fine rays, less head time."""
    banded, whole = tmp_path / "banded", tmp_path / "whole"
    m_banded = _run(banded)
    m_whole = _run(whole, roi__options={"row_bands": False})
    plans = [_plan(out) for out in (banded, whole)]
    assert [(r["roi_id"], r["value"]) for r in plans[0]["rois"]] == [
        (r["roi_id"], r["value"]) for r in plans[1]["rois"]
    ]
    assert plans[0]["rays"] < plans[1]["rays"]
    fine = [
        sum(r["device_seconds"] for r in m["stages"]["fine_scanning"].values())
        for m in (m_banded, m_whole)
    ]
    assert fine[0] < fine[1]
