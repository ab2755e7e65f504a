"""``selscan demo``: a complete selective scanning session on the emulator, nothing to set up.

It starts ``sim-device`` with a built-in scene on a pseudo-terminal (a separate process, exactly
as a test bench would), runs a whole session against it through the serial driver (coarse scan,
GNG model, ROI selection, fine rescans, merge), stops the emulator and says where everything
is. The session directory is an ordinary one: ``selscan status`` and ``selscan resume`` work
on it, and ``selscan evaluate DIR --mesh`` can score it against the scene (exported with
``sim-device --scene NAME --export FILE.ply``).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

from controller.commands._help import LineKeepingHelpFormatter, exit_code_epilog
from controller.errors import CliError
from controller.exit_codes import ExitCode

# A window around each built-in scene (degrees, the scene fills most of it), and the steps.
SCENE_WINDOWS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "door": ((-22.0, 24.0), (-22.0, 22.0)),
    "chair": ((-18.0, 21.0), (-23.0, 17.0)),
    "figurine": ((-10.0, 14.0), (-9.0, 9.0)),
}
DEMO_COARSE_STEP = 1.0
DEMO_FINE_STEP = 0.25
DEMO_SEED = 0
START_TIMEOUT_S = 120.0


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``demo`` subcommand."""
    p = subparsers.add_parser(
        "demo",
        help="run a complete session against the emulator (sim-device on a pty)",
        description=(
            "Start sim-device with a built-in scene on a pseudo-terminal, run a complete "
            "selective scanning session against it, stop the emulator and report the files."
        ),
        epilog=exit_code_epilog(),
        formatter_class=LineKeepingHelpFormatter,
    )
    p.add_argument(
        "--scene", default="door", choices=sorted(SCENE_WINDOWS), help="scene (default door)"
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="session directory (default selscan-demo/<scene>-<time>)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.set_defaults(handler=handle)


class EmulatorStartError(RuntimeError):
    """``sim-device`` exited or closed its stdout before printing the URL(s) to open."""


@contextlib.contextmanager
def sim_device_process(
    *args: str, urls: int = 1, start_timeout_s: float = 30.0
) -> Iterator[tuple[subprocess.Popen[str], list[str]]]:
    """Run ``python -m sim_device ARGS``; yield the process and the first ``urls`` stdout lines.

    The one place that starts and stops the emulator process (the demo and the system tests
    use it), so that none is ever left running: on leaving the block it gets SIGTERM (its
    clean exit releases the pty), is killed if it has not gone within 10 s, and its pipes are
    closed. The controller talks to it only through the URLs, never by importing sim_device.

    Raises
    ------
    EmulatorStartError
        When it prints fewer than ``urls`` lines (the message quotes the end of its stderr).
    """
    cmd = [sys.executable, "-m", "sim_device", *args]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        stdout = proc.stdout
        lines = [stdout.readline().strip() if stdout else "" for _ in range(urls)]
        if not all(lines):
            proc.kill()
            _, err = proc.communicate(timeout=start_timeout_s)
            raise EmulatorStartError(
                f"the emulator did not start ({' '.join(cmd)}): {err.strip()[-500:]}"
            )
        yield proc, lines
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


@contextlib.contextmanager
def emulator_on_pty(scene: str, seed: int) -> Iterator[str]:
    """Run ``sim-device`` on a pty and yield the URL it prints; stop it afterwards.

    Raises
    ------
    CliError
        When the emulator does not start (its stderr is quoted).
    """
    args = ("--scene", scene, "--seed", str(seed), "--listen", "pty")
    try:
        with sim_device_process(*args) as (_, (url,)):
            yield url
    except EmulatorStartError as err:  # only the start raises it: the session never does
        raise CliError(str(err), ExitCode.DEVICE) from err


def demo_config(scene: str, url: str, out: Path) -> dict[str, Any]:
    """The demo's session configuration (plain data, validated by the session)."""
    pan, tilt = SCENE_WINDOWS[scene]
    return {
        "seed": DEMO_SEED,
        "driver": {"name": "serial", "url": url},
        "coarse": {"pan_deg": list(pan), "tilt_deg": list(tilt), "step_deg": DEMO_COARSE_STEP},
        "fine": {"step_deg": DEMO_FINE_STEP},
        "output": {"dir": str(out)},
    }


def handle(args: argparse.Namespace) -> int:
    """Start the emulator, run the session, stop the emulator, report."""
    # lazy: the session stack (pydantic, numba, statemachine) costs ~1 s at start-up
    from controller.commands._session_cli import EstimatePrinter, execute
    from controller.config import validate_config
    from controller.session import SessionOutcome, start_session

    out: Path = args.out or Path("selscan-demo") / f"{args.scene}-{datetime.now():%Y%m%d-%H%M%S}"
    if not args.json:
        print(f"demo        starting sim-device with the {args.scene!r} scene on a pty")
    with emulator_on_pty(args.scene, DEMO_SEED) as url:
        if not args.json:
            print(f"emulator    {url}")

        def starter(**kwargs: Any) -> SessionOutcome:
            config = validate_config(demo_config(args.scene, url, out))
            listeners = [*kwargs.pop("listeners", ()), EstimatePrinter("demo")]
            return start_session(config, listeners=listeners, **kwargs)

        code = execute("demo", starter, args.json)
    if not args.json and code == 0:
        print(f"files       {out}/manifest.json, events.jsonl, clouds/*.ply, merged.ply")
        print(f"next        selscan status {out}")
        print(
            f"            sim-device --scene {args.scene} --export {args.scene}.ply && "
            f"selscan evaluate {out} --mesh {args.scene}.ply"
        )
    return code
