"""diagram, config, status on bad input, and the progress bars (fed events by hand)."""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import pytest
from rich.console import Console

from controller.cli import main
from controller.config import EXAMPLE_TOML
from controller.exit_codes import ExitCode
from controller.progress import ProgressReporter


def test_diagram_mermaid(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["diagram"]) == 0
    text = capsys.readouterr()[0]
    assert text.startswith("stateDiagram-v2")
    assert "fine_scanning --> modelling : Next level" in text


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz is not installed")
def test_diagram_image(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    image = tmp_path / "machine.png"
    assert main(["diagram", "--image", str(image)]) == 0
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_diagram_image_without_graphviz(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert main(["diagram", "--image", str(tmp_path / "m.png")]) == ExitCode.USAGE
    assert "graphviz is not installed" in capsys.readouterr()[1]


def test_config_example_prints_the_validated_example(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "--example"]) == 0
    assert capsys.readouterr()[0] == EXAMPLE_TOML


def test_config_check_names_the_bad_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[roi]\nmargin = 1\n")
    assert main(["config", "--check", str(bad)]) == ExitCode.USAGE
    assert "unknown key 'roi.margin'" in capsys.readouterr()[1]


def test_status_of_a_directory_that_is_not_a_session(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["status", str(tmp_path)]) == ExitCode.INPUT
    assert "not a selscan session" in capsys.readouterr()[1]


def test_resume_of_a_directory_that_is_not_a_session(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["resume", str(tmp_path / "nothing")]) == ExitCode.INPUT
    assert "no such session directory" in capsys.readouterr()[1]


def test_progress_bars_follow_the_events() -> None:
    buffer = io.StringIO()
    reporter = ProgressReporter(Console(file=buffer, force_terminal=True, width=120))
    with reporter:
        reporter.on_job_event({"kind": "raster_begin", "stage": "coarse", "rays": 100,
                               "done_rays": 20})  # fmt: skip
        for _ in range(8):
            reporter.on_job_event({"kind": "block", "rays": 10})
        reporter.on_job_event({"kind": "stage_summary", "stage": "selecting_rois", "level": 1,
                               "rays": 50})  # fmt: skip
        reporter.on_job_event({"kind": "raster_begin", "stage": "fine L1 ROI 0", "rays": 50})
        reporter.on_job_event({"kind": "block", "rays": 25})
    tasks = {t.description: t for t in reporter.progress.tasks}
    assert tasks["coarse scan"].completed == 100
    assert tasks["coarse scan"].total == 100
    assert tasks["fine scan L1"].completed == 25
    assert tasks["fine scan L1"].total == 50
    assert "coarse scan" in buffer.getvalue()
