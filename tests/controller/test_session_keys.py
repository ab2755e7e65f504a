"""The store's typed keys, its listings and the level plan's JSON form."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.errors import SessionStorageError
from controller.records import plan_from_json, plan_to_json
from controller.session_keys import ModelKey, PlanKey, RasterKey, stage_cloud_relpath
from controller.store import SessionStore
from selscan.windows import ScanWindow

# A level-2 plan as selscan has always written it (two of the ROIs of a real door session).
STORED_PLAN = """{
  "order": [
    9,
    10
  ],
  "over_budget": [
    3
  ],
  "empty": [],
  "skipped_small": 1,
  "rois": [
    {
      "roi_id": 9,
      "parent": 0,
      "value": 1.0,
      "points": 20,
      "windows": [
        {
          "pan_min_deg": 11.982853444445,
          "pan_max_deg": 13.011424555556,
          "tilt_min_deg": -0.411428444445,
          "tilt_max_deg": 0.359999888889,
          "pan_step_deg": 0.2571427777777778,
          "tilt_step_deg": 0.2571427777777778
        }
      ]
    },
    {
      "roi_id": 10,
      "parent": 0,
      "value": 1.0,
      "points": 16,
      "windows": [
        {
          "pan_min_deg": 13.268567333334,
          "pan_max_deg": 14.039995666667,
          "tilt_min_deg": -0.411428444445,
          "tilt_max_deg": 0.359999888889,
          "pan_step_deg": 0.2571427777777778,
          "tilt_step_deg": 0.2571427777777778
        }
      ]
    }
  ],
  "level": 2,
  "step_deg": 0.2571427777777778,
  "tilt_step_deg": 0.2571427777777778,
  "nominal_step_deg": 0.25,
  "next_roi_id": 11,
  "rays": 36
}
"""


def test_raster_keys_name_their_directories_and_parse_back():
    assert RasterKey.COARSE.relpath == "rasters/coarse"
    fine = RasterKey.fine(2, 7, 3)
    assert fine.relpath == "rasters/L2-R0007-W003"
    assert RasterKey.parse("L2-R0007-W003") == fine
    assert RasterKey.parse("coarse") == RasterKey.COARSE
    assert RasterKey.fine(1, 12345, 1000).name == "L1-R12345-W1000"
    assert RasterKey.parse("L1-R12345-W1000") == RasterKey.fine(1, 12345, 1000)
    for name in ("L0-R0000-W000", "L01-R0000-W000", "L1-R1-W1", "fine", "coarse2"):
        assert RasterKey.parse(name) is None, name
    with pytest.raises(ValueError, match="level 1 or above"):
        RasterKey.fine(0, 1, 0)


def test_model_keys_are_named_after_the_source_they_were_trained_on():
    assert ModelKey.COARSE.relpath == "models/coarse.npz"
    assert ModelKey(1, 4).relpath == "models/L1-R0004.npz"
    assert ModelKey.parse("L1-R0004.npz") == ModelKey(1, 4)
    assert ModelKey.parse("coarse.npz") == ModelKey.COARSE
    for name in ("coarse.json", "L1-R0004", "L0-R0004.npz", "L1-R4.npz"):
        assert ModelKey.parse(name) is None, name


def test_plan_keys_and_stage_clouds():
    assert PlanKey(3).relpath == "plans/level-3.json"
    assert PlanKey.parse("level-3.json") == PlanKey(3)
    for name in ("level-03.json", "level-0.json", "level-x.json", "level-3.json.tmp"):
        assert PlanKey.parse(name) is None, name
    assert stage_cloud_relpath(0) == "clouds/coarse.ply"
    assert stage_cloud_relpath(2) == "clouds/level-2.ply"


def _window(pan0: float) -> ScanWindow:
    return ScanWindow(pan0, pan0 + 1.0, 0.0, 1.0, 0.5, 0.5)


def test_listings_name_only_what_the_store_wrote(tmp_path: Path):
    store = SessionStore.create(tmp_path / "s", {})
    assert (store.rasters(), store.models(), store.plans()) == ([], [], [])
    for key in (RasterKey.fine(1, 2, 0), RasterKey.COARSE, RasterKey.fine(1, 0, 1)):
        store.begin_raster(key, _window(0.0))
    (store.root / "rasters" / "notes").mkdir()  # foreign entries are not rasters
    (store.root / "rasters" / "L1-R0003-W000.txt").write_text("")
    plan = plan_from_json(json.loads(STORED_PLAN))
    store.write_plan(plan)
    store.write_plan(plan_from_json({**json.loads(STORED_PLAN), "level": 10}))
    (store.root / "plans" / "level-1.json.bak").write_text("{}")
    (store.root / "models").mkdir()
    for name in ("coarse.npz", "L1-R0002.npz", "readme.txt"):
        (store.root / "models" / name).write_bytes(b"")
    # directory-name order for rasters, as status has always listed them; plans by level
    assert [k.name for k in store.rasters()] == ["L1-R0000-W001", "L1-R0002-W000", "coarse"]
    assert store.plans() == [PlanKey(2), PlanKey(10)]
    assert store.models() == [ModelKey(1, 2), ModelKey.COARSE]


def test_a_stored_plan_reads_back_and_writes_the_same_bytes(tmp_path: Path):
    store = SessionStore.create(tmp_path / "s", {})
    (store.root / "plans").mkdir()
    (store.root / PlanKey(2).relpath).write_text(STORED_PLAN)
    plan = store.read_plan(PlanKey(2))
    assert plan is not None
    assert [r.roi_id for r in plan.rois] == [9, 10]
    assert plan.rois[0].windows[0].pan_step_deg == plan.step_deg
    assert (plan.over_budget, plan.skipped_small, plan.next_roi_id) == ((3,), 1, 11)
    (store.root / PlanKey(2).relpath).unlink()
    store.write_plan(plan)
    assert (store.root / PlanKey(2).relpath).read_text() == STORED_PLAN
    assert plan_to_json(plan_from_json(plan_to_json(plan))) == json.loads(STORED_PLAN)


def test_a_time_aware_plan_keeps_its_scan_order_and_sweep_byte_for_byte(tmp_path: Path):
    data = json.loads(STORED_PLAN)
    windows = [(r["roi_id"], i) for r in data["rois"] for i in range(len(r["windows"]))]
    data["scan_order"] = [list(p) for p in reversed(windows)]
    data["sweep"] = {
        "shape": "rows-banded",
        "model_seconds": 12.5,
        "strategy_model_seconds": 20.25,
        "extra_poses": 7,
    }
    text = json.dumps(data, indent=2) + "\n"
    plan = plan_from_json(json.loads(text))
    assert [(r.roi_id, i) for r, i in plan.windows_in_scan_order()] == list(reversed(windows))
    assert plan.sweep is not None
    assert plan.sweep.extra_poses == 7
    store = SessionStore.create(tmp_path / "s", {})
    store.write_plan(plan)
    assert plan_to_json(store.read_plan(PlanKey(plan.level))) == json.loads(text)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.pop("next_roi_id"), "'next_roi_id' is not an integer"),
        (lambda d: d.update(order=[1, "2"]), "'order' is not a list of integers"),
        (lambda d: d["rois"][1].update(value="big"), r"rois\[1\]: 'value' is not a number"),
        (lambda d: d["rois"][0]["windows"][0].pop("pan_step_deg"), r"rois\[0\]: not a scan window"),
        (lambda d: d.update(rois={}), "'rois' is not a list"),
        (lambda d: d.update(scan_order=[[9, 0]]), "'scan_order' does not name every window"),
        (lambda d: d.update(scan_order=[[9, "0"]]), "'scan_order' is not a list of"),
        (lambda d: d.update(sweep={"shape": 3}), "'sweep' is not a sweep summary"),
    ],
)
def test_a_wrong_plan_is_refused_naming_the_file_and_the_field(tmp_path: Path, change, message):
    store = SessionStore.create(tmp_path / "s", {})
    data = json.loads(STORED_PLAN)
    change(data)
    (store.root / "plans").mkdir()
    (store.root / PlanKey(2).relpath).write_text(json.dumps(data))
    with pytest.raises(SessionStorageError, match=f"level-2.json: damaged level plan: {message}"):
        store.read_plan(PlanKey(2))


def test_a_column_window_keeps_its_kind_in_json_and_a_row_window_its_old_form():
    from controller.records import window_from_dict, window_to_dict
    from selscan.windows import ColumnWindow

    rows = _window(0.0)
    columns = ColumnWindow(0.0, 1.0, 0.0, 1.5, 0.5, 0.5)
    assert "by_columns" not in window_to_dict(rows)  # stored sessions keep their bytes
    assert window_to_dict(columns)["by_columns"] is True
    back = window_from_dict(json.loads(json.dumps(window_to_dict(columns))))
    assert isinstance(back, ColumnWindow)
    assert back == columns
    assert (back.n_lines, rows.n_lines) == (3, 3)
    assert type(window_from_dict(window_to_dict(rows))) is ScanWindow
    with pytest.raises(ValueError, match="'by_columns' is not true or false"):
        window_from_dict({**window_to_dict(columns), "by_columns": 1})


@settings(max_examples=60, deadline=None)
@given(
    st.tuples(
        st.floats(-150, 150),
        st.floats(0, 20),
        st.floats(-40, 30),
        st.floats(0, 20),
        st.floats(0.01, 2),
        st.floats(0.01, 2),
    ),
    st.booleans(),
)
def test_any_window_reads_back_as_the_same_kind_and_values(values, by_columns):
    from controller.records import window_from_dict, window_to_dict
    from selscan.windows import ColumnWindow

    p0, pw, t0, tw, dp, dt = values
    kind = ColumnWindow if by_columns else ScanWindow
    window = kind(p0, p0 + pw, t0, t0 + tw, dp, dt)
    back = window_from_dict(json.loads(json.dumps(window_to_dict(window))))
    assert type(back) is kind
    assert back == window
    assert back.n_lines == (window.n_cols if by_columns else window.n_rows)
