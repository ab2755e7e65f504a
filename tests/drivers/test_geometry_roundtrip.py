"""Round trips of selscan.geometry, the one beam-direction function every package uses."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from drivers import protocol as p
from drivers.raster_rows import AxisUnits, RowAssembler
from selscan.geometry import (
    beam_directions,
    beam_origins,
    head_rotations,
    points_from_polar,
    polar_from_points,
)

D46_ARCSEC_PER_POS = 185.1428  # the factory head's PR (docs/protocol.md section 2)

pans = st.floats(-179.0, 179.0)
tilts = st.floats(-89.0, 89.0)
ranges = st.floats(0.01, 1000.0)
offsets = st.tuples(*[st.floats(-0.5, 0.5)] * 3)


def test_axes_follow_the_documented_frame() -> None:
    np.testing.assert_allclose(beam_directions(0.0, 0.0), [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(beam_directions(90.0, 0.0), [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(beam_directions(0.0, 90.0), [0.0, 1.0, 0.0], atol=1e-15)


@given(pans, tilts, ranges)
def test_polar_to_points_and_back(pan: float, tilt: float, range_m: float) -> None:
    point = points_from_polar([pan], [tilt], [range_m])
    back_pan, back_tilt, back_range = polar_from_points(point)
    assert abs(back_range[0] - range_m) <= 1e-9 * range_m
    assert abs(back_tilt[0] - tilt) < 1e-7
    assert abs(back_pan[0] - pan) < 1e-7


@given(pans, tilts)
def test_directions_are_unit_and_rotations_orthonormal(pan: float, tilt: float) -> None:
    direction = beam_directions([pan], [tilt])[0]
    assert abs(np.linalg.norm(direction) - 1.0) < 1e-12
    rotation = head_rotations(pan, tilt)[0]
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(rotation) - 1.0) < 1e-12
    np.testing.assert_allclose(rotation @ [0.0, 0.0, 1.0], direction, atol=1e-12)


@given(pans, tilts, ranges, offsets)
def test_offset_origin_moves_the_point_by_the_rotated_offset(
    pan: float, tilt: float, range_m: float, offset: tuple[float, float, float]
) -> None:
    with_offset = points_from_polar([pan], [tilt], [range_m], offset)[0]
    without = points_from_polar([pan], [tilt], [range_m])[0]
    origin = beam_origins([pan], [tilt], offset)[0]
    np.testing.assert_allclose(with_offset - without, origin, atol=1e-9)
    assert abs(np.linalg.norm(origin) - np.linalg.norm(offset)) < 1e-12


def test_no_return_stays_nan() -> None:
    point = points_from_polar([1.0, 2.0], [0.0, 0.0], [np.nan, 2.0])
    assert np.isnan(point[0]).all()
    assert np.isfinite(point[1]).all()


@given(st.integers(-3090, 3090))
def test_device_positions_round_trip_through_degrees(pos: int) -> None:
    res = D46_ARCSEC_PER_POS
    assert p.positions_from_degrees(float(p.degrees_from_positions(pos, res)), res) == pos


resolutions = st.floats(1.0, 3600.0)


@given(st.lists(st.integers(-100_000, 100_000), min_size=1, max_size=20), resolutions)
def test_every_driver_path_converts_positions_with_the_codecs_function(
    positions: list[int], res: float
) -> None:
    # Rows (serial driver), the composite's rasters and the emulator's rays all go through
    # degrees_from_positions; a second formula would differ in the last bit for some res.
    axis = AxisUnits(min(positions), max(positions), res)
    want = p.degrees_from_positions(positions, res)
    assert np.array_equal(axis.degrees(positions), want)
    assert [axis.degree(q) for q in positions] == list(want)
    info = axis.info()
    assert (info.min_deg, info.max_deg) == (
        axis.degree(min(positions)),
        axis.degree(max(positions)),
    )
    command = p.RasterCommand(0, 2 * 7, 7, positions[0], positions[0], 1, p.RasterMode(0), 0)
    frame = p.sample_frame(0, 1, 0, 0, positions[0], 0, 7, [10, 20, 30], [1, 2, 3], [1, 1, 1])
    block = RowAssembler(command, 1, 0, AxisUnits(-99, 99, res), axis).add(frame)
    assert block is not None
    assert np.array_equal(block.pan_deg, p.degrees_from_positions([0, 7, 14], res))
    assert np.array_equal(block.tilt_deg, p.degrees_from_positions([positions[0]] * 3, res))
