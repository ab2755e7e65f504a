"""The command line's edges: negative ranges with a space, and a reader that goes away."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from controller.cli import BROKEN_PIPE_EXIT, main
from controller.commands._angles import join_negative_ranges
from controller.exit_codes import ExitCode

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("argv", "joined"),
    [
        (["--pan", "-22:24"], ["--pan=-22:24"]),
        (["--tilt", "-.5:-0.25", "x"], ["--tilt=-.5:-0.25", "x"]),
        (["--pan", "3:4"], ["--pan", "3:4"]),
        (["--pan", "--tilt", "-1:1"], ["--pan", "--tilt=-1:1"]),
        (["--step", "-1:2"], ["--step", "-1:2"]),  # only the range flags
        (["--pan"], ["--pan"]),
    ],
)
def test_join_negative_ranges(argv: list[str], joined: list[str]) -> None:
    assert join_negative_ranges(argv) == joined


def test_run_takes_a_negative_window_with_a_space(tmp_path: Path) -> None:
    err = io.StringIO()
    argv = ["run", "--pan", "-22:24", "--tilt", "-22:22", "--out", str(tmp_path / "s")]
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(argv)
    # parsed: the session gets as far as the missing device, not argparse's complaint
    assert code == ExitCode.USAGE
    assert "driver.url is not set" in err.getvalue()
    assert "expected one argument" not in err.getvalue()


class _ClosedPipe(io.StringIO):
    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_closed_pipe_ends_quietly_in_process(capsys: pytest.CaptureFixture[str]) -> None:
    with contextlib.redirect_stdout(_ClosedPipe()):
        code = main(["config", "--example"])
    assert code == BROKEN_PIPE_EXIT == 141
    assert capsys.readouterr().err == ""


def test_selscan_into_a_closed_pipe_prints_no_traceback() -> None:
    """As ``selscan config --example | head -c0``: the reader is gone before the first write."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        done = subprocess.run(
            [sys.executable, "-m", "controller", "config", "--example"],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            timeout=60,
            check=False,
        )
    finally:
        os.close(write_end)
    assert done.returncode == BROKEN_PIPE_EXIT, done.stderr
    assert done.stderr == ""


def test_building_the_parser_loads_no_heavy_library() -> None:
    """The commands import numpy, numba, scipy, pydantic and open3d lazily: `--help` is instant."""
    heavy = ("numpy", "numba", "scipy", "pydantic", "open3d", "matplotlib", "statemachine")
    probe = (
        "import sys; from controller.cli import build_parser; build_parser(); "
        f"print(','.join(m for m in {heavy!r} if m in sys.modules))"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=60,
        check=True,
    )
    assert done.stdout.strip() == ""
