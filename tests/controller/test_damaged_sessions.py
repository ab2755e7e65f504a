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
