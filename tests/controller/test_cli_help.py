"""The exit-code epilog: every documented code, from ExitCode, in every command that lists them."""

from __future__ import annotations

import pytest

from controller.cli import main
from controller.exit_codes import ExitCode

COMMANDS_WITH_EXIT_CODES = ("run", "resume", "demo")


@pytest.mark.parametrize("command", COMMANDS_WITH_EXIT_CODES)
def test_help_lists_every_exit_code_on_its_own_line(
    command: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "200")  # argparse wraps at the terminal's width
    with pytest.raises(SystemExit) as stop:
        main([command, "--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    epilog = text[text.index("exit codes:") :].splitlines()[1:]
    listed = {int(line.split()[0]): line.split(None, 1)[1] for line in epilog if line.strip()}
    assert listed == {int(code): code.meaning for code in ExitCode}


def test_every_exit_code_has_a_one_line_meaning() -> None:
    for code in ExitCode:
        assert code.meaning.strip()
        assert "\n" not in code.meaning
