"""``selscan demo``: model a generated coarse scan end to end, with nothing to set up.

For now the demo generates the notes' benchmark cloud (a bumpy 200 x 150 mm panel with an
arched handle, 1.2 m in front of the scanner, 6,000 points, fixed seed), writes it as
``coarse_cloud.ply`` into the output directory and runs exactly ``selscan model`` on it with
the default (paper) settings, writing the model's files beside it. The emulator session (coarse
scan, fine rescans of each ROI, merge) replaces the generated cloud when the controller lands.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from controller.exit_codes import ExitCode

DEMO_POINTS = 6000
DEMO_SEED = 0
DEFAULT_OUT = Path("selscan-demo")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``demo`` subcommand."""
    p = subparsers.add_parser(
        "demo",
        help="model a generated coarse scan and show its regions of interest",
        description=(
            f"Generate a {DEMO_POINTS}-point coarse scan of a panel with a handle, write it to "
            "DIR/coarse_cloud.ply and run `selscan model` on it (map and ROIs into DIR)."
        ),
    )
    p.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output directory (default ./{DEFAULT_OUT})",
    )
    p.add_argument("--json", action="store_true", help="print the model's JSON object only")
    p.set_defaults(handler=handle)


def handle(args: argparse.Namespace) -> int:
    """Generate the cloud, then hand over to ``selscan model``."""
    import numpy as np

    from controller.cli import CliError
    from controller.commands import model
    from selscan.cloud_io import write_cloud
    from selscan.synthetic import panel_with_handle

    out: Path = args.out
    cloud_path = out / "coarse_cloud.ply"
    points = panel_with_handle(DEMO_POINTS, np.random.default_rng(DEMO_SEED))
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_cloud(cloud_path, points)
    except OSError as err:
        raise CliError(
            f"cannot write to {out}: {err.strerror or err}; choose another --out directory",
            ExitCode.STORAGE,
        ) from err
    if not args.json:
        print(f"demo        {DEMO_POINTS}-point coarse scan of a panel with a handle")
        print(f"            written to {cloud_path}; running `selscan model` on it")
    parser = argparse.ArgumentParser(prog="selscan")
    model.register(parser.add_subparsers())
    argv = ["model", str(cloud_path), "--out", str(out), *(["--json"] if args.json else [])]
    return model.handle(parser.parse_args(argv))
