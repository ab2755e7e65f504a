"""benchmarks/selective_vs_uniform.py measures what ``selscan run`` does.

docs/results.md reports the benchmark's selective models as the sessions' own; these tests
hold it to that. The same window, steps, margin, noise and seed as a real session on the
in-process emulator (coarser than the benchmark's, to stay quick): one level must give the
session's merged model exactly, two levels the session's within 1 % of the points (a session
plans each first-level region's cloud as its own source, the benchmark their union).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from controller.config import validate_config
from controller.session import start_session
from selscan.cloud_io import read_cloud
from sim_device.scenes import build_scene
from sim_device.urlhandler import register_url_handler

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import selective_vs_uniform as svu

register_url_handler()

SCENE, NOISE, SEED = "figurine", "0.2,0", 7
#: 1.03 deg coarse, 0.206 deg fine, 0.51 deg margin: the benchmark's ratios at twice the step.
SETUP = svu.Setup(coarse_pos=20, fine_pos=4, margin=10 * svu.RESOLUTION_DEG, seed=SEED)


def _session_points(out: Path, levels: int, fine_step: float) -> np.ndarray:
    window = svu.coarse_window(build_scene(SCENE), SETUP.coarse_step)
    data: dict[str, Any] = {
        "seed": SEED,
        "levels": levels,
        "driver": {"url": f"scansim://?scene={SCENE}&seed={SEED}&noise={NOISE}"},
        "coarse": {
            "pan_deg": [window.pan_min_deg, window.pan_max_deg],
            "tilt_deg": [window.tilt_min_deg, window.tilt_max_deg],
            "step_deg": SETUP.coarse_step,
        },
        "roi": {"strategy": "refine_edges", "margin_deg": SETUP.margin},
        "fine": {"step_deg": fine_step},
        "output": {"dir": str(out)},
    }
    outcome = start_session(validate_config(data))
    assert outcome.state == "done", outcome.error
    return np.asarray(read_cloud(out / "merged.ply").points, dtype=np.float64)


def _benchmark_points(strategy: str) -> np.ndarray:
    mesh = build_scene(SCENE)
    window = svu.coarse_window(mesh, SETUP.coarse_step)
    scanner = svu.Scanner(f"scansim://?scene={SCENE}&seed={SEED}&noise={NOISE}")
    try:
        step, cues = svu.first_step(strategy, SETUP), svu.fill_cues_of(strategy, SETUP)
        shot = svu.coarse_scan(scanner, window, SETUP, step, cues)
        model = svu.train_maps(shot.cloud, SEED)["GNG"]
        acquired = svu.selective(scanner, shot, model, strategy, SETUP, {})
    finally:
        scanner.close()
    return acquired.points


def _same_points(a: np.ndarray, b: np.ndarray) -> None:
    """The same clouds up to order and float32 storage: a one-to-one nearest match."""
    assert a.shape == b.shape
    dist, idx = cKDTree(b).query(a)
    assert float(dist.max()) < 1e-5  # metres; the PLY keeps float32
    assert np.unique(idx).size == idx.size


def test_one_level_is_the_sessions_merged_model(tmp_path: Path) -> None:
    session = _session_points(tmp_path / "s", levels=1, fine_step=SETUP.fine_step)
    bench = _benchmark_points("refine_edges")
    assert session.shape[0] > 0
    _same_points(session, bench)


def test_two_levels_are_the_sessions_within_one_percent(tmp_path: Path) -> None:
    session = _session_points(tmp_path / "s", levels=2, fine_step=2 * SETUP.fine_step)
    bench = _benchmark_points("refine_edges@2")
    assert session.shape[0] > 0
    assert abs(bench.shape[0] - session.shape[0]) <= 0.01 * session.shape[0]
