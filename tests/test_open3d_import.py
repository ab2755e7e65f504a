"""open3d imports through selscan.o3d on a machine without a system libusb."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap


def _system_has_libusb() -> bool:
    # Probe in a fresh process: this one may already hold the wheel's copy, loaded by open3d.
    probe = _run("import ctypes; ctypes.CDLL('libusb-1.0.so.0')")
    return probe.returncode == 0


def _run(code: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    env["LD_LIBRARY_PATH"] = ""
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )


def test_open3d_imports_with_the_wheels_libusb() -> None:
    # Hide any system libusb from our probe, so the wheel's copy must be the one that loads.
    result = _run(
        """
        import selscan.o3d as m
        m._SYSTEM_LIBUSB = "libusb-1.0-hidden-for-test.so.0"
        path = m.preload_libusb()
        assert path is not None and "libusb_package" in path, path
        o3d = m.open3d()
        mesh = o3d.geometry.TriangleMesh.create_box()
        print(len(mesh.triangles))
        """
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "12"


def test_plain_import_fails_without_the_preload() -> None:
    # The reason the preload exists: on a machine without libusb, open3d alone cannot import.
    if _system_has_libusb():
        import pytest

        pytest.skip("this machine has a system libusb")
    result = _run("import open3d")
    assert result.returncode != 0
    assert "libusb-1.0" in result.stderr
