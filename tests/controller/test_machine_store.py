"""The state machine's transitions and the store's crash-safety rules."""

from __future__ import annotations

import json

import numpy as np
import pytest
from statemachine.exceptions import TransitionNotAllowed

from controller.errors import SessionStorageError
from controller.machine import ACTIVE_STATES, ScanMachine, mermaid_diagram
from controller.session_keys import RasterKey
from controller.store import SessionStore, atomic_file
from drivers.interface import SampleBlock
from selscan.windows import ScanWindow

HAPPY = ["start", "connected", "coarse_done", "modelled", "rois_selected", "roi_done",
         "roi_done", "next_level", "modelled", "no_rois", "merged"]  # fmt: skip


def drive(machine: ScanMachine, events: list[str]) -> None:
    for event in events:
        machine.send(event)


def test_happy_path_with_two_levels_reaches_done():
    machine = ScanMachine()
    drive(machine, HAPPY)
    assert machine.current_state_value == "done"


@pytest.mark.parametrize("state", ACTIVE_STATES)
@pytest.mark.parametrize("event", ["fail", "abort"])
def test_failed_and_aborted_reachable_from_every_active_state(state, event):
    path = {
        "connecting": 1, "coarse_scanning": 2, "modelling": 3, "selecting_rois": 4,
        "fine_scanning": 5, "merging": 8,
    }[state]  # fmt: skip
    events = ["start", "connected", "coarse_done", "modelled", "rois_selected", "roi_done",
              "fine_done", "merged"][:path]  # fmt: skip
    machine = ScanMachine()
    drive(machine, events[: path if state != "merging" else 7])
    assert machine.current_state_value == state
    machine.send(event)
    assert machine.current_state_value == {"fail": "failed", "abort": "aborted"}[event]


def test_strict_machine_rejects_events_out_of_order():
    machine = ScanMachine()
    with pytest.raises(TransitionNotAllowed):
        machine.send("merged")
    drive(machine, ["start", "connected"])
    with pytest.raises(TransitionNotAllowed):
        machine.send("rois_selected")
    drive(machine, ["abort"])
    with pytest.raises(TransitionNotAllowed):
        machine.send("start")


def test_mermaid_names_every_state():
    text = mermaid_diagram()
    assert text.startswith("stateDiagram-v2")
    for state in (*ACTIVE_STATES, "idle", "done", "failed", "aborted"):
        assert state in text


def block(rows: list[int], cols: int = 3) -> SampleBlock:
    r = np.repeat(np.asarray(rows, dtype=np.int32), cols)
    c = np.tile(np.arange(cols, dtype=np.int32), len(rows))
    return SampleBlock(
        r, c, c.astype(float), r.astype(float), np.full(r.shape, 1.5),
        np.zeros(r.shape, np.uint16), np.ones(r.shape, np.uint16),
    )  # fmt: skip


def test_chunks_round_trip_and_resume_point(tmp_path):
    store = SessionStore.create(tmp_path / "s", {"config": {}})
    window = ScanWindow.square((0, 2), (0, 4), 1.0)
    store.begin_raster(RasterKey.COARSE, window)
    store.write_chunk(RasterKey.COARSE, block([0]))
    store.write_chunk(RasterKey.COARSE, block([1, 2]))
    store.write_segment_time(RasterKey.COARSE, 0, 1.25)
    (store.raster_dir(RasterKey.COARSE) / ".rows-00003-00003.npz.x.tmp").write_bytes(b"torn")
    reopened = SessionStore.open(tmp_path / "s")
    data = reopened.read_raster(RasterKey.COARSE)
    assert data.next_row == 3
    assert not data.complete
    assert len(data) == 9
    assert data.device_seconds == 1.25
    np.testing.assert_array_equal(data.row, [0, 0, 0, 1, 1, 1, 2, 2, 2])
    assert list(store.raster_dir(RasterKey.COARSE).glob(".*.tmp")), (
        "open alone must not delete files"
    )
    with reopened.lock():
        assert not list(store.raster_dir(RasterKey.COARSE).glob(".*.tmp")), "leftovers are cleaned"


def test_one_controller_per_session(tmp_path):
    store = SessionStore.create(tmp_path / "s", {})
    with store.lock():
        with pytest.raises(SessionStorageError, match="in use by another selscan process"):
            with SessionStore.open(tmp_path / "s").lock():
                pass
    with SessionStore.open(tmp_path / "s").lock():
        pass


def test_overlapping_chunks_are_reported(tmp_path):
    store = SessionStore.create(tmp_path / "s", {})
    store.begin_raster(RasterKey.COARSE, ScanWindow.square((0, 2), (0, 4), 1.0))
    store.write_chunk(RasterKey.COARSE, block([0, 1]))
    store.write_chunk(RasterKey.COARSE, block([1]))
    with pytest.raises(SessionStorageError, match="overlap or have a gap"):
        store.read_raster(RasterKey.COARSE)


def test_a_changed_window_is_refused(tmp_path):
    store = SessionStore.create(tmp_path / "s", {})
    store.begin_raster(RasterKey.COARSE, ScanWindow.square((0, 2), (0, 4), 1.0))
    with pytest.raises(SessionStorageError, match="differs from the planned"):
        store.begin_raster(RasterKey.COARSE, ScanWindow.square((0, 3), (0, 4), 1.0))


def test_atomic_file_leaves_old_content_on_error(tmp_path):
    target = tmp_path / "f.json"
    target.write_text("old")

    def interrupted_write() -> None:
        with atomic_file(target) as f:
            f.write(b"new and half")
            raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        interrupted_write()
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.json"]


def test_not_a_session(tmp_path):
    with pytest.raises(SessionStorageError, match="not a selscan session"):
        SessionStore.open(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(SessionStorageError, match="not a selscan session manifest"):
        SessionStore.open(tmp_path)
    with pytest.raises(SessionStorageError, match="no such session directory"):
        SessionStore.open(tmp_path / "missing")


def test_existing_session_is_not_overwritten(tmp_path):
    SessionStore.create(tmp_path / "s", {})
    with pytest.raises(SessionStorageError, match="selscan resume"):
        SessionStore.create(tmp_path / "s", {})


def test_torn_last_event_line_is_skipped(tmp_path):
    store = SessionStore.create(tmp_path / "s", {})
    store.append_event({"kind": "a"})
    with (tmp_path / "s" / "events.jsonl").open("a") as f:
        f.write('{"kind": "tor')
    assert store.read_events() == [{"kind": "a"}]
