"""The report page: one self-contained HTML file (figures embedded as base64 PNG data URIs).

It opens from anywhere (a mail attachment, a lab notebook) with no files beside it and no
network: HTML, a little inline CSS, and the interactive 3D view of
:mod:`~controller.report.view3d` with plotly.js inline (the page's one script).
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass
from typing import Any

from controller.report.data import SessionView
from controller.report.scene import FigureSpec
from controller.report.view3d import view_html

_CSS = """
body { font-family: sans-serif; margin: 2em auto; max-width: 960px; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
td, th { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
figure { margin: 1.5em 0; } figcaption { color: #444; }
img { max-width: 100%; border: 1px solid #ddd; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 85%; }
.note { color: #8a5a00; }
#view3d-figure { border: 1px solid #ddd; }
"""


@dataclass(frozen=True)
class RenderedFigure:
    """A figure as drawn: its spec and its PNG bytes."""

    spec: FigureSpec
    png: bytes


def _e(value: object) -> str:
    return html.escape(str(value))


def _num(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.3f}" if abs(value) < 1e4 else f"{value:.0f}"
    return str(value)


def _rows(pairs: list[tuple[str, object]]) -> str:
    return "".join(f"<tr><th>{_e(k)}</th><td class='num'>{_e(_num(v))}</td></tr>" for k, v in pairs)


def session_numbers(view: SessionView) -> list[tuple[str, object]]:
    """The headline numbers: what was acquired, at what cost, and what the map found."""
    m = view.manifest
    runs = m.get("runs", [])
    fine_points = sum(f.points.shape[0] for f in view.fine)
    pairs: list[tuple[str, object]] = [
        ("state", m.get("state", "idle")),
        ("runs", len(runs)),
        ("device", m.get("device", {}).get("model", "(not connected)")),
        ("coarse rays", view.coarse_rays),
        ("coarse points (with a return)", view.coarse.shape[0]),
        ("fine points", fine_points),
        ("merged points", view.merged.shape[0] if view.merged is not None else "not merged"),
        ("rays fired", m.get("rays", "?")),
        ("ROIs scanned", len(view.fine)),
        ("device seconds", float(m.get("device_seconds", 0.0))),
        ("wall seconds", float(m.get("wall_seconds", 0.0))),
    ]
    for level, lv in sorted((m.get("per_level") or {}).items()):
        pairs.append(
            (f"level {level}", f"{lv.get('rois')} ROIs, {lv.get('rays')} rays, "
             f"{lv.get('points')} points")
        )  # fmt: skip
    for level, plan in sorted(view.plans.items()):
        if plan.sweep is not None:
            sw = plan.sweep
            pairs.append(
                (f"level {level} plan", f"{sw.shape}: {sw.model_seconds:.1f} s by the model "
                 f"(the rule's windows {sw.strategy_model_seconds:.1f} s), "
                 f"{sw.extra_poses} poses swept through")
            )  # fmt: skip
    if view.map is not None:
        nm, det = view.map.neural_map, view.map.detection
        pairs += [
            ("GNG nodes", nm.size),
            ("GNG edges", int(nm.edges.shape[0])),
            ("GNG signals", nm.signals),
            ("GNG training (s)", nm.train_seconds),
            ("GNG stop reason", nm.stop_reason),
            ("GNG convergence", view.map.convergence_text()),
            ("high-density areas", len(det.regions)),
        ]
    last_error = runs[-1].get("error") if runs else None
    if last_error:
        pairs.append(("last error", last_error))
    return pairs


def _roi_tables(view: SessionView) -> str:
    out = []
    for level, plan in sorted(view.plans.items()):
        rows = "".join(
            f"<tr><td class='num'>{_e(r.roi_id)}</td><td class='num'>"
            f"{_e(r.parent)}</td><td class='num'>{_e(_num(r.value))}</td>"
            f"<td class='num'>{_e(r.points)}</td><td class='num'>"
            f"{len(r.windows)}</td></tr>"
            for r in plan.rois
        )
        out.append(
            f"<h3>Level {level}: {len(plan.rois)} ROIs at "
            f"{_e(plan.step_deg)} deg</h3><table><tr><th>ROI</th><th>parent</th>"
            f"<th>value</th><th>planned rays</th><th>windows</th></tr>{rows}</table>"
        )
    return "".join(out)


def _figure(fig: RenderedFigure) -> str:
    data = base64.b64encode(fig.png).decode("ascii")
    s = fig.spec
    return (
        f"<figure id='{_e(s.name)}'><img alt='{_e(s.title)}' src='data:image/png;base64,{data}'>"
        f"<figcaption><b>{_e(s.title)}.</b> {_e(s.caption)}</figcaption></figure>"
    )


def _interactive(view: SessionView) -> str:
    fragment, caption = view_html(view)
    return f"<figure id='view3d-figure'>{fragment}<figcaption>{_e(caption)}</figcaption></figure>"


def render_page(
    view: SessionView, figures: list[RenderedFigure], missing: list[str], renderer_note: str
) -> str:
    """The whole page as a string."""
    m = view.manifest
    missing_html = (
        "<ul class='note'>" + "".join(f"<li>{_e(x)}</li>" for x in missing) + "</ul>"
        if missing
        else ""
    )
    config = json.dumps(m.get("config", {}), indent=2, sort_keys=True)
    versions: dict[str, Any] = m.get("versions", {})
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>selscan report: {_e(view.root.name)}</title><style>{_CSS}</style></head><body>"
        f"<h1>selscan session report</h1><p>Session <code>{_e(view.root)}</code>, created "
        f"{_e(m.get('created', '?'))}. Figures rendered with {_e(renderer_note)}; all are seen "
        "from the scanner (looking down +Z, +Y up, +X to the left), in metres.</p>"
        f"<h2>Numbers</h2><table>{_rows(session_numbers(view))}</table>"
        f"<h2>Interactive 3D view</h2>{_interactive(view)}"
        f"<h2>Figures</h2>{missing_html}{''.join(_figure(f) for f in figures)}"
        f"<h2>Regions of interest</h2>{_roi_tables(view) or '<p>none selected yet</p>'}"
        f"<h2>Configuration</h2><pre>{_e(config)}</pre>"
        f"<h2>Software</h2><table>{_rows(sorted(versions.items()))}</table>"
        "</body></html>\n"
    )
