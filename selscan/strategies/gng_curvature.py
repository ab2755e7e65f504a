"""``gng_curvature``: ``refine_edges`` plus a curvature cue of a converged GNG map, spread over
the coarse cells of each node's Voronoi region, isolated from the edge cues.

A map stopped by its size cap before one pass over the coarse cloud ends has its nodes still in
the chains growth left, and a node cue flagged on the node's own cell reaches 1 in 4 cells
(about 4 coarse cells per node). A session's map converges by default (``[gng] adapt_epochs``;
its record, ``neural_map.convergence``, says so), and this rule then reads it as it is. A map
that has not converged (``adapt_epochs = 0``, or a model stored before convergence) is replaced
by one of the same size that converges: grown again on the same normalised cloud, then adapted
without insertion until the quantisation error plateaus (:func:`selscan.gng.train_converged_gng`;
``adapt_epochs`` at most, ``plateau`` relative gain), unless ``converge`` is false. Each
node's **1-ring surface variation** (the PCA ``l0 / (l0 + l1 + l2)`` of the node and its map
neighbours, in metres) is then given to every coarse sample whose nearest node it is (its
Voronoi region). A cell is a curvature cell
when that variation exceeds ``min_variation`` and is **local**: over the 2-ring it grows by
less than ``max_growth`` (on a sphere or a cylinder it grows about 4 times, on a bump it does
not; see :mod:`selscan.strategies.curvature_cues`). As in ``refine_curvature``, a curvature
cell is kept only farther than ``isolation_cells`` from every edge cue.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from selscan.gng import train_converged_gng
from selscan.gng_params import GNGParams
from selscan.scan_cloud import ScanCloud
from selscan.strategies.base import MapModel, Selection, SelectionRequest
from selscan.strategies.cell_regions import grow
from selscan.strategies.range_image import range_image
from selscan.strategies.refine_edges import RefineEdgesStrategy

FloatArray = npt.NDArray[np.float64]


def ring_variation(nodes: FloatArray, edges: npt.NDArray[np.int64], rings: int) -> FloatArray:
    """Surface variation of every node's ``rings``-ring neighbourhood (node included).

    NaN where the neighbourhood has fewer than 4 nodes (no plane to depart from).
    """
    n = nodes.shape[0]
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    adj = csr_matrix(
        (np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), (n, n)
    )
    reach = csr_matrix((np.ones(n), (np.arange(n), np.arange(n))), (n, n))
    step = reach
    for _ in range(rings):
        step = step @ (adj + reach)
    step = (step > 0).astype(np.float64)
    count = np.asarray(step.sum(axis=1)).ravel()
    mean = (step @ nodes) / np.maximum(count, 1)[:, None]
    second = np.stack([step @ (nodes[:, i] * nodes[:, j]) for i in range(3) for j in range(3)], 1)
    cov = second.reshape(n, 3, 3) / np.maximum(count, 1)[:, None, None]
    cov -= mean[:, :, None] * mean[:, None, :]
    eig = np.linalg.eigvalsh(cov)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.clip(eig[:, 0], 0.0, None) / eig.sum(axis=1)
    out[count < 4] = np.nan
    return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True)
class GngCurvatureStrategy(RefineEdgesStrategy):
    """``refine_edges`` (its options) plus isolated curvature cells of a converged map.

    Extra options: ``min_variation`` (1-ring surface variation floor), ``max_growth`` (2-ring
    over 1-ring variation below which a bend is local; ``inf`` turns the test off),
    ``isolation_cells``, ``adapt_epochs`` and ``plateau`` (convergence of a map that has not
    converged), ``converge`` (false: use such a map as it is) and ``seed`` (of the regrown map's
    training order). A map whose record says it converged is used as it is.
    """

    min_variation: float = 0.0002
    max_growth: float = 2.0
    isolation_cells: int = 1
    adapt_epochs: int = 10
    plateau: float = 0.01
    converge: bool = True
    seed: int = 0
    name: str = "gng_curvature"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (0.0 <= self.min_variation < 1.0 / 3.0):
            raise ValueError(f"min_variation must lie in [0, 1/3), got {self.min_variation}")
        if not self.max_growth > 0 or self.isolation_cells < 0 or self.adapt_epochs < 0:
            raise ValueError("max_growth must be > 0, isolation_cells and adapt_epochs >= 0")

    def node_map(
        self, scan: ScanCloud, model: MapModel
    ) -> tuple[FloatArray, npt.NDArray[np.int64], dict[str, float]]:
        """Nodes (metres), edges and convergence figures of the map the cue reads."""
        nmap = model.neural_map
        info: dict[str, float] = {"nodes": float(nmap.size)}
        record = nmap.convergence
        if record is not None and record.converged:  # the session's map: converged already
            info |= {
                "error_grown": record.error_grown,
                "error_converged": record.error_converged,
                "adapt_epochs": float(record.epochs),
                "regrown": 0.0,
            }
        elif self.converge and nmap.size >= 3 and model.trained_on.size > nmap.size:
            pts = model.normalization.apply(scan.points[model.trained_on])
            params = GNGParams(lam=3, a_max=20, max_nodes=nmap.size, max_epochs=20)
            conv = train_converged_gng(
                pts,
                params,
                np.random.default_rng([self.seed, 3]),
                max_adapt_epochs=self.adapt_epochs,
                plateau=self.plateau,
            )
            nmap = conv.neural_map
            info |= {
                "error_grown": conv.error_grown,
                "error_converged": conv.error_converged,
                "adapt_epochs": float(conv.adapt_epochs),
                "regrown": 1.0,
            }
        nodes = model.normalization.invert(nmap.nodes)
        return nodes, np.asarray(nmap.edges, dtype=np.int64), info

    def select(self, scan: ScanCloud, model: MapModel, request: SelectionRequest) -> Selection:
        """Edge cells plus the isolated curvature cells of the map's Voronoi regions."""
        image = range_image(scan)
        cues = self.cue_cells(image, request.row_shots, request.probe_shots)
        flagged, info = cues.flagged, cues.info
        curved = np.zeros(image.shape, dtype=bool)
        map_info: dict[str, float] = {}
        if model.neural_map.size >= 4 and model.trained_on.size:
            nodes, edges, map_info = self.node_map(scan, model)
            near = ring_variation(nodes, edges, 1)
            with np.errstate(invalid="ignore"):
                node_flag = near > self.min_variation
                if not math.isinf(self.max_growth):
                    node_flag &= ring_variation(nodes, edges, 2) < self.max_growth * near
            owner = cKDTree(nodes).query(scan.points[model.trained_on])[1]
            hot = model.trained_on[node_flag[owner]]
            rows, cols = image.rows[hot], image.cols[hot]
            curved[rows, cols] = True
        isolated = curved & ~grow(flagged, self.isolation_cells)
        info["cues"]["curvature"] = int(isolated.sum())
        info["cues"]["curvature_near_edges"] = int((curved & ~isolated).sum())
        info["map"] = map_info
        banded = self.bandable(cues, request)
        return self.plan_cells(scan, image, flagged | isolated, request, info, banded=banded)
