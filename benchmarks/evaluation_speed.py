"""How long `selscan evaluate` takes: ground truth per mesh, then scoring a 200k-point cloud.

For each built-in scene (and each mesh in ../shared/meshes when present, scaled to a 0.4 m
diagonal and centred 1.2 m ahead) it ray-casts a uniform pan/tilt raster from the origin, keeps
the first 200k hits, adds 0.2 mm of range noise, then times:

- ``truth``: building :class:`selscan.evaluation.GroundTruth` (dense sample, visibility, features);
- ``score``: :func:`selscan.evaluation.evaluate_cloud` on the cloud;
- ``reference``: a plain two-way nearest-neighbour (Chamfer) pass with Open3D's
  ``compute_point_cloud_distance`` between the cloud and the visible samples, the usual quick
  cloud-to-cloud comparison, as the yardstick for ``score``.

Run: ``.venv/bin/python benchmarks/evaluation_speed.py [--points N] [--scenes door,...]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from selscan.evaluation import GroundTruth, evaluate_cloud
from selscan.geometry import beam_directions
from selscan.o3d import open3d
from sim_device.scenes import build_scene, list_scenes

SHARED_MESHES = Path(__file__).resolve().parents[2] / "shared" / "meshes"


def raster_cloud(
    verts: np.ndarray, tris: np.ndarray, points: int, rng: np.random.Generator
) -> np.ndarray:
    """About ``points`` hits of a uniform pan/tilt raster over the mesh, with range noise."""
    o3d = open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(tris.astype(np.uint32))
    )
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])  # fmt: skip
    pan = np.degrees(np.arctan2(corners[:, 0], corners[:, 2]))
    tilt = np.degrees(np.arctan2(corners[:, 1], np.hypot(corners[:, 0], corners[:, 2])))
    step = 0.5
    hits = np.zeros((0, 3))
    while True:  # halve the step until the raster has enough hits
        p, t = np.meshgrid(
            np.arange(pan.min(), pan.max(), step), np.arange(tilt.min(), tilt.max(), step)
        )
        d = beam_directions(p.ravel(), t.ravel())
        rays = np.hstack([np.zeros_like(d), d]).astype(np.float32)
        r = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)
        ok = np.isfinite(r)
        hits = d[ok] * (r[ok] + rng.normal(0.0, 2e-4, int(ok.sum())))[:, None]
        if hits.shape[0] >= points:
            return hits[rng.choice(hits.shape[0], points, replace=False)]
        step /= 2


def meshes() -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Built-in scenes, then the shared meshes placed at toy-object size."""
    out = []
    for name, _ in list_scenes():
        mesh = build_scene(name)
        out.append((name, mesh.vertices, mesh.triangles.astype(np.int64)))
    if SHARED_MESHES.is_dir():
        o3d = open3d()
        for path in sorted(SHARED_MESHES.glob("*")):
            if path.suffix.lower() not in (".obj", ".ply"):
                continue
            m = o3d.io.read_triangle_mesh(str(path))
            v = np.asarray(m.vertices)
            lo, hi = v.min(axis=0), v.max(axis=0)
            v = (v - (lo + hi) / 2) * (0.4 / np.linalg.norm(hi - lo)) + [0.0, 0.0, 1.2]
            out.append((path.stem, v, np.asarray(m.triangles).astype(np.int64)))
    return out


def reference_seconds(cloud: np.ndarray, visible: np.ndarray) -> float:
    o3d = open3d()
    a = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
    b = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(visible))
    t = time.perf_counter()
    a.compute_point_cloud_distance(b)
    b.compute_point_cloud_distance(a)
    return time.perf_counter() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=200_000)
    parser.add_argument("--scenes", help="comma-separated names to run (default: all)")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    wanted = set(args.scenes.split(",")) if args.scenes else None
    print(
        f"{'mesh':<16} {'samples':>9} {'visible':>8} {'truth s':>8} {'score s':>8} "
        f"{'ref s':>6} {'score/ref':>9} {'compl@0.25%':>11} {'feat@0.25%':>10} {'ratio':>6}"
    )
    for name, verts, tris in meshes():
        if wanted is not None and name not in wanted:
            continue
        cloud = raster_cloud(verts, tris, args.points, rng)
        t0 = time.perf_counter()
        truth = GroundTruth(verts, tris)
        t1 = time.perf_counter()
        result = evaluate_cloud(cloud, truth)
        t2 = time.perf_counter()
        ref = reference_seconds(cloud, truth.samples[truth.visible])
        s = result.at(0.0025)
        print(
            f"{name:<16} {result.samples:>9,} {result.visible_samples:>8,} {t1 - t0:>8.2f} "
            f"{t2 - t1:>8.2f} {ref:>6.2f} {(t2 - t1) / ref:>9.2f} "
            f"{100 * s.completeness:>10.1f}% {100 * s.feature_completeness:>9.1f}% "
            f"{result.feature_density_ratio:>6.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
