"""Putting a mesh of any size in front of the scanner, and writing meshes out as PLY.

``--place auto --size M --distance D`` scales a mesh uniformly so that its bounding-box
diagonal is ``M`` metres and moves its bounding-box centre to ``(0, 0, D)``: on the beam at
pan = tilt = 0, ``D`` metres ahead. The 4x4 transform applied is returned so that the emulator
can print it and a session can record it; ``T @ [x, y, z, 1]`` maps file coordinates to the
scanner frame.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from selscan.o3d import open3d
from sim_device.scene import FloatArray, Mesh, MeshError

#: Placement modes of ``--place``: ``none`` takes the file as scanner-frame metres.
PLACE_MODES = ("none", "auto")


@dataclass(frozen=True)
class Placement:
    """A placed mesh and how it got there.

    Attributes
    ----------
    mesh : Mesh
        The mesh in the scanner frame.
    transform : (4, 4) float64
        Homogeneous transform from the original coordinates to the scanner frame.
    scale : float
        The uniform scale factor inside ``transform``.
    """

    mesh: Mesh
    transform: FloatArray
    scale: float

    def describe(self) -> str:
        """A one-line, human-readable account of the transform, for the log."""
        rows = "; ".join(" ".join(f"{x:.9g}" for x in row) for row in self.transform)
        lo, hi = self.mesh.bounds
        centre = ", ".join(f"{x:.4f}" for x in (lo + hi) / 2)
        return (
            f"placed {self.mesh.name}: scale {self.scale:.9g}, bounding-box centre at "
            f"({centre}) m, diagonal {self.mesh.diagonal_m:.4f} m; transform [{rows}]"
        )

    def as_record(self) -> dict[str, Any]:
        """JSON-ready record of the placement (for a session manifest)."""
        return {
            "mode": "auto",
            "mesh": self.mesh.name,
            "scale": self.scale,
            "diagonal_m": self.mesh.diagonal_m,
            "transform": self.transform.tolist(),
        }


def auto_transform(mesh: Mesh, size_m: float, distance_m: float) -> FloatArray:
    """The 4x4 transform of :func:`auto_place`, without applying it.

    Raises
    ------
    ValueError
        ``size_m`` or ``distance_m`` is not a positive number, or the placed mesh would
        reach back to the scanner (``distance_m <= size_m / 2``).
    MeshError
        The mesh has no extent (all vertices in one point).
    """
    for label, value in (("--size", size_m), ("--distance", distance_m)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{label} must be a positive number of metres, got {value}")
    if distance_m <= size_m / 2:
        raise ValueError(
            f"--distance {distance_m} m is too close for --size {size_m} m: the mesh would "
            f"reach the scanner; use a distance above {size_m / 2} m"
        )
    diagonal = mesh.diagonal_m
    if not diagonal > 0:
        raise MeshError(f"{mesh.name}: all vertices coincide, so the mesh cannot be scaled")
    lo, hi = mesh.bounds
    scale = size_m / diagonal
    transform = np.diag([scale, scale, scale, 1.0])
    transform[:3, 3] = np.array([0.0, 0.0, distance_m]) - scale * (lo + hi) / 2
    return transform


def auto_place(mesh: Mesh, size_m: float, distance_m: float) -> Placement:
    """Scale ``mesh`` to a bounding-box diagonal of ``size_m`` centred ``distance_m`` ahead.

    Raises
    ------
    ValueError, MeshError
        See :func:`auto_transform`.
    """
    transform = auto_transform(mesh, size_m, distance_m)
    return Placement(mesh.transformed(transform), transform, float(transform[0, 0]))


def export_ply(mesh: Mesh, path: str | os.PathLike[str]) -> Path:
    """Write ``mesh`` as a binary PLY file (atomically: a partial file never appears).

    Raises
    ------
    ValueError
        The file name does not end in ``.ply``.
    OSError
        The directory does not exist or the file cannot be written.
    """
    target = Path(path)
    if target.suffix.lower() != ".ply":
        raise ValueError(f"{target}: the export writes PLY; give a file name ending in .ply")
    if not target.parent.is_dir():
        raise OSError(f"{target}: the directory {target.parent} does not exist")
    o3d = open3d()
    scratch = target.with_name(f".{target.stem}.{os.getpid()}.partial.ply")
    try:
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            written = o3d.io.write_triangle_mesh(str(scratch), mesh.to_open3d())
        if not written:
            raise OSError(f"{target}: Open3D could not write the file (permissions or space?)")
        os.replace(scratch, target)
    finally:
        scratch.unlink(missing_ok=True)
    return target
