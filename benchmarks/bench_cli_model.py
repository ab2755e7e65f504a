"""Wall time of ``selscan model`` on a 6,000-point PLY, the whole process, after a first run.

Target (issue 2): under 3 s. Beside it, as references measured in the same run on this shared
machine: a bare interpreter importing numpy, and the stages of the model path in-process
(read, normalise, train, nearest nodes, metrics, ROI detection, writing --out), so that a slow
total can be traced to imports, compilation or work.

    .venv/bin/python benchmarks/bench_cli_model.py [--points 6000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from selscan.cloud_io import read_cloud, write_cloud
from selscan.synthetic import panel_with_handle

BIN = Path(sys.executable).parent


def _wall(argv: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True)
    return time.perf_counter() - t0


def _cpu(argv: list[str]) -> float:
    """CPU seconds (user + system) of one child run: less sensitive to a busy machine."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(argv, check=True, capture_output=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _stages(cloud: Path, out: Path) -> dict[str, float]:
    from controller.commands.model import ModelRun, write_outputs
    from selscan.gng import GNGParams, train_gng
    from selscan.metrics import map_metrics
    from selscan.normalize import fit_normalization
    from selscan.quantization import nearest_nodes
    from selscan.roi import detect_regions

    times: dict[str, float] = {}
    t = time.perf_counter()
    points = read_cloud(cloud).points
    times["read"] = time.perf_counter() - t
    t = time.perf_counter()
    norm = fit_normalization(points)
    normalized = norm.apply(points)
    times["normalise"] = time.perf_counter() - t
    t = time.perf_counter()
    neural_map = train_gng(normalized, GNGParams(), np.random.default_rng(0))
    times["train (incl. warm-up)"] = time.perf_counter() - t
    t = time.perf_counter()
    winners = nearest_nodes(normalized, neural_map.nodes)
    times["nearest nodes"] = time.perf_counter() - t
    t = time.perf_counter()
    metrics = map_metrics(neural_map, points, norm, winners=winners)
    times["metrics"] = time.perf_counter() - t
    t = time.perf_counter()
    rois = detect_regions(neural_map, points, normalization=norm, winners=winners)
    times["roi"] = time.perf_counter() - t
    run = ModelRun(str(cloud), "gng", {}, points, 0, norm, neural_map, metrics, rois, 1.0, 3)
    t = time.perf_counter()
    write_outputs(run, out)
    times["write --out"] = time.perf_counter() - t
    return times


def main() -> None:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=6000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cloud = Path(tmp) / "panel.ply"
        write_cloud(cloud, panel_with_handle(args.points, np.random.default_rng(0)))
        cmd = [str(BIN / "selscan"), "model", str(cloud), "--json"]
        first = _wall(cmd)
        model = [_wall(cmd) for _ in range(args.repeat)]
        with_out = [_wall([*cmd, "--out", str(Path(tmp) / "o")]) for _ in range(args.repeat)]
        model_cpu = [_cpu(cmd) for _ in range(args.repeat)]
        bare = [_wall([sys.executable, "-c", "import numpy"]) for _ in range(args.repeat)]
        help_only = [_wall([str(BIN / "selscan"), "--help"]) for _ in range(args.repeat)]
        stages = _stages(cloud, Path(tmp) / "stages")
    print(f"selscan model, {args.points}-point PLY, median of {args.repeat} runs (s)")
    print(f"  first run (may compile)        {first:7.3f}")
    print(f"  model --json                   {statistics.median(model):7.3f}   target < 3")
    print(f"  model --json --out DIR         {statistics.median(with_out):7.3f}")
    print(f"  model --json, CPU (user+sys)   {statistics.median(model_cpu):7.3f}")
    print(f"  reference: python -c 'import numpy'  {statistics.median(bare):7.3f}")
    print(f"  reference: selscan --help      {statistics.median(help_only):7.3f}")
    print(
        "  ratio model / bare numpy       "
        f"{statistics.median(model) / statistics.median(bare):7.1f}x"
    )
    print("in-process stages, one run (s)")
    for name, seconds in stages.items():
        print(f"  {name:<30} {seconds:7.4f}")


if __name__ == "__main__":
    main()
