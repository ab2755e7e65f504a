"""The report's interactive 3D view: inline plotly.js, the merged model by level, decimated."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from controller.report import write_report
from controller.report.data import load_session
from controller.report.view3d import MAX_POINTS, decimate
from controller.session import start_session
from selscan.cloud_io import read_cloud, write_cloud

from report_helpers import page_tags, trace_points, view_traces  # isort: skip
from session_helpers import small_config  # isort: skip

SIZE_BOUND = 20 * 1024 * 1024


def level_traces(page: str) -> list[dict]:
    """The traces of the model's points (one per level), without the map's lines."""
    return [t for t in view_traces(page) if t["mode"] == "markers"]


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("view3d") / "session"
    # The rule's own windows leave coarse points outside them, so the view has both levels
    # (the time-aware plan sweeps this small figurine whole).
    outcome = start_session(small_config(out, "figurine", fine__planner="strategy"))
    assert outcome.error is None, outcome.error
    return out


def _rows(points: np.ndarray) -> set[tuple[float, float, float]]:
    return {tuple(p) for p in np.asarray(points, dtype=np.float32).tolist()}


def test_the_view_holds_every_merged_point_by_level(session: Path, tmp_path: Path):
    merged = read_cloud(session / "merged.ply")
    level = merged.attributes["level"]
    page = write_report(session, tmp_path, "matplotlib").html.read_text()
    traces = level_traces(page)
    assert [t["type"] for t in traces] == ["scatter3d"] * len(traces)
    assert len(traces) == len(np.unique(level))
    for trace, lv in zip(traces, np.unique(level), strict=True):
        drawn = trace_points(trace)
        assert _rows(drawn) == _rows(merged.points[level == lv]), lv
        assert drawn.shape[0] == int((level == lv).sum())
        assert trace["name"].endswith(f": {drawn.shape[0]} points")
    assert f"all {len(merged)} points" in page


def test_plotly_js_is_inline_and_nothing_is_fetched(session: Path, tmp_path: Path):
    import plotly

    page = write_report(session, tmp_path, "matplotlib").html.read_text()
    scripts = [dict(a) for t, a in page_tags(page) if t == "script"]
    assert scripts
    assert all("src" not in s for s in scripts)
    # the library itself is in the page, not a loader for it
    bundle = (Path(plotly.__file__).parent / "package_data" / "plotly.min.js").read_text()
    assert bundle in page


def test_a_large_session_is_decimated_under_the_size_bound(session: Path, tmp_path: Path):
    big = tmp_path / "big"
    shutil.copytree(session, big, ignore=shutil.ignore_patterns("report"))
    merged = read_cloud(session / "merged.ply")
    rng = np.random.default_rng(7)
    n = 4 * MAX_POINTS
    pick = rng.integers(0, len(merged), n)
    points = merged.points[pick] + rng.normal(0.0, 0.002, (n, 3))
    attributes = {k: v[pick] for k, v in merged.attributes.items()}
    write_cloud(big / "merged.ply", points, attributes)
    html = write_report(big, tmp_path / "out", "matplotlib").html
    assert html.stat().st_size < SIZE_BOUND
    page = html.read_text()
    drawn = np.concatenate([trace_points(t) for t in level_traces(page)])
    assert drawn.shape[0] == MAX_POINTS
    assert _rows(drawn) <= _rows(points)  # a sample of the model, not made-up points
    level = attributes["level"]
    for trace, lv in zip(level_traces(page), np.unique(level), strict=True):
        share = trace_points(trace).shape[0] / MAX_POINTS
        assert abs(share - float((level == lv).mean())) < 0.01  # every level keeps its share
    assert f"{MAX_POINTS} of {n} points (uniform sample)" in page


def test_an_unmerged_session_shows_what_was_scanned(session: Path, tmp_path: Path):
    partial = tmp_path / "partial"
    shutil.copytree(session, partial, ignore=shutil.ignore_patterns("report", "merged.ply"))
    page = write_report(partial, tmp_path / "out", "matplotlib").html.read_text()
    assert "the points scanned so far (the session is not merged yet)" in page
    names = [t["name"] for t in level_traces(page)]
    assert names[0].startswith("coarse (level 0): ")
    assert names[1].startswith("fine level 1: ")


def test_the_gng_map_is_a_trace_shown_on_a_click(session: Path, tmp_path: Path):
    view = load_session(session)
    assert view.map is not None
    page = write_report(session, tmp_path, "matplotlib").html.read_text()
    (trace,) = [t for t in view_traces(page) if t["mode"] == "lines"]
    assert trace["visible"] == "legendonly"
    edges = view.map.edges
    assert trace["name"] == f"GNG map: {view.map.nodes_m.shape[0]} nodes, {len(edges)} edges"
    line = trace_points(trace).reshape(-1, 3, 3)  # (start, end, NaN gap) per edge
    assert np.isnan(line[:, 2]).all()
    expected = view.map.nodes_m[np.asarray(edges)].astype(np.float32)
    np.testing.assert_array_equal(line[:, :2], expected)


def test_decimation_is_a_repeatable_ordered_sample():
    keep = decimate(1000, 100)
    assert keep.shape == (100,)
    assert np.all(np.diff(keep) > 0)
    np.testing.assert_array_equal(keep, decimate(1000, 100))
    np.testing.assert_array_equal(decimate(50, 100), np.arange(50))


CHROMIUM = Path(os.environ.get("SELSCAN_CHROMIUM", "/usr/bin/chromium"))


@pytest.mark.slow
def test_the_view_renders_offline_in_a_real_browser(
    session: Path, tmp_path: Path, playwright_api: Any
):
    from matplotlib.image import imread

    html = write_report(session, tmp_path, "matplotlib").html
    shot = tmp_path / "view.png"
    fetched: list[str] = []
    browser = playwright_api.chromium.launch(
        executable_path=str(CHROMIUM),
        args=["--use-gl=angle", "--use-angle=swiftshader", "--no-sandbox"],
    )
    try:
        context = browser.new_context(viewport={"width": 1000, "height": 800}, offline=True)
        page = context.new_page()
        page.on("request", lambda r: fetched.append(r.url))
        page.goto(html.as_uri(), wait_until="load", timeout=120_000)
        page.wait_for_selector("#view3d canvas", timeout=60_000)
        legend = page.locator("#view3d .legendtext").all_text_contents()
        page.locator("#view3d").screenshot(path=str(shot))
    finally:
        browser.close()
    assert [u for u in fetched if not u.startswith(("file:", "data:", "blob:"))] == []
    levels = sorted(set(read_cloud(session / "merged.ply").attributes["level"].tolist()))
    names = ["coarse (level 0)" if lv == 0 else f"fine level {lv}" for lv in levels]
    assert levels == [0, 1]
    assert [t.split(":")[0] for t in legend] == [*names, "GNG map"]
    pixels = imread(shot)[:, :, :3]
    orange = (pixels[:, :, 0] > 0.9) & (pixels[:, :, 1] > 0.4) & (pixels[:, :, 2] < 0.2)
    orange[:60, :300] = False  # the legend's swatch (about 100 pixels) is not a drawn point
    assert orange.sum() > 300  # the fine points are drawn, not a blank canvas
