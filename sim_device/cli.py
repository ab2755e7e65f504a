"""``sim-device``: the emulated scanner head as a process, on a pseudo-terminal or TCP.

The first line on stdout is the pyserial URL to open (a pty path, or
``socket://127.0.0.1:PORT`` with the real port), flushed at once; with ``--rangefinder-listen``
the second line is the rangefinder's URL. The process then serves until SIGTERM or SIGINT,
which end it cleanly (exit 0) and release the pty. Exit codes: 1 if a server failed (a bug: the
traceback is on stderr), 2 for a bad command line, 3 for an unusable mesh.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from types import FrameType

from drivers.protocol import BAUD_RATES
from sim_device.device import FAULTABLE_COMMANDS
from sim_device.faults import (
    FaultConfig,
    check_command_names,
    parse_byte_counts,
    parse_fail_command,
)
from sim_device.link import DeviceLink
from sim_device.rangefinder import NoiseModel

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE, EXIT_INPUT = 0, 1, 2, 3


class UsageError(Exception):
    """A command-line problem, reported in one line with what to do."""


def build_parser() -> argparse.ArgumentParser:
    """The ``sim-device`` argument parser (``--help`` documents every option)."""
    parser = argparse.ArgumentParser(
        prog="sim-device",
        description=(
            "Emulated pan-tilt laser head: speaks docs/protocol.md over a pty or TCP and "
            "answers laser shots by ray casting a mesh. Prints the pyserial URL to open as its "
            "first line, then serves until terminated."
        ),
    )
    world = parser.add_argument_group("world")
    source = world.add_mutually_exclusive_group()
    source.add_argument("--mesh", metavar="FILE", help="mesh file (PLY, OBJ, STL, OFF, glTF)")
    source.add_argument("--scene", metavar="NAME", help="built-in scene (see --list-scenes)")
    world.add_argument("--seed", type=int, default=0, help="noise and fault seed (default 0)")
    world.add_argument(
        "--noise",
        metavar="MM[,PPM]",
        default="0.5,100",
        help="range noise sigma: MM millimetres + PPM parts per million of the range; "
        "0 is noise-free (default 0.5,100)",
    )
    world.add_argument(
        "--place",
        choices=["auto"],
        help="scale and move the mesh in front of the scanner (with --size, --distance)",
    )
    world.add_argument(
        "--size", type=float, metavar="M", help="--place auto: bounding-box diagonal, metres"
    )
    world.add_argument(
        "--distance",
        type=float,
        metavar="D",
        help="--place auto: distance of the bounding-box centre ahead of the scanner, metres",
    )
    world.add_argument(
        "--placement-json",
        metavar="FILE",
        help="with --place auto: also record the placement (transform, scale) as JSON here",
    )
    world.add_argument("--list-scenes", action="store_true", help="list built-in scenes, exit")
    world.add_argument(
        "--export", metavar="FILE.ply", help="write the (placed) mesh to a file and exit"
    )

    link = parser.add_argument_group("link")
    link.add_argument(
        "--listen",
        default="pty",
        metavar="pty|tcp://127.0.0.1:PORT",
        help="where the head listens (default pty; TCP port 0 picks a free port)",
    )
    link.add_argument(
        "--rangefinder-listen",
        metavar="pty|tcp://127.0.0.1:PORT",
        help="play two devices: a plain PTU on --listen and a LightWare-LWNX rangefinder here, "
        "measuring along the PTU's beam",
    )
    link.add_argument(
        "--baud",
        type=int,
        default=115200,
        choices=BAUD_RATES,
        metavar="B",
        help="the head's baud rate at power-up (default 115200; one of "
        + ", ".join(map(str, BAUD_RATES))
        + ")",
    )
    link.add_argument(
        "--home-at-power-up",
        action="store_true",
        help="home the axes for about 1 s of wall time after each power-up, answering every "
        "command with ! E101 Busy homing meanwhile (like a unit with reset on power-up)",
    )
    link.add_argument(
        "--realtime",
        action="store_true",
        help="pace bytes to the baud rate and replies to the motion timing "
        "(default: as fast as possible)",
    )
    link.add_argument(
        "--no-baud-check",
        action="store_true",
        help="on a pty, answer whatever baud rate the client set (default: like a real line, "
        "a client at the wrong rate reads garbage)",
    )

    faults = parser.add_argument_group("fault injection (deterministic by --seed)")
    faults.add_argument("--corrupt", type=float, default=0.0, metavar="P",
                        help="garble each byte sent with probability P")  # fmt: skip
    faults.add_argument("--drop", type=float, default=0.0, metavar="P",
                        help="drop each reply line or frame with probability P")  # fmt: skip
    faults.add_argument("--delay-ms", type=float, default=0.0, metavar="MS",
                        help="delay every reply by MS milliseconds")  # fmt: skip
    faults.add_argument(
        "--link-drop-after-bytes",
        action="append",
        default=[],
        metavar="N[,N...]",
        help="the n-th connection drops after N bytes sent (repeatable or a list); the "
        "process keeps serving and accepts a reconnect",
    )
    faults.add_argument(
        "--fail-command",
        action="append",
        default=[],
        metavar="CMD[:N]",
        help="answer CMD (e.g. PP, $LM) with a device fault, its first N times (every time "
        "without :N); repeatable",
    )
    faults.add_argument(
        "--power-cycle-after-s",
        type=float,
        metavar="S",
        help="power-cycle once after S device seconds (banner again, state reset)",
    )
    return parser


def fault_config(args: argparse.Namespace) -> FaultConfig:
    """The :class:`FaultConfig` the fault options describe."""
    try:
        fails = dict(parse_fail_command(s) for s in args.fail_command)
        check_command_names(fails, FAULTABLE_COMMANDS)
        return FaultConfig(
            seed=args.seed,
            corrupt_p=args.corrupt,
            drop_p=args.drop,
            delay_ms=args.delay_ms,
            link_drop_after_bytes=parse_byte_counts(args.link_drop_after_bytes),
            fail_commands=fails,
            power_cycle_after_s=args.power_cycle_after_s,
        )
    except ValueError as err:
        raise UsageError(str(err)) from err


@dataclass(frozen=True)
class Listen:
    """A parsed ``--listen`` value: a pty, or TCP on ``host:port``."""

    kind: str
    host: str = "127.0.0.1"
    port: int = 0


def parse_listen(text: str) -> Listen:
    """``pty`` or ``tcp://127.0.0.1:PORT`` (only loopback: the emulator is a test device)."""
    if text == "pty":
        return Listen("pty")
    prefix = "tcp://"
    if text.startswith(prefix):
        host, _, port = text[len(prefix) :].rpartition(":")
        if host in ("127.0.0.1", "localhost") and port.isdigit() and int(port) < 65536:
            return Listen("tcp", "127.0.0.1", int(port))
    raise UsageError(f"--listen {text!r}: use pty or tcp://127.0.0.1:PORT (PORT 0 = any free)")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sim-device`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return _run(args)
    except UsageError as err:
        print(f"sim-device: {err}", file=sys.stderr)
        return EXIT_USAGE
    except _InputError as err:
        print(f"sim-device: {err}", file=sys.stderr)
        return EXIT_INPUT


class _InputError(Exception):
    """An unusable mesh or scene."""


def _run(args: argparse.Namespace) -> int:
    # Imported here so that --help stays fast (open3d is heavy).
    from sim_device import options as serve
    from sim_device.scene import MeshError

    if args.list_scenes:
        for name, summary in serve.scene_list():
            print(f"{name:10s} {summary}")
        return EXIT_OK
    if args.mesh is None and args.scene is None:
        raise UsageError("give --mesh FILE or --scene NAME (see --list-scenes)")
    if args.place is None and (args.size is not None or args.distance is not None):
        raise UsageError("--size and --distance only apply with --place auto")
    if args.place == "auto" and (args.size is None or args.distance is None):
        raise UsageError("--place auto needs --size M and --distance D")
    try:
        noise = NoiseModel.parse(args.noise)
    except ValueError as err:
        raise UsageError(str(err)) from err
    faults = fault_config(args)
    listen = parse_listen(args.listen)
    rf_listen = parse_listen(args.rangefinder_listen) if args.rangefinder_listen else None
    try:
        world = serve.World.load(
            mesh=args.mesh,
            scene=args.scene,
            place=args.place,
            size_m=args.size,
            distance_m=args.distance,
            seed=args.seed,
            noise=noise,
        )
    except (MeshError, OSError) as err:
        raise _InputError(str(err)) from err
    except ValueError as err:
        raise UsageError(str(err)) from err
    for line in world.report():
        print(f"sim-device: {line}", file=sys.stderr)
    if args.placement_json:
        _record_placement(world, args.placement_json)
    if args.export:
        try:
            world.export(args.export)
        except (OSError, ValueError) as err:
            raise _InputError(f"cannot write {args.export}: {err}") from err
        print(f"sim-device: wrote {args.export}", file=sys.stderr)
        return EXIT_OK
    links = serve.build_links(
        world,
        faults,
        realtime=args.realtime,
        two_devices=rf_listen is not None,
        baud=args.baud,
        home_at_power_up=args.home_at_power_up,
    )
    return _serve(
        links, [listen] if rf_listen is None else [listen, rf_listen], not args.no_baud_check
    )


def _record_placement(world: object, path: str) -> None:
    placement = getattr(world, "placement", None)
    if placement is None:
        raise UsageError("--placement-json needs --place auto")
    try:
        with open(path, "w", encoding="utf-8") as out:
            json.dump(placement.as_record(), out, indent=2)
    except OSError as err:
        raise UsageError(f"cannot write {path}: {err}") from err


def _serve(links: list[DeviceLink], listens: list[Listen], check_baud: bool) -> int:
    from sim_device.transports import PtyServer, TcpServer

    # Connections and link cuts go to stderr; stdout carries only the URL lines.
    logging.basicConfig(level=logging.INFO, format="sim-device: %(message)s", stream=sys.stderr)

    stop = threading.Event()
    servers: list[PtyServer | TcpServer] = []
    try:
        for link, listen in zip(links, listens, strict=True):
            if listen.kind == "pty":
                servers.append(PtyServer(link, check_baud=check_baud))
            else:
                servers.append(TcpServer(link, listen.host, listen.port))
    except OSError as err:
        for server in servers:
            server.close()
        raise UsageError(f"cannot listen: {err}") from err

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    failures: list[BaseException] = []

    def guarded(server: PtyServer | TcpServer) -> None:
        try:
            server.serve_forever(stop)
        except BaseException as err:  # reported below: the process must not serve half-dead
            failures.append(err)
            logging.getLogger(__name__).exception("the %s server failed", server.url)
            stop.set()

    threads = [threading.Thread(target=guarded, args=(server,), daemon=True) for server in servers]
    try:
        for server in servers:
            print(server.url, flush=True)
        for thread in threads:
            thread.start()
        while not stop.is_set() and all(t.is_alive() for t in threads):
            stop.wait(0.2)
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=2.0)
        for server in servers:
            server.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return EXIT_INTERNAL if failures else EXIT_OK
