"""``selscan demo``: a whole session against sim-device on a pty, started and stopped by it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.exit_codes import ExitCode
from controller.session_result import RESULT_KEYS
from selscan.cloud_io import read_cloud

pytestmark = pytest.mark.pty


def test_demo_runs_a_complete_session(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--scene", "figurine", "--out", str(out), "--json"]) == 0
    stdout, stderr = capsys.readouterr()
    result = json.loads(stdout)
    # Each stage's estimate is printed before it moves the head.
    assert "selscan demo: coarse stage: " in stderr
    assert "selscan demo: fine stage: " in stderr
    assert tuple(result) == RESULT_KEYS
    assert result["state"] == "done"
    assert result["rois"] > 0
    merged = read_cloud(result["merged"])
    # Coarse points survive only outside the fine windows; the time-aware plan may cover all.
    assert {1} <= set(np.unique(merged.attributes["level"]).tolist()) <= {0, 1}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["config"]["driver"]["url"].startswith("/dev/")
    assert manifest["device"]["model"]
    # The emulator is gone: the same session directory cannot be reused, and a status works.
    assert main(["demo", "--scene", "figurine", "--out", str(out)]) == ExitCode.STORAGE
    _, stderr = capsys.readouterr()
    assert "already holds a session" in stderr
    assert main(["status", str(out)]) == 0
    assert "done" in capsys.readouterr()[0]


def test_demo_rejects_an_unknown_scene(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["demo", "--scene", "teapot"])
    assert info.value.code == 2
    assert "invalid choice: 'teapot'" in capsys.readouterr()[1]
