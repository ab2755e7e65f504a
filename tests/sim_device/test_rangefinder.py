"""The rangefinder model: exact noise-free ranges, noise statistics, reproducibility, flags."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.interface import SampleFlags
from selscan.geometry import beam_directions, points_from_polar
from selscan.o3d import open3d
from sim_device.rangefinder import (
    NoiseModel,
    Rangefinder,
    RangefinderConfig,
    StrengthModel,
    standard_normals,
)
from sim_device.scene import Mesh, MeshScene

PAN_RES = 92.5714  # arc-seconds per position (PTU-D46-like)
TILT_RES = 46.2857


def _box_scene(size: float = 1.0, z_front: float = 1.0) -> MeshScene:
    o3d = open3d()
    box = o3d.geometry.TriangleMesh.create_box(size, size, size)
    box.translate((-size / 2, -size / 2, z_front))
    return MeshScene.from_mesh(Mesh.from_open3d(box, name="box"))


@pytest.fixture(scope="module")
def box() -> MeshScene:
    return _box_scene()


def _grid(n: int = 41, step: int = 200) -> tuple[np.ndarray, np.ndarray]:
    pan, tilt = np.meshgrid(
        np.arange(-n // 2, n // 2 + 1) * step, np.arange(-n // 2, n // 2 + 1) * step
    )
    return pan.ravel(), tilt.ravel()


def _noise_free(**kwargs: object) -> RangefinderConfig:
    return RangefinderConfig(noise=NoiseModel(0, 0), **kwargs)  # type: ignore[arg-type]


def test_noise_free_points_lie_on_the_front_face(box: MeshScene) -> None:
    pan, tilt = _grid()
    shots = Rangefinder(box, _noise_free()).measure(pan, tilt, PAN_RES, TILT_RES)
    valid = (shots.flags & SampleFlags.VALID) != 0
    assert valid.sum() > 100
    assert (~valid).sum() > 100
    points = points_from_polar(pan * PAN_RES / 3600, tilt * TILT_RES / 3600, shots.range_m)
    np.testing.assert_allclose(points[valid, 2], 1.0, atol=1e-6)
    assert (np.abs(points[valid, :2]) <= 0.5 + 1e-6).all()
    assert np.isnan(shots.range_m[~valid]).all()
    assert (shots.flags[~valid] == SampleFlags.NO_RETURN).all()
    assert (shots.strength[~valid] == 0).all()


@settings(max_examples=50, deadline=None)
@given(
    st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)),
    st.integers(-1500, 1500),
    st.integers(-2500, 2500),
)
def test_offset_beam_origin_rotates_with_the_head(
    offset: tuple[float, float, float], pan: int, tilt: int
) -> None:
    scene = _box_scene(size=2.0, z_front=1.0)
    rf = Rangefinder(scene, _noise_free(offset_m=offset))
    shots = rf.measure([pan], [tilt], PAN_RES, TILT_RES)
    point = points_from_polar(pan * PAN_RES / 3600, tilt * TILT_RES / 3600, shots.range_m, offset)
    # Within +-1500 pan positions (39 deg) and +-2500 tilt positions (32 deg) the beam hits
    # the front face z = 1 (or, with the offset, barely a side face x = +-1 / y = +-1).
    on_face = min(abs(point[0, 2] - 1.0), abs(abs(point[0, 0]) - 1.0), abs(abs(point[0, 1]) - 1.0))
    assert on_face < 1e-6


def test_noise_statistics_match_sigma(box: MeshScene) -> None:
    noise = NoiseModel(mm=0.5, ppm=100.0)
    rf = Rangefinder(box, RangefinderConfig(noise=noise, seed=7))
    exact = Rangefinder(box, _noise_free())
    pan, tilt = _grid(n=101, step=30)
    truth = exact.measure(pan, tilt, PAN_RES, TILT_RES).range_m
    measured = rf.measure(pan, tilt, PAN_RES, TILT_RES).range_m
    valid = np.isfinite(truth)
    assert valid.sum() > 5000
    z = (measured[valid] - truth[valid]) / noise.sigma_m(truth[valid])
    n = z.size
    assert abs(z.mean()) < 4 / np.sqrt(n)
    assert abs(z.std() - 1.0) < 0.05
    # Tails of a Gaussian, not a uniform: about 4.55 % beyond 2 sigma.
    assert 0.035 < np.mean(np.abs(z) > 2) < 0.056


def test_repeated_shots_at_one_pose_spread_with_range_dependent_sigma() -> None:
    for distance in (1.0, 10.0):
        scene = _box_scene(size=4.0, z_front=distance)
        noise = NoiseModel(mm=0.5, ppm=100.0)
        rf = Rangefinder(scene, RangefinderConfig(noise=noise, seed=3))
        shots = rf.measure(np.zeros(20000, dtype=int), 0, PAN_RES, TILT_RES, shot=np.arange(20000))
        sigma = 0.5e-3 + 100e-6 * distance
        assert shots.range_m.std() == pytest.approx(sigma, rel=0.03)
        assert shots.range_m.mean() == pytest.approx(distance, abs=4 * sigma / np.sqrt(20000))


def test_same_seed_and_pose_give_the_same_range_in_any_order(box: MeshScene) -> None:
    rf = Rangefinder(box, RangefinderConfig(seed=11))
    pan, tilt = _grid(n=31, step=100)
    first = rf.measure(pan, tilt, PAN_RES, TILT_RES).range_m
    order = np.random.default_rng(0).permutation(pan.size)
    shuffled = rf.measure(pan[order], tilt[order], PAN_RES, TILT_RES).range_m
    np.testing.assert_array_equal(shuffled, first[order])
    # One pose at a time, after other shots, in a fresh object: still the same numbers.
    again = Rangefinder(box, RangefinderConfig(seed=11))
    again.measure(pan[::-1], tilt[::-1], PAN_RES, TILT_RES)
    singles = np.array(
        [
            again.measure([p], [t], PAN_RES, TILT_RES).range_m[0]
            for p, t in zip(pan[:50], tilt[:50], strict=False)
        ]
    )
    np.testing.assert_array_equal(singles, first[:50])
    other_seed = Rangefinder(box, RangefinderConfig(seed=12)).measure(pan, tilt, PAN_RES, TILT_RES)
    valid = np.isfinite(first)
    assert (other_seed.range_m[valid] != first[valid]).mean() > 0.99


@settings(max_examples=200, deadline=None)
@given(
    st.integers(0, 2**64 - 1),
    st.integers(-(2**40), 2**40),
    st.integers(-(2**40), 2**40),
    st.integers(0, 1000),
)
def test_standard_normals_are_pure_functions_of_their_key(
    seed: int, pan: int, tilt: int, shot: int
) -> None:
    batch = standard_normals(
        seed, np.array([pan, pan + 1, pan]), np.array([tilt, tilt, tilt + 1]), shot
    )
    alone = standard_normals(seed, [pan], [tilt], shot)
    assert np.isfinite(batch).all()
    assert batch[0] == alone[0]
    assert len({batch[0], batch[1], batch[2]}) == 3


def test_max_and_min_range_give_no_return() -> None:
    scene = _box_scene(size=1.0, z_front=5.0)
    near = Rangefinder(scene, _noise_free(max_range_m=4.0)).measure([0], [0], PAN_RES, TILT_RES)
    assert np.isnan(near.range_m[0])
    assert near.flags[0] == SampleFlags.NO_RETURN
    far = Rangefinder(scene, _noise_free(max_range_m=6.0)).measure([0], [0], PAN_RES, TILT_RES)
    assert far.range_m[0] == pytest.approx(5.0, abs=1e-5)
    inside = Rangefinder(_box_scene(size=0.2, z_front=0.01), _noise_free(min_range_m=0.05))
    assert inside.measure([0], [0], PAN_RES, TILT_RES).flags[0] == SampleFlags.NO_RETURN


def test_strength_follows_incidence_and_range() -> None:
    model = StrengthModel()
    scene = _box_scene(size=40.0, z_front=1.0)
    rf = Rangefinder(scene, _noise_free(strength=model))
    pan = np.array([0, 1000, 2000, 3000])
    shots = rf.measure(pan, 0, PAN_RES, TILT_RES)
    direction = beam_directions(pan * PAN_RES / 3600, 0)
    expected = model.strength_at_1m * direction[:, 2] / shots.range_m**2
    np.testing.assert_allclose(shots.strength, np.rint(expected), atol=1)
    assert (np.diff(shots.strength.astype(int)) < 0).all()


def test_saturated_and_weak_flags() -> None:
    close = Rangefinder(_box_scene(size=1.0, z_front=0.3), _noise_free())
    shot = close.measure([0], [0], PAN_RES, TILT_RES)
    assert shot.strength[0] == 65535
    assert shot.flags[0] == SampleFlags.VALID | SampleFlags.SATURATED
    # Grazing incidence on a wide floor plane: weak but still a range.
    plane = Mesh(
        np.array(
            [[-50.0, -0.5, -1.0], [50.0, -0.5, -1.0], [50.0, -0.5, 50.0], [-50.0, -0.5, 50.0]]
        ),
        np.array([[0, 1, 2], [0, 2, 3]]),
        name="floor",
    )
    floor = Rangefinder(MeshScene.from_mesh(plane), _noise_free())
    tilt = np.array([-int(30 * 3600 / TILT_RES), -int(10 * 3600 / TILT_RES)])
    shots = floor.measure(0, tilt, PAN_RES, TILT_RES)
    assert shots.flags[0] == SampleFlags.VALID
    assert shots.flags[1] == SampleFlags.VALID | SampleFlags.WEAK
    assert np.isfinite(shots.range_m).all()
    # Further out, at 2 degrees, the signal is lost altogether.
    lost = floor.measure([0], [-int(2 * 3600 / TILT_RES)], PAN_RES, TILT_RES)
    assert lost.flags[0] == SampleFlags.NO_RETURN


@pytest.mark.parametrize(
    ("text", "expected"),
    [("0", NoiseModel(0, 0)), ("0.5", NoiseModel(0.5, 0)), ("0.5,100", NoiseModel(0.5, 100))],
)
def test_noise_option_parses(text: str, expected: NoiseModel) -> None:
    assert NoiseModel.parse(text) == expected


@pytest.mark.parametrize("text", ["", "a", "1,2,3", "-1", "0.5,-3", "nan"])
def test_bad_noise_option_is_rejected(text: str) -> None:
    with pytest.raises(ValueError, match="noise"):
        NoiseModel.parse(text)


def test_config_rejects_inverted_range_limits() -> None:
    with pytest.raises(ValueError, match="min_range_m < max_range_m"):
        RangefinderConfig(min_range_m=5.0, max_range_m=1.0)


def _splitmix64_reference(x: int) -> int:
    """splitmix64 as published (Steele, Lea, Flood 2014), in plain Python integers."""
    mask = (1 << 64) - 1
    z = (x + 0x9E3779B97F4A7C15) & mask
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
    return z ^ (z >> 31)


@settings(max_examples=100, deadline=None)
@given(
    st.integers(0, 2**64 - 1),
    st.integers(-(2**31), 2**31),
    st.integers(-(2**31), 2**31),
    st.integers(0, 2**20),
)
def test_noise_stream_matches_a_plain_python_reference(
    seed: int, pan: int, tilt: int, shot: int
) -> None:
    # The documented stream, re-derived independently: a recorded session stays reproducible.
    mask = (1 << 64) - 1
    key = _splitmix64_reference(seed)
    for part in (pan, tilt, shot):
        key = _splitmix64_reference(key ^ (part & mask))
    u1 = ((_splitmix64_reference(key ^ 1) >> 11) + 0.5) / 2**53
    u2 = ((_splitmix64_reference(key ^ 2) >> 11) + 0.5) / 2**53
    expected = np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)
    assert standard_normals(seed, [pan], [tilt], [shot])[0] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("pan", "tilt", "message"),
    [([0.5], [0], "pan_pos must be whole"), ([0], [np.nan], "tilt_pos must be whole")],
)
def test_fractional_positions_are_rejected(
    box: MeshScene, pan: list[float], tilt: list[float], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        Rangefinder(box).measure(pan, tilt, PAN_RES, TILT_RES)


def test_whole_float_positions_and_bad_resolutions(box: MeshScene) -> None:
    rf = Rangefinder(box, _noise_free())
    as_float = rf.measure([10.0, -20.0], [0.0, 5.0], PAN_RES, TILT_RES)
    as_int = rf.measure([10, -20], [0, 5], PAN_RES, TILT_RES)
    np.testing.assert_array_equal(as_float.range_m, as_int.range_m)
    with pytest.raises(ValueError, match="resolutions must be positive"):
        rf.measure([0], [0], 0.0, TILT_RES)
