"""Building an emulated head from options: the world, the rangefinder, the faults.

The ``sim-device`` command line and the in-process ``scansim://`` URL handler both describe an
emulator with :class:`EmulatorOptions` and build it here, so they accept the same things.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from sim_device.device import DeviceConfig, EmulatedScanner
from sim_device.faults import FaultConfig, FaultInjector
from sim_device.link import DeviceLink
from sim_device.placement import Placement, auto_place, export_ply
from sim_device.rangefinder import NoiseModel, Rangefinder, RangefinderConfig
from sim_device.scene import Mesh, MeshScene, read_mesh
from sim_device.scenes import SCENES, build_scene, list_scenes

DEFAULT_SCENE = "door"
PLAIN_PTU = DeviceConfig(scan_extensions=False)
"""A plain pan-tilt unit: no ``$`` extensions (115200 baud at power-up, as an E-series PTU)."""


@dataclass(frozen=True)
class EmulatorOptions:
    """Everything that defines one emulated head.

    ``mesh`` (a file in scanner-frame metres) and ``scene`` (a built-in name) exclude each
    other; with neither, the ``door`` scene is used.
    """

    scene: str | None = None
    mesh: str | None = None
    seed: int = 0
    noise: NoiseModel = field(default_factory=NoiseModel)
    faults: FaultConfig = field(default_factory=FaultConfig)
    realtime: bool = False
    check_baud: bool = True
    ptu_only: bool = False
    home_at_power_up: bool = False

    def __post_init__(self) -> None:
        if self.scene is not None and self.mesh is not None:
            raise ValueError("give either a mesh file or a built-in scene, not both")
        if self.scene is not None and self.scene not in SCENES:
            names = ", ".join(sorted(SCENES))
            raise ValueError(f"unknown scene {self.scene!r}; the built-in scenes are {names}")


def load_mesh(options: EmulatorOptions) -> Mesh:
    """The mesh the options name.

    Raises
    ------
    sim_device.scene.MeshError
        For a missing, unreadable, empty or triangle-less mesh file.
    """
    if options.mesh is not None:
        return read_mesh(options.mesh)
    return build_scene(options.scene or DEFAULT_SCENE)


def build_rangefinder(mesh: Mesh, options: EmulatorOptions) -> Rangefinder:
    """A rangefinder looking into ``mesh`` with the options' noise and seed."""
    config = RangefinderConfig(noise=options.noise, seed=options.seed)
    if options.mesh is None and mesh is build_scene(options.scene or DEFAULT_SCENE):
        return Rangefinder(_scene_of_builtin(options.scene or DEFAULT_SCENE), config)
    return Rangefinder(MeshScene.from_mesh(mesh), config)


@functools.cache
def _scene_of_builtin(name: str) -> MeshScene:
    """One ray-casting scene per built-in mesh and process (building the BVH takes seconds)."""
    return MeshScene.from_mesh(build_scene(name))


def build_scanner(
    options: EmulatorOptions, rangefinder: Rangefinder | None = None
) -> EmulatedScanner:
    """The head: a laser head, or with ``ptu_only`` a plain pan-tilt unit without a laser."""
    injector = FaultInjector(options.faults)
    home = options.home_at_power_up
    if options.ptu_only:
        return EmulatedScanner(None, replace(PLAIN_PTU, home_at_power_up=home), injector)
    if rangefinder is None:
        rangefinder = build_rangefinder(load_mesh(options), options)
    return EmulatedScanner(rangefinder, DeviceConfig(home_at_power_up=home), injector)


def scene_list() -> list[tuple[str, str]]:
    """``(name, description)`` of every built-in scene."""
    return list_scenes()


@dataclass(frozen=True)
class World:
    """What the laser looks at: the mesh (placed, if asked), and how it got there."""

    mesh: Mesh
    rangefinder: Rangefinder
    placement: Placement | None = None

    @classmethod
    def load(
        cls,
        *,
        mesh: str | None,
        scene: str | None,
        place: str | None,
        size_m: float | None,
        distance_m: float | None,
        seed: int,
        noise: NoiseModel,
    ) -> World:
        """Read or build the mesh, place it if ``place == "auto"``, aim a rangefinder at it.

        Raises
        ------
        sim_device.scene.MeshError
            An unusable mesh file.
        ValueError
            Inconsistent options (``--size`` without ``--place auto``, say).
        """
        options = EmulatorOptions(scene=scene, mesh=mesh, seed=seed, noise=noise)
        loaded = load_mesh(options)
        if place == "auto":
            if size_m is None or distance_m is None:
                raise ValueError("--place auto needs --size M and --distance D")
            placed = auto_place(loaded, size_m, distance_m)
            return cls(placed.mesh, build_rangefinder(placed.mesh, options), placed)
        if size_m is not None or distance_m is not None:
            raise ValueError("--size and --distance only apply with --place auto")
        return cls(loaded, build_rangefinder(loaded, options))

    def report(self) -> list[str]:
        """Lines that say what the emulator serves (for stderr and logs)."""
        lo, hi = self.mesh.bounds
        lines = [
            f"mesh {self.mesh.name}: {len(self.mesh.vertices)} vertices, "
            f"{len(self.mesh.triangles)} triangles, bounds {np.round(lo, 4).tolist()} .. "
            f"{np.round(hi, 4).tolist()} m"
        ]
        if self.placement is not None:
            lines.append(self.placement.describe())
        return lines

    def export(self, path: str) -> Path:
        """Write the mesh the laser sees (after placement) to a PLY file."""
        return export_ply(self.mesh, path)


def build_links(
    world: World,
    faults: FaultConfig,
    *,
    realtime: bool,
    two_devices: bool,
    baud: int = PLAIN_PTU.baud,
    home_at_power_up: bool = False,
) -> list[DeviceLink]:
    """The ports to serve: one laser head, or a plain PTU plus an LWNX rangefinder.

    In the two-device case both share one lock and one pose: the rangefinder measures along
    the PTU's current beam. Faults act on the head's port (the PTU's, with two devices).
    """
    injector = FaultInjector(faults)
    if not two_devices:
        config = DeviceConfig(baud=baud, home_at_power_up=home_at_power_up)
        head = EmulatedScanner(world.rangefinder, config, injector)
        return [DeviceLink(head, injector, realtime=realtime)]
    from sim_device.lwnx_device import EmulatedLwnxRangefinder

    lock = threading.Lock()
    config = replace(PLAIN_PTU, baud=baud, home_at_power_up=home_at_power_up)
    ptu = EmulatedScanner(None, config, injector)
    laser = EmulatedLwnxRangefinder(world.rangefinder, ptu)
    return [
        DeviceLink(ptu, injector, realtime=realtime, lock=lock),
        DeviceLink(laser, FaultInjector(), realtime=realtime, lock=lock),
    ]
