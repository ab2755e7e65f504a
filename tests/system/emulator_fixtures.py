"""Emulators for system tests: in-process (``scansim://``), TCP and pty servers, subprocesses.

Every helper here cleans up after itself (threads joined, ports closed, child processes
killed) in ``finally`` blocks, so a failing test leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import subprocess
import threading
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.commands import demo
from selscan.o3d import open3d
from sim_device.faults import FaultConfig, FaultInjector
from sim_device.link import DeviceLink
from sim_device.options import EmulatorOptions, build_scanner
from sim_device.rangefinder import NoiseModel
from sim_device.scenes import build_scene
from sim_device.transports import PtyServer, TcpServer
from sim_device.urlhandler import register_url_handler

TRANSPORTS = ("scansim", "tcp", "pty")


@dataclass
class Emulator:
    """A running emulated head: the URL to open and the link it serves (None: subprocess)."""

    url: str
    link: DeviceLink | None = None


def _query(options: EmulatorOptions) -> str:
    n = options.noise
    parts = [f"scene={options.scene or 'chair'}", f"seed={options.seed}", f"noise={n.mm},{n.ppm}"]
    f = options.faults
    if f.corrupt_p:
        parts.append(f"corrupt={f.corrupt_p}")
    if f.drop_p:
        parts.append(f"drop={f.drop_p}")
    if f.delay_ms:
        parts.append(f"delay_ms={f.delay_ms}")
    if f.link_drop_after_bytes:
        parts.append("link_drop_after_bytes=" + ",".join(map(str, f.link_drop_after_bytes)))
    for name, count in f.fail_commands.items():
        parts.append(f"fail_command={name}" + ("" if count == float("inf") else f":{int(count)}"))
    if f.power_cycle_after_s is not None:
        parts.append(f"power_cycle_after_s={f.power_cycle_after_s}")
    if options.home_at_power_up:
        parts.append("home=1")
    return "&".join(parts).replace("$", "%24")


@contextlib.contextmanager
def emulator(
    transport: str,
    scene: str = "chair",
    *,
    noise: NoiseModel | None = None,
    faults: FaultConfig | None = None,
    name: str = "",
    home: bool = False,
) -> Iterator[Emulator]:
    """An emulated head on ``transport`` ("scansim", "tcp" or "pty").

    One seed drives noise and faults, as ``--seed`` does: it is ``faults.seed`` (default 0).
    """
    faults = faults or FaultConfig()
    options = EmulatorOptions(
        scene=scene,
        seed=faults.seed,
        noise=noise or NoiseModel(0, 0),
        faults=faults,
        home_at_power_up=home,
    )
    if transport == "scansim":
        register_url_handler()
        yield Emulator(f"scansim://{name}?{_query(options)}")
        return
    device = build_scanner(options)
    link = DeviceLink(device, device.faults or FaultInjector())
    server: PtyServer | TcpServer = PtyServer(link) if transport == "pty" else TcpServer(link)
    stop = threading.Event()
    thread = threading.Thread(target=server.serve_forever, args=(stop,), daemon=True)
    thread.start()
    try:
        yield Emulator(server.url, link)
    finally:
        stop.set()
        thread.join(timeout=5)
        server.close()


@contextlib.contextmanager
def sim_device_process(*args: str) -> Iterator[tuple[subprocess.Popen[str], list[str]]]:
    """``python -m sim_device ARGS``; yields the process and its first stdout lines (URLs).

    Started and stopped by the demo's own helper (``controller.commands.demo``), so tests and
    ``selscan demo`` tear the process down the same way.
    """
    wanted = 2 if "--rangefinder-listen" in args else 1
    with demo.sim_device_process(*args, urls=wanted, start_timeout_s=10) as (proc, lines):
        yield proc, lines


def distances_to_scene(points: npt.NDArray[np.float64], scene: str) -> npt.NDArray[np.float64]:
    """Unsigned distance (m) from each point to the built-in scene's surface."""
    o3d = open3d()
    mesh = build_scene(scene)
    raycast = o3d.t.geometry.RaycastingScene()
    raycast.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(mesh.triangles.astype(np.uint32)),
    )
    query = o3d.core.Tensor(points.astype(np.float32))
    return np.asarray(raycast.compute_distance(query).numpy(), dtype=np.float64)
