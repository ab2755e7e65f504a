"""A bad mesh file gets our message only: Open3D's own reader output stays off both streams."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim_device.scene import MeshError, read_mesh


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".stl", ".off"])
def test_a_corrupt_mesh_is_named_without_the_readers_noise(
    tmp_path: Path, suffix: str, capfd: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / f"bad{suffix}"
    bad.write_text("this is not a mesh\n")
    with pytest.raises(MeshError) as caught:
        read_mesh(bad)
    message = str(caught.value)
    assert f"not a mesh in {suffix[1:].upper()} format" in message
    assert " a OBJ" not in message
    out, err = capfd.readouterr()  # file descriptors 1 and 2, where native code writes
    assert out == ""
    assert err == ""


def test_the_readers_reason_is_quoted_in_the_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.ply"
    bad.write_text("garbage\n")
    with pytest.raises(MeshError, match="Wrong magic number"):
        read_mesh(bad)


def test_stderr_works_after_a_failed_read(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    import os

    bad = tmp_path / "bad.ply"
    bad.write_text("garbage\n")
    with pytest.raises(MeshError):
        read_mesh(bad)
    os.write(2, b"still here\n")
    assert capfd.readouterr().err == "still here\n"
