"""From stored rasters to the clouds and maps a session selects on.

A source's cloud is its rasters turned into points with the device's beam offset; its map is
a GNG trained on the cloud's points with a return, normalised, with a generator seeded by
``(seed, level, roi)``, grown and then adapted without insertion as ``[gng]`` says
(``adapt_epochs``, ``adapt_plateau``; :func:`selscan.gng.train_converged_gng`). So a resumed
session, which reads the same rasters back bit for bit, trains the same map as an
uninterrupted one. :func:`train_scan_map` is the part without the seeding, which the benchmarks
call to train the session's map.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from controller.config import GNGConfig, SessionConfig
from selscan.gng import train_converged_gng
from selscan.normalize import fit_normalization
from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import MapModel

MIN_MODEL_POINTS = 20
"""Fewest returns a source needs for a map (fewer: the source selects no ROIs)."""


@dataclass(frozen=True)
class TrainedMap:
    """A map trained on one source, and the wall time its training took."""

    model: MapModel
    wall_seconds: float


def train_source_map(
    config: SessionConfig, level: int, roi_id: int, scan: ScanCloud
) -> TrainedMap | None:
    """Train the map that starts ``level``'s selection on one source (None: too few returns).

    ``roi_id`` is the source's (-1 for the coarse scan); with ``level`` and the config's seed
    it seeds the training.
    """
    rng = np.random.default_rng([config.seed, level, roi_id + 1])
    return train_scan_map(config.gng, scan, rng)


def train_scan_map(gng: GNGConfig, scan: ScanCloud, rng: np.random.Generator) -> TrainedMap | None:
    """Train a session's map on a scan's returns with ``rng`` (None: too few returns).

    The map's ``convergence`` records the quantisation errors before and after the adaptation
    and the epochs it ran (0 with ``adapt_epochs = 0``, the grown map as it is).
    """
    valid = np.flatnonzero(scan.valid).astype(np.int64)
    if valid.size < MIN_MODEL_POINTS:
        return None
    pts = scan.points[valid]
    norm = fit_normalization(pts)
    started = time.perf_counter()
    conv = train_converged_gng(
        norm.apply(pts),
        gng.params(int(valid.size), norm),
        rng,
        max_adapt_epochs=gng.adapt_epochs,
        plateau=gng.adapt_plateau,
    )
    return TrainedMap(MapModel(conv.neural_map, norm, valid), time.perf_counter() - started)


def convergence_fields(model: MapModel) -> dict[str, float | int]:
    """A map's convergence as event fields: QE before and after (metres), epochs, seconds.

    Empty for a map without a record.
    """
    record = model.neural_map.convergence
    if record is None:
        return {}
    to_m = model.normalization.scale_length
    return {
        "qe_grown_m": float(to_m(record.error_grown)),
        "qe_converged_m": float(to_m(record.error_converged)),
        "adapt_epochs": record.epochs,
        "adapt_seconds": record.seconds,
    }
