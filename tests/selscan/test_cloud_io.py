"""Point cloud I/O: round trips of every format and a clear error for every bad input."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from selscan.cloud_io import (
    CLOUD_EXTENSIONS,
    CloudFormatError,
    read_cloud,
    read_points,
    write_cloud,
)

FORMATS = [(".ply", True), (".ply", False), (".pcd", True), (".pcd", False)] + [
    (ext, True) for ext in (".xyz", ".csv", ".txt")
]


def _cloud(n: int = 20, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=2.0, size=(n, 3))


def _attributes(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(1)
    return {
        "range": rng.uniform(0.5, 3.0, n),
        "strength": rng.uniform(0, 1, n).astype(np.float32),
        "pan": rng.uniform(-1, 1, n),
        "tilt": rng.uniform(-1, 1, n),
        "level": rng.integers(0, 3, n).astype(np.uint8),
        "roi_id": rng.integers(-1, 5, n),
        "step": np.arange(n, dtype=np.int32),
    }


# --------------------------------------------------------------------------- round trips


@pytest.mark.parametrize(("ext", "binary"), FORMATS)
def test_round_trip_points_and_attributes(tmp_path: Path, ext: str, binary: bool) -> None:
    points = _cloud()
    attributes = _attributes(points.shape[0])
    path = tmp_path / f"cloud{ext}"
    write_cloud(path, points, attributes, binary=binary)
    cloud = read_cloud(path)
    np.testing.assert_array_equal(cloud.points, points)
    assert list(cloud.attributes) == list(attributes)
    for name, values in attributes.items():
        np.testing.assert_array_equal(cloud.attributes[name], values, err_msg=name)
    assert cloud.dropped_nonfinite == 0
    assert len(cloud) == points.shape[0]


@pytest.mark.parametrize(("ext", "binary"), FORMATS)
def test_round_trip_plain_xyz(tmp_path: Path, ext: str, binary: bool) -> None:
    points = _cloud(5)
    path = tmp_path / f"plain{ext.upper()}"  # extensions are case-insensitive
    write_cloud(path, points, binary=binary)
    np.testing.assert_array_equal(read_points(path), points)
    assert read_cloud(path).attributes == {}


def test_binary_formats_keep_integer_types(tmp_path: Path) -> None:
    n = 6
    attrs = {"level": np.arange(n, dtype=np.uint8), "roi_id": np.arange(n, dtype=np.int64) - 2}
    write_cloud(tmp_path / "a.ply", _cloud(n), attrs)
    write_cloud(tmp_path / "a.pcd", _cloud(n), attrs)
    ply = read_cloud(tmp_path / "a.ply").attributes
    pcd = read_cloud(tmp_path / "a.pcd").attributes
    assert ply["level"].dtype == np.uint8
    assert ply["roi_id"].dtype == np.int32  # PLY has no 64-bit integers
    assert pcd["roi_id"].dtype == np.int64


def test_plain_xyz_file_has_no_header(tmp_path: Path) -> None:
    path = tmp_path / "c.xyz"
    write_cloud(path, _cloud(3))
    first = path.read_text().splitlines()[0].split()
    assert len(first) == 3
    float(first[0])


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    points=arrays(
        np.float64,
        st.tuples(st.integers(3, 40), st.just(3)),
        elements=st.floats(allow_nan=False, allow_infinity=False, width=64),
    ),
    fmt=st.sampled_from(FORMATS),
)
def test_hypothesis_round_trip_of_finite_clouds(
    tmp_path: Path, points: np.ndarray, fmt: tuple[str, bool]
) -> None:
    ext, binary = fmt
    path = tmp_path / f"h{ext}"
    write_cloud(path, points, {"step": np.arange(points.shape[0])}, binary=binary)
    cloud = read_cloud(path)
    np.testing.assert_array_equal(cloud.points, points)
    np.testing.assert_array_equal(cloud.attributes["step"], np.arange(points.shape[0]))


# --------------------------------------------------------------------------- reading other writers


def test_reads_text_with_header_comments_and_commas(tmp_path: Path) -> None:
    path = tmp_path / "scan.csv"
    path.write_text(
        "# exported by some scanner\nintensity, Z, X, Y\n\n5, 3.0, 1.0, 2.0\n6, 6, 4, 5\n7,9,7,8\n"
    )
    cloud = read_cloud(path)
    np.testing.assert_array_equal(cloud.points, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    np.testing.assert_array_equal(cloud.attributes["intensity"], [5, 6, 7])


def test_reads_text_extra_columns_without_header(tmp_path: Path) -> None:
    path = tmp_path / "scan.txt"
    path.write_text("1 2 3 10 20\n4\t5 6 11 21\n7 8 9 12 22\n")
    cloud = read_cloud(path)
    np.testing.assert_array_equal(cloud.points[:, 0], [1, 4, 7])
    np.testing.assert_array_equal(cloud.attributes["col3"], [10, 11, 12])
    np.testing.assert_array_equal(cloud.attributes["col4"], [20, 21, 22])


def test_reads_organised_pcd_with_padding_and_histogram(tmp_path: Path) -> None:
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("_", "<u1", (4,)),
                      ("h", "<f4", (2,)), ("rgb", "<u4")])  # fmt: skip
    records = np.zeros(4, dtype=dtype)
    records["x"] = [1, 2, 3, 4]
    records["z"] = 1.5
    records["rgb"] = [7, 8, 9, 10]
    header = (
        "VERSION .7\nFIELDS x y z _ h rgb\nSIZE 4 4 4 1 4 4\nTYPE F F F U F U\n"
        "COUNT 1 1 1 4 2 1\nWIDTH 2\nHEIGHT 2\nVIEWPOINT 0 0 0 1 0 0 0\nDATA binary\n"
    )
    path = tmp_path / "org.pcd"
    path.write_bytes(header.encode() + records.tobytes())
    cloud = read_cloud(path)
    np.testing.assert_array_equal(cloud.points[:, 0], [1, 2, 3, 4])
    assert list(cloud.attributes) == ["rgb"]  # padding and multi-count fields are skipped
    np.testing.assert_array_equal(cloud.attributes["rgb"], [7, 8, 9, 10])


def test_reads_open3d_files_including_compressed_pcd(tmp_path: Path) -> None:
    from selscan.o3d import open3d

    o3d = open3d()
    points = _cloud(30)
    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(points))
    pc.point.intensity = o3d.core.Tensor(np.arange(30, dtype=np.float64).reshape(30, 1))
    o3d.t.io.write_point_cloud(str(tmp_path / "c.pcd"), pc, compressed=True)
    o3d.t.io.write_point_cloud(str(tmp_path / "a.ply"), pc)
    compressed = read_cloud(tmp_path / "c.pcd")
    np.testing.assert_array_equal(compressed.points, points)
    np.testing.assert_array_equal(compressed.attributes["intensity"], np.arange(30))
    np.testing.assert_allclose(read_points(tmp_path / "a.ply"), points)


def test_open3d_reads_what_we_write(tmp_path: Path) -> None:
    from selscan.o3d import open3d

    o3d = open3d()
    points = _cloud(12)
    for name, binary in [("b.ply", True), ("a.ply", False), ("a.pcd", False)]:
        write_cloud(tmp_path / name, points, {"roi_id": np.arange(12)}, binary=binary)
        got = np.asarray(o3d.io.read_point_cloud(str(tmp_path / name)).points)
        np.testing.assert_array_equal(got, points, err_msg=name)
    write_cloud(tmp_path / "b.pcd", points, binary=True)
    got_t = o3d.t.io.read_point_cloud(str(tmp_path / "b.pcd")).point.positions.numpy()
    np.testing.assert_array_equal(got_t, points)


# --------------------------------------------------------------------------- bad input


def _error(path: Path, **kwargs: bool) -> str:
    with pytest.raises(CloudFormatError) as info:
        read_cloud(path, **kwargs)
    message = str(info.value)
    assert message.startswith(str(path))
    assert isinstance(info.value, ValueError)
    return message


def test_missing_file(tmp_path: Path) -> None:
    assert "no such file" in _error(tmp_path / "nope.ply")


def test_directory(tmp_path: Path) -> None:
    (tmp_path / "d.ply").mkdir()
    assert "is a directory" in _error(tmp_path / "d.ply")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file(tmp_path: Path) -> None:
    path = tmp_path / "secret.xyz"
    path.write_text("1 2 3\n4 5 6\n7 8 9\n")
    path.chmod(0)
    try:
        assert "cannot be read" in _error(path)
    finally:
        path.chmod(stat.S_IRUSR | stat.S_IWUSR)


@pytest.mark.parametrize("name", ["cloud.obj", "cloud", "cloud.ply.bak"])
def test_unknown_format_lists_the_working_extensions(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_text("1 2 3\n")
    message = _error(path)
    assert "unknown point cloud format" in message
    for ext in CLOUD_EXTENSIONS:
        assert ext in message


def test_unknown_format_on_write(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.ply, \.pcd"):
        write_cloud(tmp_path / "x.las", _cloud(3))


@pytest.mark.parametrize(("ext", "binary"), FORMATS)
def test_nonfinite_rows_are_refused_with_count_and_first_row(
    tmp_path: Path, ext: str, binary: bool
) -> None:
    points = _cloud(10)
    points[4, 1] = np.nan
    points[7, 2] = np.inf
    points[8, 0] = -np.inf
    path = tmp_path / f"bad{ext}"
    write_cloud(path, points, {"step": np.arange(10)}, binary=binary)
    message = _error(path)
    assert "3 row(s) with NaN or inf" in message
    # Text rows are named by file line (a header line comes first here, and an ascii PCD
    # header is 12 lines long), binary rows by point number.
    text_line = {".pcd": "line 16", ".csv": "line 6", ".xyz": "line 6", ".txt": "line 6"}
    first = "point 5" if ext == ".ply" or (ext == ".pcd" and binary) else text_line[ext]
    assert f"first at {first}" in message, message
    assert "drop_nonfinite" in message

    cloud = read_cloud(path, drop_nonfinite=True)
    assert cloud.dropped_nonfinite == 3
    keep = np.isfinite(points).all(axis=1)
    np.testing.assert_array_equal(cloud.points, points[keep])
    np.testing.assert_array_equal(cloud.attributes["step"], np.arange(10)[keep])


def test_nonfinite_attribute_is_allowed(tmp_path: Path) -> None:
    ranges = np.array([1.0, np.inf, 2.0])  # inf range: no return, a legitimate value
    write_cloud(tmp_path / "r.ply", _cloud(3), {"range": ranges})
    np.testing.assert_array_equal(read_cloud(tmp_path / "r.ply").attributes["range"], ranges)


@pytest.mark.parametrize(("ext", "binary"), FORMATS)
@pytest.mark.parametrize("n", [0, 1, 2])
def test_fewer_than_three_points(tmp_path: Path, ext: str, binary: bool, n: int) -> None:
    path = tmp_path / f"small{ext}"
    write_cloud(path, _cloud(n), binary=binary)
    assert f"holds {n} point(s)" in _error(path)


def test_too_few_points_after_dropping(tmp_path: Path) -> None:
    path = tmp_path / "mostly_nan.xyz"
    path.write_text("1 2 3\nnan 1 1\n4 5 6\n1 inf 1\n")
    message = _error(path, drop_nonfinite=True)
    assert "holds 2 point(s) after dropping 2 non-finite row(s)" in message


def test_empty_text_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.xyz"
    path.write_text("# nothing here\n\n")
    assert "holds 0 point(s)" in _error(path)


def test_wrong_column_count_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "ragged.xyz"
    path.write_text("# comment\n1 2 3\n4 5 6\n7 8\n9 10 11\n")
    assert "line 4 has 2 column(s), expected 3" in _error(path)


def test_wrong_column_count_against_header(tmp_path: Path) -> None:
    path = tmp_path / "ragged.csv"
    path.write_text("x,y,z,range\n1,2,3,4\n1,2,3\n")
    assert "line 3 has 3 column(s), expected 4" in _error(path)


def test_too_few_columns(tmp_path: Path) -> None:
    path = tmp_path / "two.csv"
    path.write_text("1,2\n3,4\n5,6\n")
    assert "line 1 has 2 column(s); x, y, z need 3" in _error(path)


def test_non_numeric_value_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "words.txt"
    path.write_text("1 2 3\n4 five 6\n7 8 9\n")
    assert "line 2: 'five' is not a number" in _error(path)


def test_binary_bytes_in_a_text_format(tmp_path: Path) -> None:
    path = tmp_path / "binary.xyz"
    path.write_bytes(b"\x00\xff\xfe\x80" * 10)
    assert "is not a text file" in _error(path)


def test_garbage_ply(tmp_path: Path) -> None:
    path = tmp_path / "garbage.ply"
    path.write_bytes(b"this is not a ply file\n")
    assert "is not a valid PLY file" in _error(path)


def test_truncated_binary_ply(tmp_path: Path) -> None:
    path = tmp_path / "cut.ply"
    write_cloud(path, _cloud(100))
    path.write_bytes(path.read_bytes()[:-50])
    assert "is not a valid PLY file" in _error(path)


def test_ply_without_vertices_or_coordinates(tmp_path: Path) -> None:
    path = tmp_path / "novertex.ply"
    header = "ply\nformat ascii 1.0\nelement face 0\n"
    path.write_text(header + "property list uchar int vertex_indices\nend_header\n")
    assert "no 'vertex' element" in _error(path)
    header = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
    path.write_text(header + "end_header\n1 2\n3 4\n5 6\n")
    assert "has no z coordinate column" in _error(path)


def test_truncated_binary_pcd(tmp_path: Path) -> None:
    path = tmp_path / "cut.pcd"
    write_cloud(path, _cloud(10))
    path.write_bytes(path.read_bytes()[:-8])
    assert "PCD binary data is truncated" in _error(path)


def test_pcd_header_problems(tmp_path: Path) -> None:
    path = tmp_path / "h.pcd"
    path.write_text("VERSION .7\nFIELDS x y z\n")
    assert "no DATA line" in _error(path)
    path.write_text("FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n")
    assert "differ in length" in _error(path)
    path.write_text("FIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nPOINTS 1\nDATA ascii\n1 2 3\n")
    assert "header is malformed" in _error(path)
    path.write_text("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA zip\n1 2 3\n")
    assert "DATA 'zip' is unknown" in _error(path)


def test_pcd_ascii_count_mismatch(tmp_path: Path) -> None:
    path = tmp_path / "n.pcd"
    path.write_text(
        "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 4\nDATA ascii\n1 2 3\n4 5 6\n7 8 9\n"
    )
    assert "POINTS 4, but the file holds 3 rows" in _error(path)
    path.write_text(
        "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 3\nDATA ascii\n1 2 3\n4 5\n7 8 9\n"
    )
    assert "line 7 has 2 column(s), expected 3" in _error(path)


# --------------------------------------------------------------------------- writing


def test_write_is_atomic_and_leaves_no_temp_file(tmp_path: Path) -> None:
    path = tmp_path / "c.ply"
    write_cloud(path, _cloud(5))
    before = path.read_bytes()
    with pytest.raises(ValueError, match="does not fit in int32"):
        write_cloud(path, _cloud(5), {"big": np.full(5, 2**40)})
    assert path.read_bytes() == before  # the failed write left the old file alone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.ply"]


@pytest.mark.parametrize(
    ("points", "attributes", "match"),
    [
        (np.zeros((4, 2)), {}, r"shape \(n, 3\)"),
        (np.zeros((4, 3)), {"x": np.zeros(4)}, "other than x, y and z"),
        (np.zeros((4, 3)), {"bad name": np.zeros(4)}, "must be an identifier"),
        (np.zeros((4, 3)), {"r": np.zeros(3)}, r"expected \(4,\)"),
        (np.zeros((4, 3)), {"s": np.array(["a"] * 4)}, "must be numeric"),
    ],
)
def test_write_rejects_bad_arguments(
    tmp_path: Path, points: np.ndarray, attributes: dict[str, np.ndarray], match: str
) -> None:
    with pytest.raises(ValueError, match=match):
        write_cloud(tmp_path / "c.pcd", points, attributes)
    assert list(tmp_path.iterdir()) == []


def test_written_files_get_ordinary_permissions(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        write_cloud(tmp_path / "new.ply", _cloud(3))
        assert stat.S_IMODE((tmp_path / "new.ply").stat().st_mode) == 0o644
        (tmp_path / "kept.xyz").write_text("")
        (tmp_path / "kept.xyz").chmod(0o640)
        write_cloud(tmp_path / "kept.xyz", _cloud(3))  # replacing keeps the old file's mode
        assert stat.S_IMODE((tmp_path / "kept.xyz").stat().st_mode) == 0o640
    finally:
        os.umask(old)
