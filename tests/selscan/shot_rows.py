"""Coarse rows shot at the fine pan step, laid out from a grid of ranges, and an empty map:
what the tests of the rules that read ``SelectionRequest.row_shots`` build their scans from."""

from __future__ import annotations

import numpy as np

from selscan.geometry import points_from_polar
from selscan.neural_map import NeuralMap
from selscan.normalize import Normalization
from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import MapModel

FINE = 0.1
RATIO = 5
COARSE = RATIO * FINE


def rows_of(range_m: np.ndarray, pan0: float = 0.0) -> ScanCloud:
    """Rows (tilt ``COARSE`` apart) shot every ``FINE`` deg from ``pan0``, serpentine:
    ``range_m[row, col]`` is the return (NaN: none)."""
    h, w = range_m.shape
    pans, tilts, ranges = [], [], []
    for r in range(h):
        cols = np.arange(w) if r % 2 == 0 else np.arange(w)[::-1]
        pans.append(pan0 + cols * FINE)
        tilts.append(np.full(w, r * COARSE))
        ranges.append(range_m[r, cols])
    pan, tilt, rng_m = np.concatenate(pans), np.concatenate(tilts), np.concatenate(ranges)
    return ScanCloud(FINE, pan, tilt, rng_m, points_from_polar(pan, tilt, rng_m), COARSE)


def no_map() -> MapModel:
    """A map with no node, for rules that read none."""
    nm = NeuralMap(np.zeros((0, 3)), np.zeros((0, 2), np.int64), np.zeros(0, np.int64),
                   np.zeros(0), 0, 0.0, 0.0, "none")  # fmt: skip
    return MapModel(nm, Normalization(np.zeros(3), np.ones(3)), np.zeros(0, np.int64))
