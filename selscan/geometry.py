"""Scanner-frame geometry: the one beam-direction function every package uses.

Scanner frame: the origin is where the pan and tilt axes meet, +Z is the beam at pan = tilt = 0,
+Y is up and +X completes a right-handed frame (seen from behind the scanner it points left).
Positive pan turns the beam towards +X, positive tilt raises it towards +Y. Lengths are
metres, angles degrees. For pan ``p`` and tilt ``t`` the beam direction is

    d(p, t) = (cos t * sin p, sin t, cos t * cos p)

and a measured point is ``origin(p, t) + range * d(p, t)``. The beam origin may sit at a fixed
offset from the axes' crossing; the offset is given in the head frame (which turns with the
head) and is rotated by the same pan/tilt rotation that maps +Z onto ``d``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def beam_directions(pan_deg: npt.ArrayLike, tilt_deg: npt.ArrayLike) -> FloatArray:
    """Unit beam directions for pan/tilt angles.

    Parameters
    ----------
    pan_deg, tilt_deg : (n,) float
        Angles in degrees; they broadcast against each other.

    Returns
    -------
    (n, 3) float
        ``(cos t sin p, sin t, cos t cos p)`` per ray.
    """
    p = np.radians(np.asarray(pan_deg, dtype=np.float64))
    t = np.radians(np.asarray(tilt_deg, dtype=np.float64))
    p, t = np.broadcast_arrays(p, t)
    ct = np.cos(t)
    return np.stack([ct * np.sin(p), np.sin(t), ct * np.cos(p)], axis=-1)


def head_rotations(pan_deg: npt.ArrayLike, tilt_deg: npt.ArrayLike) -> FloatArray:
    """Rotation matrices (n, 3, 3) taking the head frame to the scanner frame.

    ``R @ (0, 0, 1)`` is the beam direction; ``R = Ry(pan) @ Rx(-tilt)``.
    """
    p = np.radians(np.atleast_1d(np.asarray(pan_deg, dtype=np.float64)))
    t = np.radians(np.atleast_1d(np.asarray(tilt_deg, dtype=np.float64)))
    p, t = np.broadcast_arrays(p, t)
    cp, sp, ct, st = np.cos(p), np.sin(p), np.cos(t), np.sin(t)
    zeros = np.zeros_like(p)
    # Columns: images of the head's x, y, z axes.
    x_axis = np.stack([cp, zeros, -sp], axis=-1)
    y_axis = np.stack([-sp * st, ct, -cp * st], axis=-1)
    z_axis = np.stack([ct * sp, st, ct * cp], axis=-1)
    return np.stack([x_axis, y_axis, z_axis], axis=-1)


def beam_origins(
    pan_deg: npt.ArrayLike, tilt_deg: npt.ArrayLike, offset_m: npt.ArrayLike = (0.0, 0.0, 0.0)
) -> FloatArray:
    """Beam origins (n, 3) for a head-frame offset of the beam from the axes' crossing."""
    offset = np.asarray(offset_m, dtype=np.float64).reshape(3)
    pan = np.atleast_1d(np.asarray(pan_deg, dtype=np.float64))
    if not offset.any():
        shape = np.broadcast_shapes(pan.shape, np.atleast_1d(np.asarray(tilt_deg)).shape)
        return np.zeros((*shape, 3))
    return head_rotations(pan_deg, tilt_deg) @ offset


def points_from_polar(
    pan_deg: npt.ArrayLike,
    tilt_deg: npt.ArrayLike,
    range_m: npt.ArrayLike,
    offset_m: npt.ArrayLike = (0.0, 0.0, 0.0),
) -> FloatArray:
    """Scanner-frame points (n, 3) in metres; a NaN range ("no return") gives a NaN row."""
    ranges = np.asarray(range_m, dtype=np.float64)
    directions = beam_directions(pan_deg, tilt_deg)
    return beam_origins(pan_deg, tilt_deg, offset_m) + ranges[..., None] * directions


def polar_from_points(points: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Inverse of :func:`points_from_polar` for a zero offset.

    Parameters
    ----------
    points : (n, 3) float
        Scanner-frame points in metres.

    Returns
    -------
    pan_deg, tilt_deg, range_m : (n,) float
        Pan in (-180, 180], tilt in [-90, 90].
    """
    xyz = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    range_m = np.sqrt(x * x + y * y + z * z)
    pan_deg = np.degrees(np.arctan2(x, z))
    tilt_deg = np.degrees(np.arctan2(y, np.hypot(x, z)))
    return pan_deg, tilt_deg, range_m
