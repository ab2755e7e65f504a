"""``selscan model``: the JSON contract, the files of --out, the options, and every bad input."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.exit_codes import ExitCode
from selscan.cloud_io import read_cloud, write_cloud
from selscan.synthetic import panel_with_handle

SUMMARY_KEYS = [
    "algo",
    "points",
    "map_size",
    "edges",
    "quantization_error",
    "quantization_error_normalized",
    "train_seconds",
    "signals",
    "rois",
]
ROI_KEYS = ["id", "nodes", "points", "bbox_min", "bbox_max", "centroid"]
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cloud_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("cloud") / "panel.ply"
    write_cloud(path, panel_with_handle(1500, np.random.default_rng(7)))
    return path


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    code = main(["model", *argv, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert err == ""
    assert out.endswith("\n")
    assert out.count("\n") == 1  # exactly one line: one JSON object
    return json.loads(out)


def run_error(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = main(["model", *argv])
    out, err = capsys.readouterr()
    assert code != 0
    assert out == ""
    assert err.count("\n") == 1, err  # one line
    assert err.startswith("selscan model: error: ")
    assert "Traceback" not in err
    return code, err


def test_json_has_exactly_the_documented_shape(
    capsys: pytest.CaptureFixture[str], cloud_path: Path
) -> None:
    summary = run_json(capsys, str(cloud_path))
    assert list(summary) == SUMMARY_KEYS
    assert summary["algo"] == "gng"
    assert summary["points"] == 1500
    # Defaults: the paper's lambda=3, one pass: ~N/3 nodes.
    assert summary["signals"] == 1500
    assert 400 <= summary["map_size"] <= 2 + 1500 // 3
    assert summary["edges"] >= summary["map_size"] - 1
    assert 0 < summary["quantization_error"] < 0.01  # metres, on a 200 x 150 mm panel
    assert summary["quantization_error_normalized"] > summary["quantization_error"]
    assert summary["train_seconds"] > 0
    assert summary["rois"], "the panel has regions"
    for i, roi in enumerate(summary["rois"]):
        assert list(roi) == ROI_KEYS
        assert roi["id"] == i
        assert roi["nodes"] >= 3
        lo, hi, c = (np.array(roi[k]) for k in ("bbox_min", "bbox_max", "centroid"))
        assert (lo <= c).all()
        assert (c <= hi).all()
        assert 1.1 < c[2] < 1.3  # cloud units: the panel is 1.2 m from the scanner
    sizes = [r["nodes"] for r in summary["rois"]]
    assert sizes == sorted(sizes, reverse=True)


def test_same_seed_same_map_other_seed_other_map(
    capsys: pytest.CaptureFixture[str], cloud_path: Path
) -> None:
    def without_time(d: dict) -> dict:
        return {k: v for k, v in d.items() if k != "train_seconds"}

    a = run_json(capsys, str(cloud_path), "--seed", "3")
    b = run_json(capsys, str(cloud_path), "--seed", "3")
    c = run_json(capsys, str(cloud_path), "--seed", "4")
    assert without_time(a) == without_time(b)
    assert without_time(a) != without_time(c)


def test_gng_options_reach_training(capsys: pytest.CaptureFixture[str], cloud_path: Path) -> None:
    capped = run_json(
        capsys, str(cloud_path), "--lambda", "50", "--a-max", "40", "--eps-b", "0.1",
        "--eps-n", "0.002", "--alpha", "0.6", "--decay", "0.99", "--max-nodes", "60",
        "--max-epochs", "100",
    )  # fmt: skip
    assert capped["map_size"] == 60
    assert capped["signals"] == 50 * 58  # 2 start nodes, one insertion per 50 signals
    limited = run_json(capsys, str(cloud_path), "--max-signals", "300")
    assert limited["signals"] == 300
    assert limited["map_size"] == 2 + 300 // 3
    epochs = run_json(capsys, str(cloud_path), "--max-epochs", "2", "--lambda", "100")
    assert epochs["signals"] == 3000


def test_target_error_is_in_cloud_units(
    capsys: pytest.CaptureFixture[str], cloud_path: Path
) -> None:
    target_m = 0.0015
    summary = run_json(capsys, str(cloud_path), "--target-error", str(target_m), "--lambda", "20")
    assert summary["quantization_error"] <= target_m
    # Stopped near the target, not run on to a much finer map.
    assert summary["quantization_error"] > 0.7 * target_m


def test_roi_options(capsys: pytest.CaptureFixture[str], cloud_path: Path) -> None:
    base = run_json(capsys, str(cloud_path), "--min-roi-nodes", "2")
    strict = run_json(capsys, str(cloud_path), "--min-roi-nodes", "10")
    loose = run_json(capsys, str(cloud_path), "--roi-factor", "3")
    assert min(r["nodes"] for r in strict["rois"]) >= 10
    assert len(strict["rois"]) < len(base["rois"])
    assert loose["rois"][0]["nodes"] > base["rois"][0]["nodes"]


def test_human_summary(capsys: pytest.CaptureFixture[str], cloud_path: Path) -> None:
    assert main(["model", str(cloud_path)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert "1500 points" in out
    assert "stopped by max_epochs" in out
    assert "nodes" in out
    assert "regions" in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)


def test_out_directory_files(
    capsys: pytest.CaptureFixture[str], cloud_path: Path, tmp_path: Path
) -> None:
    out = tmp_path / "new" / "model"
    summary = run_json(capsys, str(cloud_path), "--out", str(out))
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["map_nodes.ply", "map_edges.npy", "rois.json", "roi_nodes.ply", "summary.json"]
    )
    nodes = read_cloud(out / "map_nodes.ply")
    assert len(nodes) == summary["map_size"]
    edges = np.load(out / "map_edges.npy")
    assert edges.dtype == np.int64
    assert edges.shape == (summary["edges"], 2)
    assert (edges[:, 0] < edges[:, 1]).all()
    assert edges.max() < summary["map_size"]
    # The ROI labels on map_nodes.ply agree with rois.json and roi_nodes.ply.
    rois = json.loads((out / "rois.json").read_text())
    assert [{k: r[k] for k in ROI_KEYS} for r in rois["regions"]] == summary["rois"]
    labels = nodes.attributes["roi_id"]
    for region in rois["regions"]:
        assert sorted(np.flatnonzero(labels == region["id"])) == region["node_ids"]
    roi_nodes = read_cloud(out / "roi_nodes.ply")
    assert len(roi_nodes) == sum(r["nodes"] for r in summary["rois"])
    rows = roi_nodes.attributes["node_id"]
    np.testing.assert_array_equal(roi_nodes.points, nodes.points[rows])
    np.testing.assert_array_equal(roi_nodes.attributes["roi_id"], labels[rows])
    # Nodes are in cloud units: the panel is 1.2 m away.
    assert abs(float(np.median(nodes.points[:, 2])) - 1.2) < 0.01
    details = json.loads((out / "summary.json").read_text())
    assert {k: details[k] for k in SUMMARY_KEYS} == summary
    assert details["stop_reason"] == "max_epochs"
    assert details["params"]["lam"] == 3
    assert details["roi_threshold"] > 0


def test_nonfinite_rows(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    points = panel_with_handle(300, np.random.default_rng(1))
    points[[10, 20]] = np.nan
    path = tmp_path / "holes.xyz"
    write_cloud(path, points)
    code, err = run_error(capsys, str(path))
    assert code == ExitCode.INPUT
    assert "2 row(s) with NaN or inf" in err
    assert "line 11" in err
    assert "remove them or add --drop-nonfinite to drop them" in err
    assert "drop_nonfinite=True" not in err  # the library's keyword, not the operator's flag
    summary = run_json(capsys, str(path), "--drop-nonfinite")
    assert summary["points"] == 298


@pytest.mark.parametrize("magnitude", [1e155, 1e200, 1e308])
def test_extreme_coordinates_give_one_message_and_no_numpy_warning(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, magnitude: float
) -> None:
    points = panel_with_handle(50, np.random.default_rng(2)) * magnitude
    path = tmp_path / "huge.xyz"
    write_cloud(path, points)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning would fail the test
        code, err = run_error(capsys, str(path))
    assert code == ExitCode.INPUT
    assert "RuntimeWarning" not in err
    assert err.count("\n") == 1, err
    assert "overflow when squared: check the cloud's units" in err


@pytest.mark.parametrize(
    ("name", "content", "expected"),
    [
        ("missing.ply", None, "no such file"),
        ("cloud.obj", "v 1 2 3\n", "unknown point cloud format '.obj'"),
        ("two.xyz", "1 2 3\n4 5 6\n", "holds 2 point(s)"),
        ("ragged.csv", "1,2,3\n4,5\n6,7,8\n", "line 2 has 2 column(s)"),
        ("same.xyz", "1 2 3\n1 2 3\n1 2 3\n", "all points coincide"),
        ("bad.ply", "not a ply\n", "is not a valid PLY file"),
    ],
)
def test_bad_clouds(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    name: str,
    content: str | None,
    expected: str,
) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    code, err = run_error(capsys, str(path))
    assert code == ExitCode.INPUT
    assert expected in err
    assert str(path) in err


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--eps-b", "2"], "invalid gng parameter: --eps-b must lie in (0, 1]"),
        (["--eps-n", "-0.1"], "invalid gng parameter: --eps-n must lie in [0, 1]"),
        (["--alpha", "0"], "invalid gng parameter: --alpha must lie in (0, 1]"),
        (["--decay", "1.5"], "invalid gng parameter: --decay must lie in (0, 1]"),
        (["--lambda", "0"], "invalid gng parameter: --lambda must be an integer >= 1"),
        (["--a-max", "-1"], "invalid gng parameter: --a-max must be an integer >= 0"),
        (["--max-nodes", "1"], "invalid gng parameter: --max-nodes must be an integer >= 3"),
        (["--max-signals", "0"], "invalid gng parameter: --max-signals must be an integer >= 1"),
        (["--max-epochs", "0"], "invalid gng parameter: --max-epochs must be an integer >= 1"),
        (["--target-error", "-1"], "invalid gng parameter: --target-error must be a positive"),
        (["--algo", "ng", "--nodes", "1"], "invalid ng parameter: --nodes must be at least 2"),
        (["--algo", "ng", "--nodes", "100000"], ": --nodes=100000 exceeds the"),
        (["--algo", "ng", "--nodes", "20", "--max-signals", "0"], "ng parameter: --max-signals"),
        (["--nodes", "50"], "--nodes do(es) not apply to --algo gng"),
        (["--algo", "ng"], "--algo ng needs --nodes N"),
        (["--algo", "ng", "--nodes", "20", "--lambda", "5"], "--lambda do(es) not apply"),
        (["--algo", "ng", "--nodes", "20", "--a-max", "5"], "--a-max do(es) not apply"),
        (["--adapt-epochs", "-1"], "--adapt-epochs must be a non-negative integer; got -1"),
        (["--adapt-plateau", "1"], "--adapt-plateau must lie in [0, 1); got 1.0"),
        (["--adapt-plateau", "nan"], "--adapt-plateau must lie in [0, 1)"),
        (["--algo", "ng", "--nodes", "20", "--adapt-epochs", "3"], "--adapt-epochs do(es) not"),
        (["--roi-factor", "0"], "--roi-factor must be positive"),
        (["--roi-factor", "nan"], "--roi-factor must be positive"),
        (["--min-roi-nodes", "1"], "--min-roi-nodes must be at least 2"),
        (["--seed", "-1"], "--seed must be a non-negative integer"),
    ],
)
def test_bad_options(
    capsys: pytest.CaptureFixture[str], cloud_path: Path, argv: list[str], expected: str
) -> None:
    code, err = run_error(capsys, str(cloud_path), *argv)
    assert code == ExitCode.USAGE
    assert expected in err
    # The operator sees the flags they typed, never the library's field names.
    for field in ("lam", "a_max", "eps_b", "eps_n", "max_nodes", "n_nodes", "target_error"):
        assert f"{field} " not in err
        assert f"{field}=" not in err


def test_unwritable_out(
    capsys: pytest.CaptureFixture[str], cloud_path: Path, tmp_path: Path
) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("in the way")
    code, err = run_error(capsys, str(cloud_path), "--out", str(blocker / "sub"))
    assert code == ExitCode.STORAGE
    assert "cannot write to" in err


def test_console_script_prints_one_json_object(cloud_path: Path) -> None:
    exe = Path(sys.executable).with_name("selscan")
    if not exe.exists():
        exe = REPO / ".venv" / "bin" / "selscan"
    done = subprocess.run(
        [str(exe), "model", str(cloud_path), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)  # raises if anything else is on stdout
    assert list(summary) == SUMMARY_KEYS
    assert summary["points"] == 1500


def test_console_script_bad_input_has_no_traceback(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("selscan")
    if not exe.exists():
        exe = REPO / ".venv" / "bin" / "selscan"
    done = subprocess.run(
        [str(exe), "model", str(tmp_path / "nowhere.pcd"), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == ExitCode.INPUT
    assert done.stdout == ""
    assert done.stderr.count("\n") == 1
    assert "no such file" in done.stderr
    assert "Traceback" not in done.stderr


def test_help_shows_the_real_gng_defaults() -> None:
    from dataclasses import asdict

    from controller.commands.model import GNG_DEFAULTS
    from selscan.gng import GNGParams

    defaults = asdict(GNGParams())
    assert {k: defaults[k] for k in GNG_DEFAULTS} == GNG_DEFAULTS


def test_ng_baseline(capsys: pytest.CaptureFixture[str], cloud_path: Path) -> None:
    summary = run_json(capsys, str(cloud_path), "--algo", "ng", "--nodes", "80")
    assert list(summary) == SUMMARY_KEYS
    assert summary["algo"] == "ng"
    assert summary["map_size"] == 80
    assert summary["signals"] == 1500  # one pass by default
    assert summary["edges"] > 0
    assert summary["rois"]
    gng = run_json(capsys, str(cloud_path), "--max-nodes", "80", "--lambda", "100")
    # Same map size, both errors in the same (cloud) units and of the same order.
    assert 0.3 < summary["quantization_error"] / gng["quantization_error"] < 3.0
    two = run_json(capsys, str(cloud_path), "--algo", "ng", "--nodes", "80", "--max-epochs", "2")
    assert two["signals"] == 3000
    fixed = run_json(
        capsys, str(cloud_path), "--algo", "ng", "--nodes", "80", "--max-signals", "700"
    )
    assert fixed["signals"] == 700


def test_ng_more_nodes_than_points(capsys: pytest.CaptureFixture[str], cloud_path: Path) -> None:
    code, err = run_error(capsys, str(cloud_path), "--algo", "ng", "--nodes", "2000")
    assert code == ExitCode.USAGE
    assert "exceeds the 1500 points" in err


def test_adapt_epochs_converge_the_map_and_the_default_is_the_papers(
    capsys: pytest.CaptureFixture[str], cloud_path: Path, tmp_path: Path
) -> None:
    capped = [str(cloud_path), "--max-nodes", "200", "--seed", "3"]
    faithful = run_json(capsys, *capped, "--out", str(tmp_path / "a"))
    zero = run_json(capsys, *capped, "--adapt-epochs", "0")
    assert zero == {**faithful, "train_seconds": zero["train_seconds"]}
    converged = run_json(capsys, *capped, "--adapt-epochs", "5", "--out", str(tmp_path / "b"))
    assert converged["map_size"] <= faithful["map_size"]
    assert converged["quantization_error"] < faithful["quantization_error"]
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["convergence"] is None
    details = json.loads((tmp_path / "b" / "summary.json").read_text())
    record = details["convergence"]
    assert 1 <= record["adapt_epochs"] <= 5
    assert record["quantization_error_grown"] == pytest.approx(faithful["quantization_error"])
    assert record["quantization_error_converged"] == pytest.approx(converged["quantization_error"])
    assert details["stop_reason"] == "max_nodes+adapted"
    assert details["params"]["adapt_epochs"] == 5
    assert main(["model", *capped, "--adapt-epochs", "5"]) == 0
    out = capsys.readouterr()[0]
    assert f"{record['adapt_epochs']} epochs without insertion" in out
