"""``selscan``: the operator CLI.

Each subcommand lives in its own module under :mod:`controller.commands` and registers itself
with :func:`register`; its handler returns an :class:`~controller.exit_codes.ExitCode`. Bad
input raises :class:`~controller.errors.CliError` (or a documented library error), which is
printed to stderr as one line without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from collections.abc import Callable, Sequence

from controller.commands._angles import join_negative_ranges
from controller.errors import CliError
from controller.exit_codes import ExitCode

# CliError moved to controller.errors; still importable from here for existing callers.
__all__ = ["BROKEN_PIPE_EXIT", "COMMAND_MODULES", "CliError", "build_parser", "main"]

Handler = Callable[[argparse.Namespace], int]

# Subcommand modules, in the order `selscan --help` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "controller.commands.demo",
    "controller.commands.model",
    "controller.commands.evaluate",
    "controller.commands.raster",
    "controller.commands.run",
    "controller.commands.resume",
    "controller.commands.status",
    "controller.commands.report",
    "controller.commands.export",
    "controller.commands.ui",
    "controller.commands.diagram",
    "controller.commands.config",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="selscan",
        description="Selective 3D scanning with Growing Neural Gas: model, scan, evaluate.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


# What a process killed by SIGPIPE exits with in a shell: `selscan status --json | head` ends
# like `yes | head`, quietly.
BROKEN_PIPE_EXIT = 128 + signal.SIGPIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``selscan`` console script."""
    parser = build_parser()
    args = parser.parse_args(join_negative_ranges(sys.argv[1:] if argv is None else argv))
    handler: Handler = args.handler
    try:
        return int(handler(args))
    except CliError as err:
        print(f"selscan {args.command}: error: {err}", file=sys.stderr)
        return int(err.code)
    except KeyboardInterrupt:
        print(f"selscan {args.command}: interrupted", file=sys.stderr)
        return int(ExitCode.ABORTED)
    except BrokenPipeError:
        _silence_stdout()
        return BROKEN_PIPE_EXIT


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's final flush does not fail again.

    The reader of the pipe has gone (``| head``); as standard tools do, say nothing.
    """
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is not a real file (e.g. captured in a test)
        pass
    finally:
        os.close(devnull)


if __name__ == "__main__":
    sys.exit(main())
