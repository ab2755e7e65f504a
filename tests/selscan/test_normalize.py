"""Normalisation: the paper's unit variance, isotropic by default, and its inverse."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from selscan.normalize import Normalization, fit_normalization

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
clouds = arrays(np.float64, st.tuples(st.integers(2, 40), st.just(3)), elements=finite)


def _spread(points: np.ndarray) -> bool:
    return bool(points.std(axis=0).max() > 1e-6)


@settings(max_examples=60, deadline=None)
@given(clouds)
def test_isotropic_gives_zero_mean_and_unit_average_variance(points: np.ndarray) -> None:
    if not _spread(points):
        return
    norm = fit_normalization(points)
    out = norm.apply(points)
    np.testing.assert_allclose(out.mean(axis=0), 0.0, atol=1e-9)
    assert out.var(axis=0).mean() == pytest.approx(1.0, rel=1e-9)
    assert norm.isotropic


@settings(max_examples=60, deadline=None)
@given(clouds, st.sampled_from(["isotropic", "per_axis"]))
def test_invert_undoes_apply(points: np.ndarray, mode: str) -> None:
    if not _spread(points):
        return
    norm = fit_normalization(points, mode=mode)  # type: ignore[arg-type]
    np.testing.assert_allclose(norm.invert(norm.apply(points)), points, atol=1e-9 * 1e3)


def test_isotropic_keeps_shape_per_axis_does_not() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3)) * np.array([50.0, 40.0, 10.0])
    iso = fit_normalization(pts).apply(pts)
    ratio = iso.std(axis=0) / pts.std(axis=0)
    np.testing.assert_allclose(ratio, ratio[0])
    per = fit_normalization(pts, mode="per_axis").apply(pts)
    np.testing.assert_allclose(per.std(axis=0), 1.0)


def test_scale_length_maps_normalised_lengths_to_cloud_units() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]])
    norm = fit_normalization(pts)
    a, b = norm.apply(pts[:2])
    assert norm.scale_length(np.linalg.norm(a - b)) == pytest.approx(2.0)
    assert norm.unscale_length(2.0) == pytest.approx(np.linalg.norm(a - b))
    with pytest.raises(ValueError, match="per-axis"):
        fit_normalization(pts, mode="per_axis").scale_length(1.0)


def test_per_axis_flat_axis_keeps_scale_one() -> None:
    pts = np.array([[0.0, 0.0, 1.0], [1.0, 2.0, 1.0], [3.0, 1.0, 1.0]])
    norm = fit_normalization(pts, mode="per_axis")
    assert norm.scale[2] == 1.0
    assert np.isfinite(norm.apply(pts)).all()


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (np.zeros((5, 2)), "shape"),
        (np.array([[0.0, 0.0, np.nan], [1.0, 1.0, 1.0]]), "NaN or inf"),
        (np.ones((1, 3)), "at least 2"),
        (np.ones((4, 3)), "coincide"),
    ],
)
def test_bad_clouds_are_refused(points: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        fit_normalization(points)


def test_unknown_mode_and_bad_scale() -> None:
    with pytest.raises(ValueError, match="unknown normalisation mode"):
        fit_normalization(np.eye(3), mode="sphere")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="positive scales"):
        Normalization(mean=np.zeros(3), scale=np.array([1.0, 0.0, 1.0]))
