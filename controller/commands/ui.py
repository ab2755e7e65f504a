"""``selscan ui DIR`` and ``selscan run --ui``: the operator console in the browser.

``ui`` serves the console over a stored session directory, or over a folder of sessions it
lists, until Ctrl-C. ``run --ui`` (and :func:`live_starter`) serves it beside a running
session: the URL is printed on stderr before the head moves, and its Pause, Resume and Abort
buttons do what Ctrl-C does.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from controller.errors import CliError
from controller.exit_codes import ExitCode

if TYPE_CHECKING:
    from controller.console.address import ListenAddress
    from controller.console.app import LiveConsole

DEFAULT_UI = "127.0.0.1:8765"
UI_HELP = (
    "serve the live console in the browser at [HOST:]PORT (default 127.0.0.1:8765; "
    "port 0 picks a free one); its URL is printed on stderr"
)
REMOTE_HELP = "allow a non-loopback console address; an access token is printed with the URL"


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``ui`` subcommand."""
    p = subparsers.add_parser(
        "ui",
        help="serve the console in the browser over a session directory (or a folder of them)",
        description=(
            "Serve the operator console over DIR: a finished or interrupted session, or a "
            "folder of sessions to choose from. The 3D view shows the clouds by level, the ROI "
            "windows and the GNG map; GET /api/status returns `selscan status --json`. "
            "Ctrl-C stops serving."
        ),
    )
    p.add_argument("session_dir", type=Path, metavar="DIR", help="a session or a folder of them")
    p.add_argument(
        "--listen",
        default=DEFAULT_UI,
        metavar="[HOST:]PORT",
        help="address to serve on (default 127.0.0.1:8765; port 0: a free one)",
    )
    p.add_argument("--remote", action="store_true", help=REMOTE_HELP)
    p.set_defaults(handler=handle)


def add_run_flags(p: argparse.ArgumentParser) -> None:
    """``--ui [[HOST:]PORT]`` and ``--ui-remote`` of ``selscan run``."""
    p.add_argument("--ui", nargs="?", const=DEFAULT_UI, metavar="[HOST:]PORT", help=UI_HELP)
    p.add_argument("--ui-remote", action="store_true", help=REMOTE_HELP)


def _address(text: str, remote: bool) -> tuple[ListenAddress, str | None]:
    from controller.console.address import check_exposure, parse_address

    try:
        address = parse_address(text)
        return address, check_exposure(address, remote)
    except ValueError as err:
        raise CliError(f"console address: {err}", ExitCode.USAGE) from err


def _bind_error(address: ListenAddress, err: OSError) -> CliError:
    return CliError(
        f"cannot serve the console at {address.host}:{address.port}: {err.strerror or err}; "
        "pick another port (0 picks a free one)",
        ExitCode.USAGE,
    )


def _announce(url: str, token: str | None) -> None:
    print(f"selscan: console at {url}", file=sys.stderr, flush=True)
    if token:
        print(
            "selscan: the console is reachable from other machines; it needs the access token "
            f"{token} (in the URL above)",
            file=sys.stderr,
            flush=True,
        )


def handle(args: argparse.Namespace) -> int:
    """Serve the stored console until Ctrl-C or SIGTERM."""
    from controller.console.app import StoredConsole

    root: Path = args.session_dir
    if not root.is_dir():
        raise CliError(f"{root}: no such directory; give a session or a folder of sessions",
                       ExitCode.INPUT)  # fmt: skip
    if not (root / "manifest.json").is_file() and not any(root.glob("*/manifest.json")):
        raise CliError(
            f"{root}: neither a selscan session (no manifest.json) nor a folder of sessions; "
            "give the --out of `selscan run` or the folder that holds such directories",
            ExitCode.INPUT,
        )
    address, token = _address(args.listen, args.remote)
    console = StoredConsole(root, address, token)
    try:
        url = console.start()
    except OSError as err:
        raise _bind_error(address, err) from err
    _announce(url, token)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = signal.signal(signal.SIGTERM, on_signal), signal.signal(signal.SIGINT, on_signal)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        signal.signal(signal.SIGTERM, previous[0])
        signal.signal(signal.SIGINT, previous[1])
        console.close()
    return int(ExitCode.OK)


Starter = Callable[..., Any]


def live_starter(starter: Starter, text: str, remote: bool) -> Starter:
    """Wrap a session starter so that the session runs with the live console beside it.

    The console starts (and its URL is printed) before ``starter`` opens the device; it joins
    the session's listeners, becomes its pause prompt and attaches to its job.

    Raises
    ------
    CliError
        When the address is invalid, needs ``--ui-remote``, or cannot be bound.
    """
    address, token = _address(text, remote)

    def run_with_console(**kwargs: Any) -> Any:
        from controller.console.app import LiveConsole

        console = LiveConsole(address, token)
        try:
            url = console.start()
        except OSError as err:
            raise _bind_error(address, err) from err
        _announce(url, token)
        chained = kwargs.get("on_job")

        def on_job(job: Any) -> None:
            console.attach(job)
            if chained is not None:
                chained(job)

        kwargs.update(
            listeners=[*kwargs.get("listeners", ()), console],
            pause_prompt=console.prompt,
            on_job=on_job,
        )
        try:
            outcome = starter(**kwargs)
            _linger(console, outcome.state)
            return outcome
        finally:
            console.close()

    return run_with_console


def _linger(console: LiveConsole, state: str) -> None:
    """At a terminal, keep the console up (result and links shown) until Enter."""
    if not sys.stdin.isatty():
        return
    print(
        f"selscan: the session ended {state}; the console stays at {console.url} until you "
        "press Enter",
        file=sys.stderr,
        flush=True,
    )
    try:
        sys.stdin.readline()
    except KeyboardInterrupt:
        pass
