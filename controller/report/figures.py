"""The report's figures, after the paper's Figs. 2-5, as renderer-neutral layers.

1. the coarse cloud (coloured by range);
2. the GNG map: nodes and edges over the cloud;
3. the high-density areas: the map after dropping the edges longer than the mean (the paper's
   rule, section III.B), coloured by connected component;
4. the regions of interest: the fine-scanned points of each level-1 ROI over the coarse cloud;
5. the merged multi-resolution model coloured by level.

A figure whose stage has not run yet is left out and named in :func:`missing_figures`.
"""

from __future__ import annotations

import numpy as np

from controller.coarse_passes import rows_between_words
from controller.report.data import SessionView
from controller.report.scene import RGB, ColorBar, FigureSpec, FloatArray, LineLayer, PointLayer

GREY: RGB = (0.72, 0.72, 0.72)
DARK: RGB = (0.25, 0.25, 0.3)
NODE: RGB = (0.84, 0.15, 0.16)
LEVEL_COLOURS: tuple[RGB, ...] = (
    (0.55, 0.63, 0.80),
    (1.0, 0.50, 0.05),
    (0.84, 0.15, 0.16),
    (0.58, 0.40, 0.74),
    (0.17, 0.63, 0.17),
)
MAX_LEGEND = 12


def palette(n: int) -> FloatArray:
    """(n, 3) distinct colours (tab10 then tab20b), cycling when there are more."""
    from matplotlib import colormaps

    base = np.concatenate(
        [colormaps["tab10"](np.arange(10))[:, :3], colormaps["tab20b"](np.arange(20))[:, :3]]
    )
    base = base[[i for i in range(base.shape[0]) if i != 7]]  # tab10 grey reads as "nothing"
    return np.asarray(base[np.arange(n) % base.shape[0]], dtype=np.float64)


def _solid(n: int, rgb: RGB) -> FloatArray:
    return np.tile(np.asarray(rgb, dtype=np.float64), (n, 1))


def _segments(nodes: FloatArray, edges: np.ndarray) -> FloatArray:
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    return np.stack([nodes[e[:, 0]], nodes[e[:, 1]]], axis=1)


def _coarse_steps(view: SessionView) -> str:
    """How the coarse raster was shot: its step, or its rows' spacing and shot spacing."""
    w = view.coarse_window
    if w is None:
        step = view.manifest.get("config", {}).get("coarse", {}).get("step_deg")
        return f", {step:g} deg step" if isinstance(step, int | float) else ""
    rows = w.tilt_step_deg / view.coarse_passes
    probes = (
        f", and {view.coarse_probes} probe column(s) through the gaps of its rows"
        if view.coarse_probes
        else ""
    )
    where = rows_between_words(view.coarse_rows_between)
    passes = (
        f", in two passes (every other row, then the rows between {where}{probes})"
        if view.coarse_passes == 2
        else ""
    )
    if abs(w.pan_step_deg - rows) < 1e-9:
        return f", {w.pan_step_deg:.4g} deg step{passes}"
    return f", rows {rows:.4g} deg apart, shot every {w.pan_step_deg:.4g} deg{passes}"


def coarse_figure(view: SessionView) -> FigureSpec:
    """The coarse cloud, coloured by range from the scanner (Fig. 2a, 4a)."""
    from matplotlib import colormaps

    rng = np.linalg.norm(view.coarse, axis=1)
    lo, hi = float(rng.min()), float(rng.max())
    colours = colormaps["viridis_r"]((rng - lo) / max(hi - lo, 1e-12))[:, :3]
    return FigureSpec(
        "coarse",
        "Coarse scan",
        f"{view.coarse.shape[0]} points with a return out of {view.coarse_rays} rays"
        + _coarse_steps(view)
        + ", coloured by range.",
        (PointLayer(view.coarse, np.asarray(colours, dtype=np.float64)),),
        colorbar=ColorBar("viridis_r", lo, hi, "range (m)"),
    )


def map_figure(view: SessionView) -> FigureSpec | None:
    """The GNG map's nodes and edges over the faint cloud (Fig. 2c, 4b)."""
    if view.map is None:
        return None
    m = view.map
    seg = _segments(m.nodes_m, m.edges)
    nm = m.neural_map
    return FigureSpec(
        "gng_map",
        "GNG map",
        f"{m.nodes_m.shape[0]} nodes and {m.edges.shape[0]} edges, trained on "
        f"{view.coarse.shape[0]} points ({nm.signals} signals, {nm.train_seconds * 1e3:.1f} ms, "
        f"stopped by {nm.stop_reason}); {m.convergence_text()}.",
        (
            PointLayer(view.coarse, _solid(view.coarse.shape[0], GREY), scale=0.6),
            LineLayer(seg, _solid(seg.shape[0], DARK), width_px=0.8),
            PointLayer(m.nodes_m, _solid(m.nodes_m.shape[0], NODE), scale=0.5, min_px=3.5),
        ),
        legend=(("coarse points", GREY), ("map edges", DARK), ("map nodes", NODE)),
    )


def density_figure(view: SessionView) -> FigureSpec | None:
    """The map after dropping long edges: the high-density areas (Fig. 2e, 4c)."""
    if view.map is None:
        return None
    m = view.map
    det = m.detection
    labels = det.node_labels(m.nodes_m.shape[0])
    colours = palette(max(len(det.regions), 1))
    kept = np.asarray(det.kept_edges, dtype=np.int64).reshape(-1, 2)
    seg = _segments(m.nodes_m, kept)
    edge_label = labels[kept[:, 0]] if kept.size else np.zeros(0, dtype=np.int64)
    edge_rgb = np.where(
        (edge_label >= 0)[:, None], colours[np.maximum(edge_label, 0)], np.asarray(GREY)
    )
    in_region = labels >= 0
    layers: list[PointLayer | LineLayer] = [
        PointLayer(view.coarse, _solid(view.coarse.shape[0], (0.88, 0.88, 0.88)), scale=0.6),
        LineLayer(seg, edge_rgb, width_px=1.4),
        PointLayer(m.nodes_m[in_region], colours[labels[in_region]], scale=0.6, min_px=3.5),
    ]
    legend = _capped(
        [(f"area {r.id}: {r.node_ids.size} nodes", _rgb(colours[r.id])) for r in det.regions]
    )
    threshold_mm = det.threshold * _scale_m(view) * 1000.0
    strategy = view.manifest.get("config", {}).get("roi", {}).get("strategy", "paper")
    chosen = "" if strategy == "paper" else f" This session chose its ROIs by {strategy!r}."
    return FigureSpec(
        "high_density",
        "High-density areas of the map",
        f"The paper's rule: edges longer than {threshold_mm:.1f} mm (the mean edge length x "
        f"factor) dropped; {kept.shape[0]} of {m.edges.shape[0]} edges stay, "
        f"{len(det.regions)} connected areas of at least 3 nodes ({int(in_region.sum())} "
        f"nodes), {det.small_regions} smaller ones left out.{chosen}",
        tuple(layers),
        legend=legend,
    )


def _scale_m(view: SessionView) -> float:
    """Metres per map unit (the normalisation is isotropic for the paper's rule)."""
    if view.map is None or view.map.edges.size == 0:
        return 1.0
    nodes_n = view.map.neural_map.nodes
    e = view.map.edges
    a = np.linalg.norm(nodes_n[e[:, 0]] - nodes_n[e[:, 1]], axis=1)
    b = np.linalg.norm(view.map.nodes_m[e[:, 0]] - view.map.nodes_m[e[:, 1]], axis=1)
    ok = a > 0
    return float(np.median(b[ok] / a[ok])) if ok.any() else 1.0


def _capped(entries: list[tuple[str, RGB]]) -> tuple[tuple[str, RGB], ...]:
    """At most MAX_LEGEND entries, the last one saying how many were left out."""
    if len(entries) <= MAX_LEGEND:
        return tuple(entries)
    rest = len(entries) - MAX_LEGEND + 1
    return (*entries[: MAX_LEGEND - 1], (f"... and {rest} more", (1.0, 1.0, 1.0)))


def _rgb(c: FloatArray) -> RGB:
    return (float(c[0]), float(c[1]), float(c[2]))


def roi_figure(view: SessionView) -> FigureSpec | None:
    """The level-1 regions of interest, as their fine points over the coarse cloud (Fig. 4d)."""
    plan = view.plans.get(1)
    if plan is None:
        return None
    rois = [r.roi_id for r in plan.rois]
    fine = {f.roi_id: f for f in view.fine if f.level == 1}
    colours = palette(max(len(rois), 1))
    layers: list[PointLayer | LineLayer] = [
        PointLayer(view.coarse, _solid(view.coarse.shape[0], GREY), scale=0.8)
    ]
    legend: list[tuple[str, RGB]] = [("coarse points", GREY)]
    scanned = 0
    for i, rid in enumerate(rois):
        cloud = fine.get(rid)
        if cloud is None:
            continue
        scanned += 1
        layers.append(PointLayer(cloud.points, _solid(cloud.points.shape[0], _rgb(colours[i]))))
        legend.append((f"ROI {rid}: {cloud.points.shape[0]} points", _rgb(colours[i])))
    windows = sum(len(r.windows) for r in plan.rois)
    strategy = view.manifest.get("config", {}).get("roi", {}).get("strategy", "?")
    return FigureSpec(
        "rois",
        "Regions of interest (level 1)",
        f"{len(rois)} ROIs chosen by the {strategy!r} rule, planned as {windows} windows at "
        f"{plan.step_deg} deg; {scanned} scanned so far, each coloured by its "
        "fine points.",
        tuple(layers),
        legend=_capped(legend),
    )


def merged_figure(view: SessionView) -> FigureSpec | None:
    """The merged multi-resolution model coloured by level, finer levels drawn on top (Fig. 5)."""
    if view.merged is None or view.merged_level is None:
        return None
    layers: list[PointLayer | LineLayer] = []
    legend: list[tuple[str, RGB]] = []
    for level in np.unique(view.merged_level):
        pts = view.merged[view.merged_level == level]
        rgb = LEVEL_COLOURS[int(level) % len(LEVEL_COLOURS)]
        layers.append(PointLayer(pts, _solid(pts.shape[0], rgb)))
        name = "coarse" if level == 0 else f"level {int(level)}"
        legend.append((f"{name}: {pts.shape[0]} points", rgb))
    return FigureSpec(
        "merged",
        "Merged multi-resolution model",
        f"{view.merged.shape[0]} points: the coarse scan where no finer level replaced it, and "
        "each fine level on top.",
        tuple(layers),
        legend=tuple(legend),
    )


def build_figures(view: SessionView) -> list[FigureSpec]:
    """Every figure the session's finished stages allow, in the paper's order."""
    built = [
        coarse_figure(view),
        map_figure(view),
        density_figure(view),
        roi_figure(view),
        merged_figure(view),
    ]
    return [f for f in built if f is not None]


def missing_figures(view: SessionView) -> list[str]:
    """What cannot be shown yet, and why (for the page)."""
    missing = []
    if view.map is None:
        missing.append("GNG map and high-density areas: the coarse scan has not been modelled yet")
    if 1 not in view.plans:
        missing.append("regions of interest: no ROIs have been selected yet")
    if view.merged is None and not view.merged_damaged:
        missing.append("merged model: the session has not been merged yet (merged.ply missing)")
    missing.extend(f"damaged file, left out of the report: {d}" for d in view.damaged)
    return missing
