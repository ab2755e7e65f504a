"""``selscan evaluate`` end to end: files on disk in, a table or one JSON object out."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.exit_codes import ExitCode
from controller.store import FORMAT, MANIFEST, SessionStore
from selscan.cloud_io import read_points, write_cloud
from selscan.o3d import open3d

FAST = ["--max-samples", "30000"]  # a coarse ground truth keeps each run quick


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A cube 1 m ahead of the scanner and a dense cloud on its front (visible) face."""
    root = tmp_path_factory.mktemp("evaluate")
    o3d = open3d()
    box = o3d.geometry.TriangleMesh.create_box(0.3, 0.3, 0.3)
    box.translate((-0.15, -0.15, 1.0))
    mesh = root / "box.ply"
    assert o3d.io.write_triangle_mesh(str(mesh), box)
    rng = np.random.default_rng(0)
    front = np.column_stack([rng.uniform(-0.15, 0.15, (60_000, 2)), np.ones(60_000)])
    cloud = root / "front.ply"
    write_cloud(cloud, front)
    return {"root": root, "mesh": mesh, "cloud": cloud}


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(["evaluate", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_json_is_one_object_with_every_figure(
    files: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = run(
        ["--cloud", str(files["cloud"]), "--mesh", str(files["mesh"]), "--json", *FAST], capsys
    )
    assert code == ExitCode.OK, err
    result = json.loads(out)  # exactly one object: a second line would fail to parse
    assert result["cloud"] == str(files["cloud"])
    assert result["diagonal_m"] == pytest.approx(0.3 * np.sqrt(3))
    assert result["accuracy"]["mean_m"] < 1e-6
    assert set(result["tau"]) == {"0.25%", "0.5%", "1%"}
    for scores in result["tau"].values():
        assert scores["precision"] == 1.0
    assert result["tau"]["1%"]["completeness"] > 0.999
    assert result["feature_density_ratio"] == pytest.approx(1.0, abs=0.1)
    assert result["cost"] == {"points_acquired": 60_000, "rays_fired": None, "device_seconds": None}


def test_table_by_default(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        ["--cloud", str(files["cloud"]), "--mesh", str(files["mesh"]), *FAST], capsys
    )
    assert code == ExitCode.OK
    assert "60,000 points" in out
    for label in ("0.25 % D", "0.50 % D", "1.00 % D", "completeness", "feature density ratio"):
        assert label in out
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)


def _session(root: Path, cloud: Path, **manifest: object) -> Path:
    """A session directory as controller.store lays it out, with a finished merged model."""
    root.mkdir(exist_ok=True)
    (root / "merged.ply").write_bytes(cloud.read_bytes())
    (root / MANIFEST).write_text(json.dumps({"format": FORMAT, **manifest}))
    return root


def test_a_session_directory_passes_its_cost_through(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    session = _session(
        tmp_path / "session",
        files["cloud"],
        state="done",
        merged="merged.ply",
        points_coarse=6_000,
        points_fine=55_000,
        points_merged=60_000,
        rays=75_000,
        device_seconds=42.5,
    )
    code, out, err = run([str(session), "--mesh", str(files["mesh"]), "--json", *FAST], capsys)
    assert code == ExitCode.OK, err
    result = json.loads(out)
    assert result["session_dir"] == str(session)
    assert result["cloud"] == str(session / "merged.ply")
    assert result["cloud_points"] == 60_000
    assert result["cost"] == {"points_acquired": 61_000, "rays_fired": 75_000,
                              "device_seconds": 42.5}  # fmt: skip


def test_a_real_session_store_directory_is_read(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    store = SessionStore.create(tmp_path / "s", {"state": "done", "merged": "merged.ply",
                                                 "points_coarse": 9, "rays": 12})  # fmt: skip
    write_cloud(store.merged_path, read_points(files["cloud"]))
    code, out, err = run([str(store.root), "--mesh", str(files["mesh"]), "--json", *FAST], capsys)
    assert code == ExitCode.OK, err
    assert json.loads(out)["cost"] == {"points_acquired": 9, "rays_fired": 12,
                                       "device_seconds": None}  # fmt: skip


def test_a_running_session_is_read_without_its_lock_or_its_temp_files(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """evaluate only reads: a controller holding the session keeps its lock and its temp files."""
    store = SessionStore.create(tmp_path / "s", {"state": "done", "points_coarse": 9})
    write_cloud(store.merged_path, read_points(files["cloud"]))
    with store.lock():  # the controller of a session still running
        in_flight = store.root / ".manifest.json.abc123.tmp"
        in_flight.write_text("{")
        code, _, err = run([str(store.root), "--mesh", str(files["mesh"]), "--json", *FAST], capsys)
        assert code == ExitCode.OK, err
        assert in_flight.exists()


def _empty_ply(path: Path) -> Path:
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 0\n"
        "property float x\nproperty float y\nproperty float z\nend_header\n"
    )
    return path


@pytest.mark.parametrize(
    ("case", "match"),
    [
        ("missing mesh", "no such mesh file"),
        ("garbage mesh", "not a PLY file"),
        ("truncated mesh", "corrupt or truncated"),
        ("cloud as mesh", "it is a point cloud, not a mesh"),
        ("unknown mesh format", "unknown mesh format"),
        ("missing cloud", "no such file"),
        ("empty cloud", "front_empty.ply"),
        ("nan cloud", "NaN"),
        ("not a session", "not a selscan session (no manifest.json)"),
        ("no merged model", "no merged model"),
        ("corrupt manifest", "manifest.json: damaged manifest:"),
        ("foreign manifest", "not a selscan session manifest"),
    ],
)
def test_bad_input_names_the_problem(
    case: str,
    match: str,
    files: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    mesh, cloud = str(files["mesh"]), ["--cloud", str(files["cloud"])]
    if case == "missing mesh":
        mesh = str(tmp_path / "nope.ply")
    elif case == "garbage mesh":
        (tmp_path / "bad.ply").write_bytes(b"\x00garbage")
        mesh = str(tmp_path / "bad.ply")
    elif case == "truncated mesh":
        (tmp_path / "cut.ply").write_bytes(files["mesh"].read_bytes()[:200])
        mesh = str(tmp_path / "cut.ply")
    elif case == "cloud as mesh":
        mesh = str(files["cloud"])
    elif case == "unknown mesh format":
        (tmp_path / "box.dat").write_bytes(files["mesh"].read_bytes())
        mesh = str(tmp_path / "box.dat")
    elif case == "missing cloud":
        cloud = ["--cloud", str(tmp_path / "nope.ply")]
    elif case == "empty cloud":
        cloud = ["--cloud", str(_empty_ply(tmp_path / "front_empty.ply"))]
    elif case == "nan cloud":
        write_cloud(tmp_path / "nan.xyz", [[0, 0, 1], [0.1, 0, 1], [0, 0.1, 1]])
        text = (tmp_path / "nan.xyz").read_text().splitlines()
        (tmp_path / "nan.xyz").write_text("\n".join([*text, "nan 0 1"]) + "\n")
        cloud = ["--cloud", str(tmp_path / "nan.xyz")]
    elif case == "not a session":
        cloud = [str(tmp_path)]
    elif case == "no merged model":
        (tmp_path / MANIFEST).write_text(json.dumps({"format": FORMAT, "state": "fine_scanning"}))
        cloud = [str(tmp_path)]
    elif case == "foreign manifest":
        (tmp_path / MANIFEST).write_text(json.dumps({"format": "something-else/1"}))
        cloud = [str(tmp_path)]
    elif case == "corrupt manifest":
        (tmp_path / "manifest.json").write_text("{not json")
        cloud = [str(tmp_path)]
    code, out, err = run([*cloud, "--mesh", mesh, "--json", *FAST], capsys)
    assert code == ExitCode.INPUT
    assert out == ""
    assert match in err
    assert err.startswith("selscan evaluate: error: ")


def test_drop_nonfinite_drops_nan_rows(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cloud = tmp_path / "with_nan.xyz"
    rows = [[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.1, 1.0], [np.nan, 0.0, 1.0]]
    cloud.write_text("\n".join(" ".join(str(v) for v in r) for r in rows) + "\n")
    argv = ["--cloud", str(cloud), "--mesh", str(files["mesh"]), "--json", *FAST]
    code, _, err = run(argv, capsys)
    assert code == ExitCode.INPUT
    assert "NaN" in err
    code, out, err = run([*argv, "--drop-nonfinite"], capsys)
    assert code == ExitCode.OK, err
    assert json.loads(out)["cloud_points"] == 3


@pytest.mark.parametrize(
    "argv",
    [
        [],  # neither a session nor --cloud
        ["SESSION", "--cloud", "CLOUD"],  # both
        ["--cloud", "CLOUD", "--max-samples", "10"],
    ],
)
def test_usage_errors(
    argv: list[str], files: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [str(files["root"]) if a == "SESSION" else a for a in argv]
    argv = [str(files["cloud"]) if a == "CLOUD" else a for a in argv]
    code, _, err = run([*argv, "--mesh", str(files["mesh"])], capsys)
    assert code == ExitCode.USAGE
    assert "error:" in err
