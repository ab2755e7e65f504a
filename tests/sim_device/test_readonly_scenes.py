"""Built-in scenes are cached read-only; converting and exporting them must still work.

Open3D's ``Vector3dVector``/``Vector3iVector`` refuse a buffer that is not writeable ("array is
not writeable"), so :meth:`Mesh.to_open3d` hands them a copy of read-only arrays only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from selscan.o3d import open3d
from sim_device.options import World
from sim_device.rangefinder import NoiseModel
from sim_device.scene import Mesh
from sim_device.scenes import SCENES, build_scene


@pytest.mark.parametrize("name", list(SCENES))
def test_a_cached_scene_converts_to_open3d(name: str) -> None:
    mesh = build_scene(name)
    assert not mesh.vertices.flags.writeable  # the premise: shared, read-only arrays
    legacy = mesh.to_open3d()
    np.testing.assert_array_equal(np.asarray(legacy.vertices), mesh.vertices)
    np.testing.assert_array_equal(np.asarray(legacy.triangles), mesh.triangles)
    assert build_scene(name) is mesh
    assert not mesh.vertices.flags.writeable
    assert not mesh.triangles.flags.writeable


def test_open3d_copies_a_writeable_mesh_rather_than_sharing_it() -> None:
    vertices = np.array([[0.0, 0, 1], [1, 0, 1], [0, 1, 1]])
    mesh = Mesh(vertices, np.array([[0, 1, 2]]))
    legacy = mesh.to_open3d()
    np.asarray(legacy.vertices)[0] = (9.0, 9.0, 9.0)
    assert mesh.vertices[0].tolist() == [0.0, 0.0, 1.0]


def test_exporting_a_built_in_scene_writes_its_mesh(tmp_path: Path) -> None:
    world = World.load(
        mesh=None,
        scene="figurine",
        place=None,
        size_m=None,
        distance_m=None,
        seed=0,
        noise=NoiseModel(0, 0),
    )
    assert not world.mesh.vertices.flags.writeable
    out = world.export(str(tmp_path / "figurine.ply"))
    back = open3d().io.read_triangle_mesh(str(out))
    np.testing.assert_allclose(np.asarray(back.vertices), world.mesh.vertices, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(back.triangles), world.mesh.triangles)
