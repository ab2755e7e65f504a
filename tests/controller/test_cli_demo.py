"""``selscan demo``: a generated cloud through the same path as ``selscan model``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.exit_codes import ExitCode
from selscan.cloud_io import read_points


def test_demo_writes_the_cloud_and_the_model(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--json"]) == 0
    stdout, stderr = capsys.readouterr()
    assert stderr == ""
    summary = json.loads(stdout)
    assert summary["points"] == 6000
    assert summary["algo"] == "gng"
    assert summary["rois"]
    cloud = read_points(out / "coarse_cloud.ply")
    assert cloud.shape == (6000, 3)
    for name in ("map_nodes.ply", "map_edges.npy", "rois.json", "roi_nodes.ply", "summary.json"):
        assert (out / name).is_file(), name
    # The same path as `selscan model` on that cloud gives the same map.
    assert main(["model", str(out / "coarse_cloud.ply"), "--json"]) == 0
    again = json.loads(capsys.readouterr()[0])
    for key in ("map_size", "edges", "quantization_error", "signals", "rois"):
        assert again[key] == summary[key], key
    # The generated cloud is the same every run.
    assert main(["demo", "--out", str(tmp_path / "second"), "--json"]) == 0
    capsys.readouterr()
    np.testing.assert_array_equal(read_points(tmp_path / "second" / "coarse_cloud.ply"), cloud)


def test_demo_human_summary(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["demo", "--out", str(tmp_path / "d")]) == 0
    stdout, _ = capsys.readouterr()
    assert "6000-point coarse scan" in stdout
    assert "regions" in stdout
    assert "wrote" in stdout


def test_demo_unwritable_out(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["demo", "--out", str(blocker / "x")]) == ExitCode.STORAGE
    _, stderr = capsys.readouterr()
    assert stderr.startswith("selscan demo: error: cannot write to")
