"""``selscan config --example``: print a commented session configuration that validates."""

from __future__ import annotations

import argparse
from pathlib import Path

from controller.errors import CliError, ConfigError
from controller.exit_codes import ExitCode


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``config`` subcommand."""
    p = subparsers.add_parser(
        "config",
        help="print an example session config, or check a config file",
        description="Print a commented example (--example) or validate FILE (--check FILE).",
    )
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("--example", action="store_true", help="print the example TOML")
    group.add_argument("--check", type=Path, metavar="FILE", help="validate a config file")
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Print the example or check a file."""
    # lazy: pydantic and the GNG defaults (numba) cost ~1 s, and cli imports every command
    from controller.config import EXAMPLE_TOML, load_config

    if args.example:
        print(EXAMPLE_TOML, end="")
        return int(ExitCode.OK)
    try:
        load_config(args.check)
    except ConfigError as err:
        raise CliError(str(err), ExitCode.USAGE) from err
    print(f"{args.check}: valid")
    return int(ExitCode.OK)
