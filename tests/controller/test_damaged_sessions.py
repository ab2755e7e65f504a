"""Damaged or read-only session directories: named, flagged and survived (issue 13, items 3-4).

Each test damages a copy of one real session the way a crash, a full disk or a stray write
does (a truncated or emptied chunk, random bytes over a model, a torn window.json, plan or
merged.ply), then runs the command that used to end in a traceback or give up.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.exit_codes import ExitCode
from controller.session import resume_session, start_session
from controller.session_keys import ModelKey, RasterKey
from controller.store import DamagedFileError, SessionStore

from session_helpers import assert_same_model, small_config  # isort: skip


@pytest.fixture(scope="module")
def original(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("damaged") / "session"
    outcome = start_session(small_config(out))
    assert outcome.error is None, outcome.error
    return out


@pytest.fixture
def session(original: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "s"
    shutil.copytree(original, copy)
    return copy


def _chunks(session: Path, key: RasterKey) -> list[Path]:
    return sorted(SessionStore(session).raster_dir(key).glob("rows-*.npz"))


def _status(session: Path, capsys: pytest.CaptureFixture[str]) -> tuple[dict, str]:
    assert main(["status", str(session), "--json"]) == ExitCode.OK
    as_json = json.loads(capsys.readouterr().out)
    assert main(["status", str(session)]) == ExitCode.OK
    return as_json, capsys.readouterr().out


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        (lambda b: b[:100], "truncated (File is not a zip file)"),
        (lambda b: b"", "the file is empty"),
    ],
)
def test_status_flags_a_damaged_chunk_and_counts_the_rest(session, capsys, damage, reason):
    before, _ = _status(session, capsys)
    assert before["damaged"] == []
    chunk = _chunks(session, RasterKey.COARSE)[2]
    lost = int(np.isfinite(np.load(chunk)["range_m"]).sum())
    chunk.write_bytes(damage(chunk.read_bytes()))
    after, text = _status(session, capsys)
    assert after["damaged"] == [f"{chunk}: damaged measurement chunk: {reason}"]
    assert after["points_coarse"] == before["points_coarse"] - lost
    assert after["points_fine"] == before["points_fine"]
    assert f"damaged     {chunk}: damaged measurement chunk: {reason}" in text
    first_row = int(chunk.name.split("-")[1])  # the raster is whole up to the damaged chunk
    assert f"partial   coarse: {first_row} of " in text


def test_report_leaves_out_damaged_files_and_names_them(session, capsys, tmp_path):
    fine = next(k for k in SessionStore(session).rasters() if not k.is_coarse)
    chunk = _chunks(session, fine)[0]
    chunk.write_bytes(b"")
    model = session / ModelKey.COARSE.relpath
    model.write_bytes(os.urandom(4096))
    merged = SessionStore(session).merged_path
    merged.write_bytes(merged.read_bytes()[:200])
    code = main(["report", str(session), "--out", str(tmp_path / "r"), "--renderer", "matplotlib"])
    out = capsys.readouterr().out
    assert code == ExitCode.OK
    for path in (chunk, model, merged):
        assert f"damaged file, left out of the report: {path}: damaged" in out, path
    assert (tmp_path / "r" / "coarse.png").is_file()
    assert not (tmp_path / "r" / "merged.png").exists()


def test_random_bytes_in_a_model_name_the_file_not_numpy(session):
    model = session / ModelKey.COARSE.relpath
    model.write_bytes(os.urandom(4096))
    with pytest.raises(DamagedFileError) as caught:
        SessionStore(session).read_model(ModelKey.COARSE)
    assert caught.value.path == model
    assert str(caught.value) == f"{model}: damaged model: not a zip archive"


def _interrupted(session: Path) -> None:
    """As if the run had been stopped before it ended (resume then runs every stage)."""
    manifest = json.loads((session / "manifest.json").read_text())
    manifest["state"] = "aborted"
    (session / "manifest.json").write_text(json.dumps(manifest))


def _quarantined(session: Path) -> list[str]:
    folder = session / "quarantine"
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def _moved(session: Path) -> list[str]:
    events = SessionStore(session).read_events()
    return sorted(Path(e["path"]).name for e in events if e["kind"] == "quarantined")


def test_resume_sets_a_damaged_chunk_aside_and_scans_its_rows_again(session, original):
    chunks = _chunks(session, RasterKey.COARSE)
    chunks[2].write_bytes(chunks[2].read_bytes()[:100])
    _interrupted(session)
    outcome = resume_session(session)
    assert outcome.state == "done", outcome.error
    # the damaged chunk and the ones after it are kept aside, their rows scanned again
    assert _quarantined(session) == [f"rasters/coarse/{c.name}" for c in chunks[2:]]
    assert _moved(session) == [c.name for c in chunks[2:]]
    again = SessionStore(session).read_raster(RasterKey.COARSE)
    want = SessionStore(original).read_raster(RasterKey.COARSE)
    np.testing.assert_array_equal(again.range_m, want.range_m)
    assert_same_model(session, original)


def test_resume_rebuilds_a_damaged_model_and_plan_and_rewrites_a_torn_window(session, original):
    (session / ModelKey.COARSE.relpath).write_bytes(os.urandom(4096))
    plan = session / "plans" / "level-1.json"
    plan.write_text(plan.read_text()[:50])
    window = SessionStore(session).raster_dir(RasterKey.COARSE) / "window.json"
    window.write_text(window.read_text()[:40])
    _interrupted(session)
    outcome = resume_session(session)
    assert outcome.state == "done", outcome.error
    assert _quarantined(session) == [
        "models/coarse.npz",
        "plans/level-1.json",
        "rasters/coarse/window.json",
    ]
    assert plan.read_bytes() == (original / "plans" / "level-1.json").read_bytes()
    assert window.read_bytes() == (original / "rasters" / "coarse" / "window.json").read_bytes()
    assert_same_model(session, original)


def _make_read_only(session: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Play a read-only mount: creating or writing any file under ``session`` fails.

    (The tests run as root here, which chmod does not stop, so the file system's answer is
    given at the two calls that create files: os.open and tempfile.mkstemp.)
    """
    real_open, real_mkstemp = os.open, tempfile.mkstemp
    inside = str(session)

    def refuse(path: object) -> None:
        if str(path).startswith(inside):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))

    def open_(path, flags, *args, **kwargs):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            refuse(path)
        return real_open(path, flags, *args, **kwargs)

    def mkstemp(*args, dir=None, **kwargs):
        refuse(dir)
        return real_mkstemp(*args, dir=dir, **kwargs)

    monkeypatch.setattr(os, "open", open_)
    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)


def test_resume_of_a_done_read_only_session_says_done(session, capsys, monkeypatch):
    _make_read_only(session, monkeypatch)
    assert main(["resume", str(session)]) == ExitCode.OK
    assert "state       done" in capsys.readouterr().out


def test_resume_of_an_unfinished_read_only_session_exits_6_with_a_message(
    session, capsys, monkeypatch
):
    manifest = json.loads((session / "manifest.json").read_text())
    manifest["state"] = "aborted"
    (session / "manifest.json").write_text(json.dumps(manifest))
    _make_read_only(session, monkeypatch)
    assert main(["resume", str(session)]) == ExitCode.STORAGE
    err = capsys.readouterr().err
    assert f"{session}: cannot take the session's lock (Read-only file system)" in err


def test_a_file_that_cannot_be_created_is_a_storage_error_not_an_oserror(session, monkeypatch):
    from controller.errors import SessionStorageError
    from controller.store import write_json_atomic

    _make_read_only(session, monkeypatch)
    with pytest.raises(SessionStorageError, match=r"x\.json: cannot write: Read-only file system"):
        write_json_atomic(session / "x.json", {})


def test_quarantine_never_overwrites_what_it_kept(tmp_path):
    store = SessionStore.create(tmp_path / "s", {})
    first = store.root / "plans" / "level-1.json"
    first.parent.mkdir()
    kept = []
    for text in ("one", "two"):
        first.write_text(text)
        kept.append(store.quarantine(first))
    assert [p.read_text() for p in kept] == ["one", "two"]
    assert [p.name for p in kept] == ["level-1.json", "level-1.json.1"]
    assert not first.exists()


def test_a_raster_directory_without_its_window_is_a_raster_not_begun(session, original, capsys):
    """Killed between making a raster's directory and writing its window.json (seen once in
    test_sigkill_resume): status must not call that damage, and resume carries on."""
    last = [k for k in SessionStore(session).rasters() if not k.is_coarse][-1]  # coarse sorts last

    folder = SessionStore(session).raster_dir(last)
    shutil.rmtree(folder)
    folder.mkdir()
    (folder / ".window.json.k1ll3d.tmp").write_text('{"pan_min')  # the write in flight
    _interrupted(session)
    status, text = _status(session, capsys)
    assert status["damaged"] == []
    assert last.name not in status["rasters"]
    assert f"rasters     {status['rasters_complete']} complete of " in text
    assert status["rasters_complete"] == status["rasters_planned"] - 1
    outcome = resume_session(session)
    assert outcome.state == "done", outcome.error
    assert not (folder / ".window.json.k1ll3d.tmp").exists()  # the lock's clean-up took it
    assert _quarantined(session) == []
    assert_same_model(session, original)


def test_resume_cuts_a_torn_last_event_line_back_and_keeps_its_bytes(session, original):
    log = session / "events.jsonl"
    whole = log.read_bytes()
    torn = b'{"time": "2026-12-13T10:00:00.000+00:00", "run": 1, "kind": "blo'
    log.write_bytes(whole + torn)
    _interrupted(session)
    assert resume_session(session).state == "done"
    text = log.read_text()
    assert text.startswith(whole.decode())  # nothing whole was cut
    lines = text.splitlines()
    assert all(isinstance(json.loads(line), dict) for line in lines)
    assert (session / "events.jsonl.torn-1").read_bytes() == torn
    cut = [e for e in SessionStore(session).read_events() if e["kind"] == "events_torn"]
    assert [e["moved_to"] for e in cut] == [str(session / "events.jsonl.torn-1")]
    # a second torn line goes to a second side file, the first is kept
    log.write_bytes(log.read_bytes() + b'{"x": ')
    _interrupted(session)
    assert resume_session(session).state == "done"
    assert (session / "events.jsonl.torn-1").read_bytes() == torn
    assert (session / "events.jsonl.torn-2").read_bytes() == b'{"x": '
    assert log.read_bytes().endswith(b"\n")


# ----------------------------------------------------------------- done sessions: --rebuild


def test_resume_of_a_done_session_says_there_is_nothing_to_do(session, capsys):
    assert main(["resume", str(session)]) == ExitCode.OK
    printed = capsys.readouterr()
    assert f"selscan resume: {session} is done: nothing to resume" in printed.err
    assert f"`selscan resume {session} --rebuild`" in printed.err
    assert "state       done" in printed.out


def test_resume_of_a_done_session_removes_a_killed_runs_temp_files(session):
    """A run SIGKILLed after recording ``done`` leaves a temp file; resume cleans it up."""
    leftover = session / ".manifest.json.abc123.tmp"
    leftover.write_bytes(b'{"half": ')
    before = (session / "manifest.json").read_bytes()
    assert resume_session(session).state == "done"
    assert not leftover.exists()
    assert (session / "manifest.json").read_bytes() == before


@pytest.mark.parametrize("damage", ["truncated", "missing"])
def test_resume_of_a_done_session_with_a_bad_merged_model_points_to_rebuild(
    session, capsys, damage
):
    merged = session / "merged.ply"
    if damage == "missing":
        merged.unlink()
    else:
        merged.write_bytes(merged.read_bytes()[:300])
    assert main(["resume", str(session)]) == ExitCode.INPUT
    err = capsys.readouterr().err
    assert f"{merged}: damaged merged model:" in err
    assert f"`selscan resume {session} --rebuild` (no head needed)" in err
    assert "nothing to resume" not in err


class NoHead:
    """A driver factory that must never be called: a rebuild has no head."""

    def __call__(self, config):  # type: ignore[no-untyped-def]
        raise AssertionError("the rebuild asked for the head's driver")


@pytest.mark.parametrize("damage", ["truncated", "missing", "random", "model-and-plan"])
def test_rebuild_remakes_the_merged_model_byte_for_byte_without_the_head(
    session, original, capsys, damage
):
    merged = session / "merged.ply"
    if damage == "missing":
        merged.unlink()
    elif damage == "truncated":
        merged.write_bytes(merged.read_bytes()[:300])
    elif damage == "random":
        merged.write_bytes(os.urandom(2000))
    else:
        merged.unlink()
        (session / ModelKey.COARSE.relpath).write_bytes(os.urandom(4096))
        plan = session / "plans" / "level-1.json"
        plan.write_text(plan.read_text()[:50])
    outcome = resume_session(session, rebuild=True, driver_factory=NoHead())
    assert outcome.state == "done", outcome.error
    assert merged.read_bytes() == (original / "merged.ply").read_bytes()
    for cloud in (original / "clouds").iterdir():
        assert (session / "clouds" / cloud.name).read_bytes() == cloud.read_bytes()
    kept = _quarantined(session)
    if damage in ("truncated", "random"):
        assert kept == ["merged.ply"]  # the damaged file is kept aside, not overwritten
    if damage == "model-and-plan":
        assert kept == ["models/coarse.npz", "plans/level-1.json"]
    manifest = json.loads((session / "manifest.json").read_text())
    want = json.loads((original / "manifest.json").read_text())
    for key in ("state", "points_coarse", "points_fine", "points_merged", "rays", "rois"):
        assert manifest[key] == want[key], key
    assert main(["status", str(session), "--json"]) == ExitCode.OK
    assert json.loads(capsys.readouterr().out)["damaged"] == []


def test_rebuild_from_the_cli_needs_no_device(session, original, capsys):
    (session / "merged.ply").unlink()
    manifest = json.loads((session / "manifest.json").read_text())
    manifest["config"]["driver"]["url"] = "/dev/ttyNOPE0"  # the head is not here
    (session / "manifest.json").write_text(json.dumps(manifest))
    assert main(["resume", str(session), "--rebuild"]) == ExitCode.OK, capsys.readouterr().err
    assert (session / "merged.ply").read_bytes() == (original / "merged.ply").read_bytes()


def test_rebuild_refuses_missing_rows_before_writing_anything(session, capsys):
    chunk = _chunks(session, RasterKey.COARSE)[1]
    chunk.write_bytes(b"")
    (session / "merged.ply").unlink()
    before = sorted(p.relative_to(session) for p in session.rglob("*"))
    assert main(["resume", str(session), "--rebuild"]) == ExitCode.INPUT
    err = capsys.readouterr().err
    assert f"{session}: rebuilding needs every raster whole, but {chunk}: damaged" in err
    assert "can only be acquired again on the head" in err
    assert "everything acquired is kept" not in err  # no advice that cannot help
    after = sorted(p.relative_to(session) for p in session.rglob("*") if p.name != ".lock")
    assert after == [p for p in before if p.name != ".lock"]


def test_rebuild_of_an_unfinished_session_is_refused(session, capsys):
    _interrupted(session)
    assert main(["resume", str(session), "--rebuild"]) == ExitCode.USAGE
    err = capsys.readouterr().err
    assert f"{session} is aborted, not done: --rebuild remakes a finished session's" in err


def test_rebuild_names_a_raster_that_lost_its_last_rows(session, capsys):
    chunk = _chunks(session, RasterKey.COARSE)[-1]
    chunk.unlink()
    assert main(["resume", str(session), "--rebuild"]) == ExitCode.INPUT
    rows = int(chunk.name.split("-")[1])
    assert f"coarse has {rows} of {rows + 1} rows" in capsys.readouterr().err


def test_status_of_a_done_session_with_a_lost_merged_model_points_to_rebuild(session, capsys):
    (session / "merged.ply").unlink()
    status, text = _status(session, capsys)
    assert status["damaged"] == [f"{session}/merged.ply: damaged merged model: the file is missing"]
    assert status["merged"] is None
    assert f"next        selscan resume {session} --rebuild" in text
