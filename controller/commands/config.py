"""``selscan config --example``: print a commented session configuration that validates."""

from __future__ import annotations

import argparse
from pathlib import Path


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
    from controller.cli import CliError
    from controller.config import EXAMPLE_TOML, load_config
    from controller.errors import ConfigError
    from controller.exit_codes import ExitCode

    if args.example:
        print(EXAMPLE_TOML, end="")
        return int(ExitCode.OK)
    try:
        load_config(args.check)
    except ConfigError as err:
        raise CliError(str(err), ExitCode.USAGE) from err
    print(f"{args.check}: valid")
    return int(ExitCode.OK)
