"""Emulator speed: batch ray casting in rays/s (issue 4, "Speed").

Run ``.venv/bin/python benchmarks/bench_emulator.py`` (``--quick`` for a short run). The ray
part casts a 0.1 degree raster over each built-in scene, three ways side by side in one run
(the machine is shared and noisy, so the ratios mean more than the absolute figures):

- ``open3d``: raw ``RaycastingScene.cast_rays`` on a ready float32 (n, 6) tensor, the floor;
- ``MeshScene.cast``: our batch wrapper (packing, normalising, float64 ranges);
- ``Rangefinder.measure``: the device's whole shot model from integer positions (directions,
  ray casting, counter-based noise, strength and flags), in one batch and in rows of 61 rays
  (one row of a 61 x 61 raster per call, as the device shoots them);

and, as the simple reference, one ``MeshScene.cast`` call per ray on a small sample.
End-to-end points/s over a pty and TCP are added by :func:`transport_figures` (the device
side's benchmark) when it exists.
"""

from __future__ import annotations

import argparse
import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from drivers.protocol import RasterMode, points_per_second
from drivers.serial_driver import SerialScannerDriver
from selscan.geometry import beam_directions, polar_from_points
from selscan.o3d import open3d
from selscan.windows import ScanWindow
from sim_device.link import DeviceLink
from sim_device.options import EmulatorOptions, build_scanner
from sim_device.rangefinder import NoiseModel, Rangefinder, RangefinderConfig
from sim_device.scene import MeshScene
from sim_device.scenes import SCENES, build_scene
from sim_device.transports import PtyServer, TcpServer
from sim_device.urlhandler import register_url_handler


@dataclass(frozen=True)
class RayFigure:
    """One measured rate."""

    scene: str
    method: str
    rays: int
    seconds: float

    @property
    def rays_per_s(self) -> float:
        return self.rays / self.seconds


def _best_of(repeats: int, work: Callable[[], object]) -> float:
    """Fastest wall time of ``repeats`` runs: the least disturbed by other load."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - start)
    return float(best)


def _raster_positions(scene: MeshScene, res_arcsec: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer positions of a raster at ``res_arcsec`` spanning the mesh as seen from 0."""
    pan, tilt, _ = polar_from_points(scene.mesh.vertices)
    per_deg = 3600.0 / res_arcsec
    pp, tt = np.meshgrid(
        np.arange(np.floor(pan.min() * per_deg), np.ceil(pan.max() * per_deg), dtype=np.int64),
        np.arange(np.floor(tilt.min() * per_deg), np.ceil(tilt.max() * per_deg), dtype=np.int64),
    )
    return pp.ravel(), tt.ravel()


def ray_casting_figures(
    scenes: list[str] | None = None, repeats: int = 3, reference_rays: int = 2000
) -> list[RayFigure]:
    """Rays/s of batch ray casting on each built-in scene (0.1 degree raster, all cores)."""
    figures: list[RayFigure] = []
    for name in scenes or list(SCENES):
        figures.extend(_scene_figures(name, repeats, reference_rays))
    return figures


def _scene_figures(name: str, repeats: int, reference_rays: int) -> list[RayFigure]:
    o3d = open3d()
    res = 360.0  # arc-seconds per position: 0.1 degree
    scene = MeshScene.from_mesh(build_scene(name))
    pan, tilt = _raster_positions(scene, res)
    directions = beam_directions(pan * res / 3600, tilt * res / 3600)
    origins = np.zeros(3)
    rays = np.zeros((len(pan), 6), dtype=np.float32)
    rays[:, 3:] = directions
    tensor = o3d.core.Tensor(rays)
    raw = o3d.t.geometry.RaycastingScene()
    raw.add_triangles(
        o3d.core.Tensor(scene.mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(scene.mesh.triangles.astype(np.uint32)),
    )
    raw.cast_rays(tensor[:1])  # Embree builds its tree on the first cast: keep that out
    rf = Rangefinder(scene, RangefinderConfig(seed=1))
    n = len(pan)
    sample = directions[:: max(1, n // reference_rays)][:reference_rays]

    def rows_of_61() -> None:
        for start in range(0, n, 61):
            rf.measure(pan[start : start + 61], tilt[start : start + 61], res, res)

    def one_by_one() -> None:
        for d in sample:
            scene.cast(origins, d[None, :])

    return [
        RayFigure(name, "open3d", n, _best_of(repeats, lambda: raw.cast_rays(tensor))),
        RayFigure(
            name, "MeshScene.cast", n, _best_of(repeats, lambda: scene.cast(origins, directions))
        ),
        RayFigure(
            name,
            "Rangefinder.measure",
            n,
            _best_of(repeats, lambda: rf.measure(pan, tilt, res, res)),
        ),
        RayFigure(name, "measure, 61-ray rows", n, _best_of(1, rows_of_61)),
        RayFigure(name, "one ray per call", len(sample), _best_of(1, one_by_one)),
    ]


def print_ray_casting(figures: list[RayFigure]) -> None:
    """Print the ray-casting table, each rate also as a ratio to the per-ray reference."""
    print("batch ray casting (0.1 deg raster over each scene, best of repeats)")
    print(f"{'scene':<10} {'method':<22} {'rays':>9} {'Mrays/s':>9} {'x per-ray':>10}")
    for name in dict.fromkeys(f.scene for f in figures):
        rows = [f for f in figures if f.scene == name]
        reference = next(f for f in rows if f.method == "one ray per call").rays_per_s
        for f in rows:
            ratio = f.rays_per_s / reference
            rate = f.rays_per_s / 1e6
            print(f"{f.scene:<10} {f.method:<22} {f.rays:>9} {rate:>9.2f} {ratio:>10.0f}")


# --- end-to-end points/s through the driver (the device side's part) -------------------------

SCENE_E2E = "figurine"
RES_DEG = 185.1428 / 3600


@contextlib.contextmanager
def _serving(kind: str, realtime: bool = False, baud: int = 115200) -> Iterator[str]:
    """A URL for an emulated head on ``kind`` ("pty", "tcp" or "scansim")."""
    if kind == "scansim":
        register_url_handler()
        yield f"scansim://?scene={SCENE_E2E}&noise=0" + ("&realtime=1" if realtime else "")
        return
    device = build_scanner(EmulatorOptions(scene=SCENE_E2E, noise=NoiseModel(0, 0)))
    device.receive(f"@({baud},0,F) ".encode())  # the head's UART rate (pacing, pty check)
    link = DeviceLink(device, device.faults, realtime=realtime)
    server: PtyServer | TcpServer = PtyServer(link) if kind == "pty" else TcpServer(link)
    stop = threading.Event()
    thread = threading.Thread(target=server.serve_forever, args=(stop,), daemon=True)
    thread.start()
    try:
        yield server.url
    finally:
        stop.set()
        thread.join(timeout=5)
        server.close()


def _timed_raster(
    url: str, window: ScanWindow, mode: RasterMode, baud: int = 115200
) -> tuple[int, float, float]:
    """(points, wall seconds from the raster call to its last row, device seconds)."""
    with SerialScannerDriver.from_url(url, mode=mode, baudrate=baud) as driver:
        driver.move_to(window.pan_min_deg, window.tilt_min_deg)
        start_clock = driver.device_seconds()
        start = time.perf_counter()
        points = sum(len(block) for block in driver.raster(window))
        elapsed = time.perf_counter() - start
        device_s = driver.device_seconds() - start_clock
    return points, elapsed, device_s


def transport_figures(quick: bool) -> None:
    """End-to-end points/s through the driver over pty, TCP and in-process, throttled and not.

    Unthrottled: a 61 x 61 stop-and-shoot raster as fast as the emulator goes; the in-process
    ``scansim://`` handler (no OS transport) is the reference. Throttled (``realtime``): a
    continuous sweep paced to 115200 baud and the head's motion timing; the wall time should be
    the larger of what the head needs (its device clock) and what the link needs.
    """
    window = ScanWindow.square((-3.0, 3.0), (-3.0, 3.0), 0.1)
    repeats = 1 if quick else 3
    print(f"end-to-end, unthrottled: {window.n_cols} x {window.n_rows} raster, best of {repeats}")
    rates: dict[str, float] = {}
    for kind in ("scansim", "pty", "tcp"):
        with _serving(kind) as url:
            runs = [_timed_raster(url, window, RasterMode.STOP_AND_SHOOT) for _ in range(repeats)]
        points, elapsed, device_s = min(runs, key=lambda r: r[1])
        rates[kind] = points / elapsed
        print(
            f"  {kind:8s} {points:5d} points in {elapsed:6.3f} s = {points / elapsed:8.0f} "
            f"points/s ({rates[kind] / rates['scansim']:.2f} x in-process; device clock "
            f"{device_s:.1f} s)"
        )
    cols = 241 if quick else 601
    step = RES_DEG  # one position per shot: the sweep runs at the rangefinder's 1 kHz
    sweep = ScanWindow(-(cols // 2) * step, (cols // 2) * step, 0.0, 2 * step, step, step)
    link_limit = points_per_second(115200, min(cols, 250))
    print(
        f"end-to-end, throttled (realtime, 115200 baud): continuous {sweep.n_cols} x "
        f"{sweep.n_rows} raster; link limit {link_limit:.0f} points/s"
    )
    for kind in ("scansim", "pty", "tcp"):
        with _serving(kind, realtime=True) as url:
            points, elapsed, device_s = _timed_raster(url, sweep, RasterMode.CONTINUOUS)
        _print_throttled(kind, points, elapsed, device_s, points / link_limit)
    # At 9600 baud the link binds instead of the head: the pacing follows the baud rate.
    slow_limit = points_per_second(9600, min(cols, 250))
    print(f"  the same at 9600 baud over a pty (link limit {slow_limit:.0f} points/s):")
    with _serving("pty", realtime=True, baud=9600) as url:
        points, elapsed, device_s = _timed_raster(url, sweep, RasterMode.CONTINUOUS, baud=9600)
    _print_throttled("pty", points, elapsed, device_s, points / slow_limit)


def _print_throttled(
    kind: str, points: int, elapsed: float, device_s: float, wire_s: float
) -> None:
    print(
        f"  {kind:8s} {points:5d} points in {elapsed:6.3f} s = {points / elapsed:6.0f} "
        f"points/s; head {device_s:.3f} s, link {wire_s:.3f} s: wall / max of these = "
        f"{elapsed / max(device_s, wire_s):.2f}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one repeat, door only")
    parser.add_argument("--scene", action="append", choices=list(SCENES), help="scene(s) to time")
    args = parser.parse_args(argv)
    scenes = args.scene or (["door"] if args.quick else None)
    print_ray_casting(ray_casting_figures(scenes, repeats=1 if args.quick else 3))
    transport_figures(args.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
