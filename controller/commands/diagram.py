"""``selscan diagram``: the session state machine as mermaid text (and an image via graphviz)."""

from __future__ import annotations

import argparse
import shutil
import subprocess
from pathlib import Path

from controller.errors import CliError
from controller.exit_codes import ExitCode


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``diagram`` subcommand."""
    p = subparsers.add_parser(
        "diagram",
        help="print the session state machine (mermaid); write an image if graphviz is there",
        description=(
            "Print the state machine as mermaid stateDiagram text. With --image FILE (.png or "
            ".svg) also render it through graphviz's `dot`, when it is installed."
        ),
    )
    p.add_argument("--image", type=Path, metavar="FILE", help="also write a PNG/SVG image")
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Print the mermaid text; render the image when asked and possible."""
    from controller.machine import dot_diagram, mermaid_diagram  # lazy: statemachine, ~65 ms

    print(mermaid_diagram())
    if args.image is None:
        return int(ExitCode.OK)
    if shutil.which("dot") is None:
        raise CliError(
            "graphviz is not installed (no `dot` on PATH): install it (apt-get install "
            "graphviz) for an image, or paste the mermaid text above into a mermaid viewer",
            ExitCode.USAGE,
        )
    fmt = args.image.suffix.lstrip(".").lower() or "png"
    done = subprocess.run(
        ["dot", f"-T{fmt}", "-o", str(args.image)],
        input=dot_diagram(),
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        raise CliError(f"graphviz could not write {args.image}: {done.stderr.strip()}")
    print(f"wrote {args.image}")
    return int(ExitCode.OK)
