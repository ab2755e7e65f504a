"""The advice after a session stops matches the failure (issue 13, item 3).

``selscan resume`` is advised only where it can help; where it would fail the same way (a
configuration error, files that contradict each other) the message says what to do instead.
"""

from __future__ import annotations

import errno
import json
import shutil
from pathlib import Path

import pytest

from controller.cli import main
from controller.commands._session_cli import next_step
from controller.errors import (
    ConfigError,
    InconsistentSessionError,
    RebuildNeedsTheHead,
    SessionAborted,
    SessionStorageError,
)
from controller.exit_codes import ExitCode
from controller.session import start_session
from controller.store import DamagedFileError
from drivers.errors import DeviceConnectionError, DeviceTimeoutError, LimitError

from session_helpers import small_config  # isort: skip

KEPT = "everything acquired is kept in D"


@pytest.mark.parametrize(
    ("error", "advice"),
    [
        (SessionAborted("aborted by the operator"), f"{KEPT}; continue with `selscan resume D`"),
        (
            DeviceConnectionError("lost the link"),
            f"{KEPT}; once the head answers again, continue with `selscan resume D --device U` "
            "(give the URL it answers at now, if that changed)",
        ),
        (DeviceTimeoutError("no answer"), "`selscan resume D --device U`"),
        (
            SessionStorageError(f"x: cannot write: {errno.ENOSPC}"),
            f"{KEPT}; make room on its disk (or make it writable), then continue with "
            "`selscan resume D`",
        ),
        (
            InconsistentSessionError("rows overlap"),
            f"{KEPT}, but resuming cannot repair this: restore the named file",
        ),
        (
            DamagedFileError(Path("D/merged.ply"), "merged model", "truncated"),
            "`selscan resume D --rebuild` (no head needed)",
        ),
        (LimitError("pan 200 is beyond 170"), "which resuming would ask again"),
        (RuntimeError("a bug"), "this is a bug in selscan: please report it with D/events.jsonl"),
    ],
    ids=lambda v: type(v).__name__ if isinstance(v, BaseException) else "",
)
def test_the_advice_names_the_step_that_can_help(error: BaseException, advice: str) -> None:
    got = next_step(error, "D", "U")
    assert got is not None
    assert advice in got


@pytest.mark.parametrize(
    "error", [ConfigError("the configuration was changed"), RebuildNeedsTheHead("rows missing")]
)
def test_no_advice_where_the_message_says_what_to_do(error: BaseException) -> None:
    assert next_step(error, "D", "U") is None


@pytest.fixture(scope="module")
def done(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("advice") / "s"
    assert start_session(small_config(out)).error is None
    return out


def test_files_that_contradict_each_other_get_no_resume_advice(
    done: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    session = tmp_path / "s"
    shutil.copytree(done, session)
    manifest = json.loads((session / "manifest.json").read_text())
    manifest["state"] = "aborted"
    (session / "manifest.json").write_text(json.dumps(manifest))
    coarse = session / "rasters" / "coarse"
    shutil.copy(coarse / "rows-00000-00000.npz", coarse / "rows-00000-00001.npz")  # overlaps
    assert main(["resume", str(session)]) == ExitCode.INPUT
    err = capsys.readouterr().err
    assert "rows 0-1 do not continue row 0; the raster's chunks overlap or have a gap" in err
    assert "resuming cannot repair this" in err
    assert f"continue with `selscan resume {session}`" not in err
