"""Generated clouds: deterministic, in metres in front of the scanner, the promised shapes."""

from __future__ import annotations

import numpy as np
import pytest

from selscan.synthetic import SCENES, cushion, figurine, panel_with_handle, planted_patch


@pytest.mark.parametrize("name", sorted(SCENES))
def test_scenes_are_deterministic_sized_and_in_front(name: str) -> None:
    make = SCENES[name]
    a = make(2000, np.random.default_rng(4))
    b = make(2000, np.random.default_rng(4))
    c = make(2000, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.shape == (2000, 3)
    assert np.isfinite(a).all()
    assert 0.9 < a[:, 2].mean() < 1.5  # about 1.2 m along +Z
    assert np.abs(a[:, :2]).max() < 0.4


def test_panel_has_its_dimensions_and_handle() -> None:
    pts = panel_with_handle(20000, np.random.default_rng(0))
    assert pts[:, 0].max() - pts[:, 0].min() == pytest.approx(0.2, abs=0.005)
    assert pts[:, 1].max() - pts[:, 1].min() == pytest.approx(0.15, abs=0.015)
    # The handle rises about 35 mm (+ its 6 mm radius) towards the scanner from the panel.
    rise = pts[:, 2].max() - pts[:, 2].min()
    assert 0.035 < rise < 0.05
    handle = pts[pts[:, 2] < 1.2 - 0.012]
    assert 0.02 < handle.shape[0] / pts.shape[0] < 0.3
    assert np.abs(handle[:, 1]).max() < 0.008


def test_planted_patch_density_and_mask() -> None:
    pts, mask = planted_patch(3000, 10.0, np.random.default_rng(1))
    assert pts.shape[0] == mask.shape[0]
    patch_share = (0.06 / 0.3) ** 2
    # Background inside the patch plus the extra points: 10 x the background density.
    assert mask.sum() == pytest.approx(3000 * patch_share * 10.0, rel=0.1)
    inside = pts[mask]
    assert np.abs(inside[:, 0] - 0.05).max() <= 0.03 + 1e-3
    assert np.abs(inside[:, 1] - 0.03).max() <= 0.03 + 1e-3
    with pytest.raises(ValueError, match="density_factor"):
        planted_patch(100, 0.5, np.random.default_rng(0))
    with pytest.raises(ValueError, match="inside the plane"):
        planted_patch(100, 2.0, np.random.default_rng(0), patch_centre_m=(0.14, 0.0))


def test_closed_shapes_keep_the_side_facing_the_scanner() -> None:
    pts = figurine(5000, np.random.default_rng(2), noise_m=0.0)
    # The body's far half (z beyond its centre + a margin) is hidden.
    assert (pts[:, 2] > 1.2 + 0.02).mean() < 0.1
    flat = cushion(3000, np.random.default_rng(2), noise_m=0.0)
    assert flat[:, 2].max() <= 1.2 + 1e-9  # bulging towards the scanner only


def test_bad_counts_are_refused() -> None:
    with pytest.raises(ValueError, match="positive integer"):
        panel_with_handle(0, np.random.default_rng(0))
