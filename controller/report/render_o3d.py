"""Draw a figure with Open3D's offscreen renderer (Filament), when the machine can.

Offscreen rendering needs a GPU, EGL or a software OpenGL/Vulkan the Open3D wheel can load; on
a headless machine without them, creating the renderer raises or may even crash the process,
and Open3D prints warnings from C++ straight to the terminal. So :func:`probe_open3d` first
renders a tiny scene in a child process, quietly and with a timeout, and only when that works
are the report's figures rendered in this process. The camera sits at the scanner's origin and
looks at the figure's centre with +Y up, so the view is the scanner's own.
"""

from __future__ import annotations

import functools
import subprocess
import sys
from typing import Any

import numpy as np

from controller.report.render_mpl import HEIGHT_PX, WIDTH_PX, decorate, new_figure, png_bytes
from controller.report.scene import FigureSpec, LineLayer, PointLayer, marker_spacing

PROBE_TIMEOUT_S = 60.0
_PROBE = """
import numpy as np
from selscan.o3d import open3d
o3d = open3d()
o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
r = o3d.visualization.rendering.OffscreenRenderer(64, 48)
pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.random.default_rng(0).random((50, 3))))
m = o3d.visualization.rendering.MaterialRecord()
m.shader = "defaultUnlit"
r.scene.add_geometry("p", pc, m)
r.setup_camera(60.0, [0.5, 0.5, 0.5], [0.5, 0.5, -2.0], [0.0, 1.0, 0.0])
img = np.asarray(r.render_to_image())
assert img.shape[:2] == (48, 64) and img.std() > 0, "blank image"
print("ok")
"""


@functools.cache
def probe_open3d() -> tuple[bool, str]:
    """Whether Open3D's offscreen renderer works here, and if not, why (one line)."""
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE],
            capture_output=True,
            text=True,
            timeout=PROBE_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as err:
        return False, f"the Open3D probe did not finish: {err}"
    if proc.returncode == 0 and proc.stdout.strip().endswith("ok"):
        return True, "Open3D offscreen renderer"
    lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
    reason = lines[-1] if lines else f"exit status {proc.returncode}"
    return False, reason


def _geometry(o3d: Any, layer: PointLayer | LineLayer) -> Any:
    if isinstance(layer, PointLayer):
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(layer.points))
        pc.colors = o3d.utility.Vector3dVector(layer.colors)
        return pc
    n = layer.segments.shape[0]
    ls = o3d.geometry.LineSet(
        o3d.utility.Vector3dVector(layer.segments.reshape(-1, 3)),
        o3d.utility.Vector2iVector(np.arange(2 * n).reshape(-1, 2)),
    )
    ls.colors = o3d.utility.Vector3dVector(layer.colors)
    return ls


def render_image(spec: FigureSpec, width: int, height: int) -> np.ndarray:
    """(height, width, 3) uint8 image of the figure's layers seen from the scanner origin."""
    from selscan.o3d import open3d

    o3d = open3d()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)  # no headless warnings
    rendering = o3d.visualization.rendering
    renderer = rendering.OffscreenRenderer(width, height)
    renderer.scene.set_background([1.0, 1.0, 1.0, 1.0])
    pts = spec.all_points()
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    distance = float(np.linalg.norm(centre)) or 1.0
    half = float(max(hi[0] - lo[0], (hi[1] - lo[1]) * width / height)) / 2 * 1.08
    fov = float(np.degrees(2 * np.arctan2(half * height / width, distance)))
    px_per_m = height / (2 * distance * np.tan(np.radians(fov) / 2))
    for i, layer in enumerate(spec.layers):
        material = rendering.MaterialRecord()
        material.shader = "defaultUnlit"
        if isinstance(layer, PointLayer):
            if not layer.points.size:
                continue
            size = marker_spacing(layer.points) * px_per_m * layer.scale
            material.point_size = float(np.clip(size, max(1.5, layer.min_px), 14.0))
        else:
            if not layer.segments.size:
                continue
            material.shader = "unlitLine"
            material.line_width = float(layer.width_px)
        renderer.scene.add_geometry(f"layer{i}", _geometry(o3d, layer), material)
    renderer.setup_camera(fov, centre, [0.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    return np.asarray(renderer.render_to_image())[:, :, :3]


def render_open3d(spec: FigureSpec) -> bytes:
    """The figure rendered by Open3D, framed with its title and legend by matplotlib."""
    fig = new_figure()
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.9))
    w = int(WIDTH_PX * 0.96)
    h = int(HEIGHT_PX * 0.9)
    ax.imshow(render_image(spec, w, h), interpolation="nearest")
    ax.set_axis_off()
    decorate(fig, ax, spec)
    return png_bytes(fig)
