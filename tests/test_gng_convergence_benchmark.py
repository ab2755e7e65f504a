"""benchmarks/gng_convergence.py: on the benchmark's coarse scan the session's map converges
(QE falls, within the epoch bound), and its section of results.md carries the table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import gng_convergence as bench
import selective_vs_uniform as svu

from controller.config import GNGConfig
from sim_device.urlhandler import register_url_handler


def test_the_session_map_converges_on_the_benchmarks_coarse_scan() -> None:
    register_url_handler()
    setup = svu.Setup()
    scan = bench.coarse_scan("keys:0", setup)
    row = bench.measure("keys:0", scan, GNGConfig(), setup.seed, reference=20)
    assert row.points == int(scan.valid.sum())
    assert 0 < row.nodes <= -(-row.points // 4)
    assert 1 <= row.epochs <= 10
    assert row.qe_converged_mm < row.qe_grown_mm
    assert row.qe_reference_mm <= row.qe_converged_mm * 1.001
    args = argparse.Namespace(adapt_epochs=10, adapt_plateau=0.01, reference_epochs=20)
    body = bench.section_body([row], args, setup)
    assert "`.venv/bin/python benchmarks/gng_convergence.py --write`" in body
    assert f"| keys:0 | {row.points} | {row.nodes} | {row.qe_grown_mm:.2f} |" in body
