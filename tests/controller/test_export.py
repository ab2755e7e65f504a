"""``selscan export``: every format read back by its own reader and compared with the session.

One real session on the emulator (the figurine, with a beam offset so that the offset must be
in every exported point) is exported to E57, LAS, PLY, PCD (binary and ascii) and XYZ; pye57,
laspy, plyfile and selscan.cloud_io read the files back.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from controller.artifacts import beam_offset_of
from controller.cli import main
from controller.exit_codes import ExitCode
from controller.export import export_session
from controller.export.las import SCALE_M
from controller.session import start_session
from controller.session_keys import RasterKey
from controller.store import SessionStore
from drivers.interface import STRENGTH_FULL_SCALE
from selscan.cloud_io import read_cloud
from selscan.geometry import beam_directions, points_from_polar

from session_helpers import scansim_url, small_config  # isort: skip

OFFSET = [0.012, -0.02, 0.035]
ATTRIBUTES = ["level", "roi_id", "step", "pan", "tilt"]


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("export") / "session"
    driver = {"url": scansim_url("figurine"), "options": {"beam_offset_m": OFFSET}}
    outcome = start_session(small_config(out, "figurine", driver=driver))
    assert outcome.error is None, outcome.error
    return out


@pytest.fixture(scope="module")
def merged(session: Path) -> dict[str, np.ndarray]:
    cloud = read_cloud(session / "merged.ply")
    assert sorted(cloud.attributes) == sorted(ATTRIBUTES)
    return {"xyz": cloud.points, **cloud.attributes}


@pytest.fixture
def interrupted(session: Path, tmp_path: Path) -> Path:
    """The session as if it had stopped after the coarse scan: no fine rasters, no merge."""
    partial = tmp_path / "partial"
    partial.mkdir()
    manifest = json.loads((session / "manifest.json").read_text())
    manifest["state"] = "aborted"
    (partial / "manifest.json").write_text(json.dumps(manifest))
    shutil.copytree(session / "rasters" / "coarse", partial / "rasters" / "coarse")
    return partial


def _e57(session: Path, tmp_path: Path):
    import pye57

    out = tmp_path / "session.e57"
    assert main(["export", str(session), "--format", "e57", "--out", str(out)]) == ExitCode.OK
    return pye57.E57(str(out))


def test_e57_holds_one_structured_scan_per_raster(session: Path, tmp_path: Path):
    store = SessionStore(session)
    manifest = store.read_manifest()
    offset = beam_offset_of(manifest)
    assert offset == tuple(OFFSET)
    keys = sorted(store.rasters(), key=lambda k: (k.level, k.roi_id, k.window))
    assert keys[0] == RasterKey.COARSE
    assert len(keys) > 2
    e57 = _e57(session, tmp_path)
    assert e57.scan_count == len(keys)
    for index, key in enumerate(keys):
        raster = store.read_raster(key)
        header = e57.get_header(index)
        assert header["name"].value() == key.name
        np.testing.assert_array_equal(header.rotation, [1.0, 0.0, 0.0, 0.0])
        np.testing.assert_array_equal(header.translation, [0.0, 0.0, 0.0])
        assert header["intensityLimits"]["intensityMaximum"].value() == STRENGTH_FULL_SCALE
        assert header["sensorSerialNumber"].value() == manifest["device"]["serial"]
        assert header["sensorModel"].value() == manifest["device"]["model"]
        data = e57.read_scan_raw(index)
        xyz = np.stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]], axis=1)
        hit = np.isfinite(raster.range_m)
        expected = points_from_polar(raster.pan_deg, raster.tilt_deg, raster.range_m, offset)
        np.testing.assert_array_equal(xyz[hit], expected[hit], err_msg=key.name)
        # a ray without a return keeps its direction on the grid, flagged "direction only"
        np.testing.assert_allclose(
            xyz[~hit], beam_directions(raster.pan_deg, raster.tilt_deg)[~hit], atol=1e-15
        )
        np.testing.assert_array_equal(data["cartesianInvalidState"], np.where(hit, 0, 1))
        np.testing.assert_array_equal(data["rowIndex"], raster.row)
        np.testing.assert_array_equal(data["columnIndex"], raster.col)
        np.testing.assert_array_equal(data["intensity"], raster.strength)
        assert (data["intensity"][hit] > 0).all()  # every return has a strength
        assert header["indexBounds"]["rowMaximum"].value() == raster.window.n_rows - 1
        assert header["indexBounds"]["columnMaximum"].value() == raster.window.n_cols - 1


def test_e57_valid_points_hold_the_merged_model_and_the_session_metadata(
    session: Path, tmp_path: Path, merged: dict[str, np.ndarray]
):
    from scipy.spatial import cKDTree

    manifest = json.loads((session / "manifest.json").read_text())
    e57 = _e57(session, tmp_path)
    scans = [e57.read_scan(i, intensity=True, row_column=True) for i in range(e57.scan_count)]
    valid = np.concatenate(
        [np.stack([s["cartesianX"], s["cartesianY"], s["cartesianZ"]], axis=1) for s in scans]
    )
    assert valid.shape[0] == manifest["points_coarse"] + manifest["points_fine"]
    distance, _ = cKDTree(valid).query(merged["xyz"])
    assert distance.max() < 1e-12  # every merged point is one of the rasters' points
    metadata = json.loads(e57.root["selscan:session"].value())
    assert metadata["device"] == manifest["device"]
    assert metadata["config"] == manifest["config"]
    assert metadata["versions"]["selscan"] == manifest["versions"]["selscan"]
    (tmp_path / "again").mkdir()
    again = _e57(session, tmp_path / "again")
    assert e57.root["guid"].value() == again.root["guid"].value()  # the session's identity
    assert (tmp_path / "again" / "session.e57").read_bytes() == Path(e57.path).read_bytes()


def test_a_second_e57_implementation_reads_the_same_points(session: Path, tmp_path: Path):
    """The Rust ``e57`` crate (PyPI ``e57``) shares no code with libE57, which wrote the file."""
    rust_e57 = pytest.importorskip("e57")
    store = SessionStore(session)
    offset = beam_offset_of(store.read_manifest())
    e57 = _e57(session, tmp_path)
    keys = [e57.get_header(i)["name"].value() for i in range(e57.scan_count)]
    expected = []
    for name in keys:
        key = RasterKey.parse(name)
        assert key is not None
        raster = store.read_raster(key)
        hit = np.isfinite(raster.range_m)
        points = points_from_polar(raster.pan_deg, raster.tilt_deg, raster.range_m, offset)
        expected.append(points[hit])
    read = rust_e57.read_points(str(tmp_path / "session.e57"))
    # its reader skips the rays flagged invalid (no return), as E57 asks of a reader
    np.testing.assert_array_equal(read.points, np.concatenate(expected))


def test_las_14_holds_the_merged_model_with_extra_bytes(
    session: Path, tmp_path: Path, merged: dict[str, np.ndarray]
):
    import laspy

    out = tmp_path / "model.las"
    assert main(["export", str(session), "--format", "las", "--out", str(out)]) == ExitCode.OK
    las = laspy.read(out)
    assert str(las.header.version) == "1.4"
    assert list(las.point_format.extra_dimension_names) == ATTRIBUTES
    np.testing.assert_array_equal(las.header.scales, [SCALE_M] * 3)
    xyz = np.stack([las.x, las.y, las.z], axis=1)
    assert np.abs(xyz - merged["xyz"]).max() <= SCALE_M / 2 + 1e-12  # 0.1 mm grid
    for name in ATTRIBUTES:
        np.testing.assert_array_equal(np.asarray(las[name]), merged[name], err_msg=name)
    assert las.header.generating_software.startswith("selscan ")
    manifest = json.loads((session / "manifest.json").read_text())
    assert las.header.creation_date.isoformat() == manifest["created"][:10]
    again = tmp_path / "again.las"
    export_session(session, again)
    assert again.read_bytes() == out.read_bytes()  # the same session, the same file


@pytest.mark.parametrize(
    ("suffix", "extra"),
    [(".ply", []), (".ply", ["--ascii"]), (".pcd", []), (".pcd", ["--ascii"]), (".xyz", [])],
    ids=["ply", "ply-ascii", "pcd", "pcd-ascii", "xyz"],
)
def test_clouds_read_back_equal_to_the_merged_model(
    session: Path, tmp_path: Path, merged: dict[str, np.ndarray], suffix: str, extra: list[str]
):
    out = tmp_path / f"model{suffix}"
    args = ["export", str(session), "--format", suffix[1:], "--out", str(out), *extra]
    assert main(args) == ExitCode.OK
    cloud = read_cloud(out)
    np.testing.assert_array_equal(cloud.points, merged["xyz"])
    for name in ATTRIBUTES:
        np.testing.assert_array_equal(cloud.attributes[name], merged[name], err_msg=name)
    if suffix == ".ply" and not extra:
        assert out.read_bytes() == (session / "merged.ply").read_bytes()  # as stored
    if suffix == ".ply":
        from plyfile import PlyData

        vertex = PlyData.read(str(out))["vertex"]
        assert [p.name for p in vertex.properties] == ["x", "y", "z", *ATTRIBUTES]
        np.testing.assert_array_equal(vertex["level"], merged["level"])


def test_the_format_follows_the_extension(session: Path, tmp_path: Path, capsys):
    out = tmp_path / "model.pcd"
    assert main(["export", str(session), "--out", str(out)]) == ExitCode.OK
    assert b"\nFIELDS x y z level roi_id step pan tilt\n" in out.read_bytes()[:200]
    assert "(pcd, " in capsys.readouterr().out


def test_export_only_reads_even_while_a_controller_holds_the_session(session: Path, tmp_path: Path):
    before = {p: p.stat().st_mtime_ns for p in session.rglob("*")}
    fd = os.open(session / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running controller holds it
        export_session(session, tmp_path / "a.e57")
        export_session(session, tmp_path / "a.las")
    finally:
        os.close(fd)
    after = {p: p.stat().st_mtime_ns for p in session.rglob("*")}
    assert after == before


def test_an_interrupted_session_exports_its_rasters_as_e57(interrupted: Path, tmp_path: Path):
    import pye57

    out = tmp_path / "partial.e57"
    result = export_session(interrupted, out)
    assert (result.scans, result.state) == (1, "aborted")
    assert pye57.E57(str(out)).scan_count == 1


@pytest.mark.parametrize("fmt", ["las", "ply", "pcd", "xyz"])
def test_no_merged_model_yet_is_an_input_error(interrupted: Path, tmp_path: Path, capsys, fmt):
    out = tmp_path / f"model.{fmt}"
    code = main(["export", str(interrupted), "--format", fmt, "--out", str(out)])
    assert code == ExitCode.INPUT
    err = capsys.readouterr().err
    assert "no merged model yet (state 'aborted')" in err
    assert "--format e57" in err
    assert f"selscan resume {interrupted}" in err
    assert err.count("\n") == 1
    assert not out.exists()


def test_a_damaged_chunk_is_left_out_and_named(session: Path, tmp_path: Path, capsys):
    copy = tmp_path / "s"
    shutil.copytree(session, copy)
    chunk = sorted((copy / "rasters" / "coarse").glob("rows-*.npz"))[-1]
    chunk.write_bytes(b"")
    out = tmp_path / "d.e57"
    assert main(["export", str(copy), "--out", str(out)]) == ExitCode.OK
    printed = capsys.readouterr().out
    assert f"left out {chunk}: damaged measurement chunk: the file is empty" in printed


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p / "missing", "no such session directory"),
        (lambda p: p, "not a selscan session (no manifest.json)"),
    ],
    ids=["missing", "not-a-session"],
)
def test_not_a_session_is_an_input_error(tmp_path: Path, capsys, make, message):
    code = main(["export", str(make(tmp_path)), "--out", str(tmp_path / "x.e57")])
    assert code == ExitCode.INPUT
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1


def test_an_existing_out_is_kept_without_force(session: Path, tmp_path: Path, capsys):
    out = tmp_path / "model.las"
    out.write_bytes(b"another survey")
    assert main(["export", str(session), "--out", str(out)]) == ExitCode.USAGE
    assert "exists and is kept: choose another file, or add --force" in capsys.readouterr().err
    assert out.read_bytes() == b"another survey"
    assert main(["export", str(session), "--out", str(out), "--force"]) == ExitCode.OK
    assert out.read_bytes()[:4] == b"LASF"


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p / "missing" / "m.e57", "No such file or directory; choose a writable folder"),
        (lambda p: (p / "d.e57").mkdir() or p / "d.e57", "it is a directory"),
    ],
    ids=["no-folder", "a-directory"],
)
def test_an_unwritable_out_is_a_storage_error(session: Path, tmp_path: Path, capsys, make, message):
    code = main(["export", str(session), "--out", str(make(tmp_path))])
    assert code == ExitCode.STORAGE
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1


def test_a_read_only_folder_is_a_storage_error(session: Path, tmp_path: Path, capsys):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        if os.access(folder, os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        code = main(["export", str(session), "--out", str(folder / "m.las")])
        assert code == ExitCode.STORAGE
        assert "Permission denied; choose a writable folder" in capsys.readouterr().err
    finally:
        folder.chmod(0o755)


def test_a_format_the_extension_contradicts_is_a_usage_error(session: Path, tmp_path, capsys):
    code = main(["export", str(session), "--format", "las", "--out", str(tmp_path / "m.ply")])
    assert code == ExitCode.USAGE
    assert "does not end in .las" in capsys.readouterr().err
    code = main(["export", str(session), "--out", str(tmp_path / "m.e57"), "--ascii"])
    assert code == ExitCode.USAGE
    assert "--ascii is for ply and pcd; e57 has one encoding" in capsys.readouterr().err
    code = main(["export", str(session), "--out", str(tmp_path / "m.obj")])
    assert code == ExitCode.USAGE
    assert "cannot tell the format from '.obj'; add --format" in capsys.readouterr().err
