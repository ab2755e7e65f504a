"""``selscan``: the operator CLI.

Each subcommand lives in its own module under :mod:`controller.commands` and registers itself
with :func:`register`; its handler returns an :class:`~controller.exit_codes.ExitCode`. Bad
input raises :class:`~controller.errors.CliError` (or a documented library error), which is
printed to stderr as one line without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence

from controller.errors import CliError
from controller.exit_codes import ExitCode

# CliError moved to controller.errors; still importable from here for existing callers.
__all__ = ["COMMAND_MODULES", "CliError", "build_parser", "main"]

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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``selscan`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        return int(handler(args))
    except CliError as err:
        print(f"selscan {args.command}: error: {err}", file=sys.stderr)
        return int(err.code)
    except KeyboardInterrupt:
        print(f"selscan {args.command}: interrupted", file=sys.stderr)
        return int(ExitCode.ABORTED)


if __name__ == "__main__":
    sys.exit(main())
