"""``selscan evaluate``: score a scanned cloud against the mesh it was scanned from.

Two forms::

    selscan evaluate SESSION_DIR --mesh FILE [--json]
    selscan evaluate --cloud FILE --mesh FILE [--json]

The mesh must be in the scanner frame (metres), as given to ``sim-device`` (its ``--export``
writes the placed mesh). The figures (accuracy, completeness, precision, F-score, feature
completeness, feature density ratio; see ``docs/architecture.md``, section "Evaluation") come
from :mod:`selscan.evaluation`; this module reads the inputs, checks them and prints a table or,
with ``--json``, one JSON object on stdout.

A session directory is read by :func:`read_session` through the session store, read-only: its
manifest gives the cost figures, the store the merged model's path. Module imports stay
light (numpy, open3d and the evaluation load inside the handler) because ``controller.cli``
imports every command module.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.commands._cloud_input import cli_message
from controller.errors import CliError
from controller.exit_codes import ExitCode

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from selscan.evaluation import AcquisitionCost, Evaluation

MESH_EXTENSIONS = (".ply", ".stl", ".obj", ".off", ".gltf", ".glb")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``evaluate`` subcommand."""
    p = subparsers.add_parser(
        "evaluate",
        help="score a session's merged cloud (or any cloud) against the ground-truth mesh",
        description=(
            "Compare a scanned cloud with the mesh it was scanned from: accuracy (mean and "
            "p95 point-to-mesh distance), completeness of the surface the scanner could see, "
            "precision and F-score at tau = 0.25, 0.5 and 1 % of the mesh's bounding-box "
            "diagonal D, feature completeness and the feature density ratio, and the cost. "
            "Give a session directory or --cloud FILE."
        ),
    )
    p.add_argument("session", metavar="SESSION_DIR", nargs="?", help="a session directory")
    p.add_argument("--cloud", type=Path, metavar="FILE", help="a cloud file instead of a session")
    p.add_argument(
        "--mesh",
        type=Path,
        metavar="FILE",
        required=True,
        help=f"ground-truth mesh in the scanner frame, metres ({', '.join(MESH_EXTENSIONS)})",
    )
    p.add_argument(
        "--origin",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        default=(0.0, 0.0, 0.0),
        help="scanner origin the cloud was seen from (default 0 0 0)",
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="S", help="seed of the surface sample (default 0)"
    )
    p.add_argument(
        "--max-samples",
        type=int,
        metavar="N",
        help="cap on the dense surface sample (default 3,000,000; lower is faster, coarser)",
    )
    p.add_argument(
        "--drop-nonfinite",
        action="store_true",
        help="drop cloud rows with NaN or inf coordinates instead of refusing the cloud",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(handler=handle)


# --------------------------------------------------------------------------- the session reader


@dataclass(frozen=True)
class SessionCloud:
    """What ``evaluate`` needs from a session: the merged cloud's path and the cost figures."""

    merged: Path
    points_acquired: int | None
    rays_fired: int | None
    device_seconds: float | None


def _count(manifest: dict[str, Any], name: str) -> float | None:
    value = manifest.get(name)
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    return None


def read_session(directory: Path) -> SessionCloud:
    """Read the merged cloud's path and the cost of a session directory, without changing it.

    The directory is opened through :class:`controller.store.SessionStore` (which owns the
    layout) for reading only: no lock is taken and no temporary file is cleaned, so a session
    still running is left alone. The manifest gives the cost: ``points_coarse`` +
    ``points_fine`` (the points acquired), ``rays`` and ``device_seconds``.

    Raises
    ------
    controller.errors.CliError
        Not a directory, no or unreadable manifest, or no merged model (yet).
    """
    from controller.errors import SessionStorageError  # lazy: the store loads numpy
    from controller.store import SessionStore

    try:
        store = SessionStore.open(directory)
        manifest = store.read_manifest()
    except SessionStorageError as err:
        raise CliError(
            f"{err}; give a directory written by `selscan run`, or a cloud file with --cloud",
            ExitCode.INPUT,
        ) from err
    merged = store.merged_path
    if not merged.is_file():
        raise CliError(
            f"{directory}: the session (state {manifest.get('state', 'unknown')!r}) has no "
            f"merged model ({merged.name} is missing); finish it with `selscan resume`, or "
            "evaluate a stage's cloud under clouds/ with --cloud",
            ExitCode.INPUT,
        )
    coarse, fine = _count(manifest, "points_coarse"), _count(manifest, "points_fine")
    points = None if coarse is None and fine is None else int((coarse or 0) + (fine or 0))
    rays = _count(manifest, "rays")
    return SessionCloud(
        merged=merged,
        points_acquired=points,
        rays_fired=None if rays is None else int(rays),
        device_seconds=_count(manifest, "device_seconds"),
    )


# --------------------------------------------------------------------------- inputs


def load_mesh(path: Path) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Read a triangle mesh's vertices and triangles.

    Raises
    ------
    controller.errors.CliError
        Missing file, unknown format, unreadable or corrupt file, or no triangles.
    """
    # lazy: numpy and open3d (~0.5 s) load only when a mesh is read
    import numpy as np

    from selscan.o3d import open3d

    if not path.is_file():
        raise CliError(f"{path}: no such mesh file; check the path", ExitCode.INPUT)
    if path.suffix.lower() not in MESH_EXTENSIONS:
        raise CliError(
            f"{path}: unknown mesh format {path.suffix or '(no extension)'!r}; "
            f"use one of {', '.join(MESH_EXTENSIONS)}",
            ExitCode.INPUT,
        )
    if path.suffix.lower() == ".ply" and not _starts_with(path, b"ply"):
        raise CliError(f"{path}: not a PLY file (it does not start with 'ply')", ExitCode.INPUT)
    o3d = open3d()
    # Open3D reports a failed read as a warning on stdout, which would break --json output.
    with (
        o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error),
        _native_stderr_captured() as native_errors,
    ):
        mesh = o3d.io.read_triangle_mesh(str(path))
    verts = np.asarray(mesh.vertices, dtype=np.float64)
    tris = np.asarray(mesh.triangles, dtype=np.int64)
    errors = [line for line in native_errors if "error" in line.lower()]
    if tris.shape[0] == 0 or errors:
        if errors:
            what = f"the file is corrupt or truncated: {errors[0]}"
        elif verts.shape[0]:
            what = "it is a point cloud, not a mesh"
        else:
            what = "the file is empty or not a mesh"
        raise CliError(
            f"{path}: cannot be read as a triangle mesh ({what}); give the mesh the cloud was "
            "scanned from, e.g. the one `sim-device --export` writes",
            ExitCode.INPUT,
        )
    return verts, tris


@contextlib.contextmanager
def _native_stderr_captured() -> Iterator[list[str]]:
    """Collect what C code (Open3D's file readers) writes to fd 2, instead of showing it."""
    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", "replace")
            lines.extend(line.strip() for line in text.splitlines() if line.strip())


def _starts_with(path: Path, magic: bytes) -> bool:

    try:
        with path.open("rb") as f:
            return f.read(len(magic)) == magic
    except OSError as err:
        raise CliError(f"{path}: cannot be read: {err.strerror or err}", ExitCode.INPUT) from err


def _cloud_and_cost(args: argparse.Namespace) -> tuple[Path, AcquisitionCost | None]:
    from selscan.evaluation import AcquisitionCost  # lazy: scipy, ~0.4 s

    if (args.session is None) == (args.cloud is None):
        raise CliError("give either SESSION_DIR or --cloud FILE (exactly one)")
    if args.cloud is not None:
        return Path(args.cloud), None
    session = read_session(Path(args.session))
    if session.points_acquired is None:
        return session.merged, None  # the cloud's own size stands in
    cost = AcquisitionCost(session.points_acquired, session.rays_fired, session.device_seconds)
    return session.merged, cost


def _read_points(path: Path, drop_nonfinite: bool) -> npt.NDArray[np.float64]:
    from selscan.cloud_io import CloudFormatError, read_points  # lazy: numpy

    try:
        return read_points(path, drop_nonfinite=drop_nonfinite)
    except CloudFormatError as err:
        raise CliError(cli_message(err), ExitCode.INPUT) from err


# --------------------------------------------------------------------------- the command


def handle(args: argparse.Namespace) -> int:
    """Run ``selscan evaluate``; bad input raises :class:`controller.errors.CliError`."""
    from selscan.evaluation import MAX_SAMPLES, GroundTruth, evaluate_cloud  # lazy: scipy

    if args.max_samples is not None and args.max_samples < 1000:
        raise CliError("--max-samples must be at least 1000")
    cloud_path, cost = _cloud_and_cost(args)
    verts, tris = load_mesh(Path(args.mesh))
    points = _read_points(cloud_path, args.drop_nonfinite)
    try:
        truth = GroundTruth(
            verts,
            tris,
            origin=args.origin,
            seed=args.seed,
            max_samples=args.max_samples or MAX_SAMPLES,
        )
    except ValueError as err:
        raise CliError(f"{args.mesh}: {err}", ExitCode.INPUT) from err
    try:
        result = evaluate_cloud(points, truth, cost=cost)
    except ValueError as err:
        raise CliError(f"{cloud_path}: {err}", ExitCode.INPUT) from err
    if args.json:
        out = {"cloud": str(cloud_path), "mesh": str(args.mesh), **result.to_dict()}
        if args.session is not None:
            out["session_dir"] = str(args.session)
        sys.stdout.write(json.dumps(out) + "\n")
    else:
        print_table(result, cloud_path, Path(args.mesh))
    return int(ExitCode.OK)


def _mm(metres: float) -> str:
    return f"{1000 * metres:.3f} mm"


def _pct(share: float) -> str:
    return "-" if math.isnan(share) else f"{100 * share:6.2f} %"


def print_table(result: Evaluation, cloud: Path, mesh: Path) -> None:
    """The human-readable report."""
    d = result.diagonal_m
    cost = result.cost
    print(f"cloud  {cloud} ({result.cloud_points:,} points)")
    print(f"mesh   {mesh} (bounding-box diagonal D = {d:.4f} m)")
    print(
        f"ground truth: {result.samples:,} surface samples, spacing "
        f"{_mm(result.sample_spacing_m)} ({100 * result.sample_spacing_m / d:.3f} % D); "
        f"{result.visible_samples:,} visible from {result.origin}, "
        f"{result.visible_feature_samples:,} of them features"
    )
    print(
        f"accuracy: mean {_mm(result.accuracy_mean_m)} ({100 * result.accuracy_mean_rel:.4f} % D)"
        f", p95 {_mm(result.accuracy_p95_m)} ({100 * result.accuracy_p95_rel:.4f} % D)"
    )
    print()
    header = ("tau", "tau (mm)", "completeness", "precision", "F-score", "feature compl.")
    print(f"{header[0]:>9}  {header[1]:>9}  " + "  ".join(f"{h:>14}" for h in header[2:]))
    for s in result.taus:
        cells = (s.completeness, s.precision, s.fscore, s.feature_completeness)
        print(
            f"{100 * s.tau_fraction:>5.2f} % D  {1000 * s.tau_m:>9.3f}  "
            + "  ".join(f"{_pct(c):>14}" for c in cells)
        )
    print()
    ratio = result.feature_density_ratio
    shown = "- (no visible features)" if math.isnan(ratio) else f"{ratio:.3f}"
    print(f"feature density ratio: {shown} (1 for uniform sampling)")
    rays = "-" if cost.rays_fired is None else f"{cost.rays_fired:,}"
    secs = "-" if cost.device_seconds is None else f"{cost.device_seconds:.1f}"
    print(f"cost: {cost.points_acquired:,} points acquired, {rays} rays fired, {secs} device s")
