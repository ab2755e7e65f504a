"""Help text shared by the subcommands: the exit-code epilog and a formatter that keeps it."""

from __future__ import annotations

import argparse

from controller.exit_codes import ExitCode


def exit_code_epilog() -> str:
    """The ``--help`` epilog listing every exit code with its meaning, built from ExitCode.

    One source, so a command's help cannot leave a code out or drift from the enum.
    """
    lines = [f"  {int(code)}  {code.meaning}" for code in ExitCode]
    return "\n".join(["exit codes:", *lines])


class LineKeepingHelpFormatter(argparse.HelpFormatter):
    """Wrap each line of a description or epilog on its own, so the code list stays a list.

    argparse's default formatter joins every line into one paragraph; the raw formatter
    would stop long descriptions from wrapping at all.
    """

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        return "\n".join(
            indent + line if not line.strip() else self._fill_line(line, width, indent)
            for line in text.splitlines()
        )

    def _fill_line(self, line: str, width: int, indent: str) -> str:
        lead = line[: len(line) - len(line.lstrip())]
        return super()._fill_text(line, width, indent + lead)
