"""Driver names from a config or a command line never run code (issue 13, item 6).

``os:system`` with the URL ``touch MARKER; echo hi`` used to pass ``config --check`` and run
the shell command in ``selscan run``. Every path that takes a driver name is tried here, with
and without the import-path opt-in, and the marker file must never appear.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from controller.cli import main
from controller.exit_codes import ExitCode


def selscan(*argv: str) -> tuple[int, str]:
    """Run the CLI in this process; (exit code, stderr)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(list(argv))
    return code, err.getvalue()


@pytest.fixture
def marker(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A file the shell command would create (absolute, and as ``x`` in the working dir)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path / "marker"


def _hostile_config(tmp_path: Path, marker: Path, opt_in: bool) -> Path:
    path = tmp_path / "hostile.toml"
    allow = "allow_import_path = true\n" if opt_in else ""
    path.write_text(
        f'[driver]\nname = "os:system"\nurl = "touch {marker}; touch x; echo hi"\n{allow}'
    )
    return path


def _no_command_ran(marker: Path) -> None:
    assert not marker.exists()
    assert not (marker.parent / "x").exists()


@pytest.mark.parametrize("opt_in", [False, True])
def test_config_check_refuses_an_import_path_driver(
    tmp_path: Path, marker: Path, opt_in: bool
) -> None:
    code, err = selscan("config", "--check", str(_hostile_config(tmp_path, marker, opt_in)))
    assert code == ExitCode.USAGE
    assert "driver: driver 'os:system'" in err
    if opt_in:
        assert "is builtin_function_or_method without the methods of" in err
    else:
        assert "is an import path, not an installed driver (installed: composite, serial)" in err
        assert "[driver] allow_import_path = true" in err
    _no_command_ran(marker)


@pytest.mark.parametrize("opt_in", [False, True])
def test_run_never_calls_an_import_path_that_is_not_a_driver_class(
    tmp_path: Path, marker: Path, opt_in: bool
) -> None:
    config = _hostile_config(tmp_path, marker, opt_in)
    code, err = selscan("run", "--config", str(config), "--out", str(tmp_path / "s"))
    assert code == ExitCode.USAGE
    assert "'os:system'" in err
    _no_command_ran(marker)
    assert not (tmp_path / "s").exists()


def test_run_driver_flag_is_checked_like_the_config(tmp_path: Path, marker: Path) -> None:
    code, err = selscan(
        "run", "--driver", "os:system", "--device", f"touch {marker}", "--out", str(tmp_path / "s")
    )
    assert code == ExitCode.USAGE
    assert "is an import path, not an installed driver" in err
    code, err = selscan(
        "run",
        "--allow-import-path",
        "--driver",
        "os:system",
        "--device",
        f"touch {marker}",
        "--out",
        str(tmp_path / "s"),
    )
    assert code == ExitCode.USAGE
    assert "without the methods of drivers.interface.ScannerDriver" in err
    _no_command_ran(marker)


def test_unknown_driver_name_lists_the_installed_ones(tmp_path: Path) -> None:
    path = tmp_path / "typo.toml"
    path.write_text('[driver]\nname = "serail"\n')
    code, err = selscan("config", "--check", str(path))
    assert code == ExitCode.USAGE
    assert "no scanner driver named 'serail' (installed: composite, serial)" in err


@pytest.mark.parametrize("opt_in", [[], ["--allow-import-path"]])
def test_raster_never_calls_an_import_path_that_is_not_a_driver_class(
    tmp_path: Path, marker: Path, opt_in: list[str]
) -> None:
    code, err = selscan(
        "raster",
        *opt_in,
        "--driver",
        "os:system",
        "--device",
        f"touch {marker}; touch x",
        "--pan=0:1",
        "--tilt=0:1",
        "--step",
        "1",
    )
    assert code == ExitCode.USAGE
    expected = "without the methods of" if opt_in else "is an import path, not an installed"
    assert expected in err
    _no_command_ran(marker)


def test_an_allowed_import_path_to_a_driver_class_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "trusted.toml"
    path.write_text(
        '[driver]\nname = "drivers.serial_driver:SerialScannerDriver"\nallow_import_path = true\n'
    )
    assert selscan("config", "--check", str(path)) == (ExitCode.OK, "")
