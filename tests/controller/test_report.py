"""``selscan report``: figures and a self-contained page for a real session on the emulator."""

from __future__ import annotations

import base64
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from controller.cli import main
from controller.exit_codes import ExitCode
from controller.report import RendererUnavailable, write_report
from controller.report.data import load_session
from controller.report.render_mpl import HEIGHT_PX, WIDTH_PX
from controller.report.render_o3d import probe_open3d
from controller.session import start_session
from controller.session_keys import ModelKey
from controller.store import SessionStore

from session_helpers import small_config  # isort: skip
from report_helpers import page_tags  # isort: skip

FIGURES = ["coarse", "gng_map", "high_density", "rois", "merged"]
TITLES = [
    "Coarse scan",
    "GNG map",
    "High-density areas of the map",
    "Regions of interest (level 1)",
    "Merged multi-resolution model",
]


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "session"
    outcome = start_session(small_config(out, "figurine"))
    assert outcome.error is None, outcome.error
    return out


@pytest.fixture(scope="module")
def report_dir(session: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("out")
    write_report(session, out, "matplotlib")
    return out


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_every_figure_is_a_non_blank_png_of_the_expected_size(report_dir: Path):
    from matplotlib.image import imread

    for name in FIGURES:
        data = (report_dir / f"{name}.png").read_bytes()
        assert png_size(data) == (WIDTH_PX, HEIGHT_PX), name
        pixels = imread(report_dir / f"{name}.png")[:, :, :3]
        assert pixels.shape == (HEIGHT_PX, WIDTH_PX, 3)
        # a drawn cloud, not an empty frame: many pixels away from the white background
        assert pixels.std() > 0.05, name
        assert (pixels.mean(axis=2) < 0.9).mean() > 0.02, name


def test_the_page_is_self_contained_and_embeds_the_same_pngs(report_dir: Path):
    page = (report_dir / "report.html").read_text()
    tags = page_tags(page)
    assert not [t for t, _ in tags if t == "link"]
    sources = [dict(a)["src"] for t, a in tags if t == "img"]
    assert len(sources) == len(FIGURES)
    for src, name in zip(sources, FIGURES, strict=True):
        assert src.startswith("data:image/png;base64,")
        embedded = base64.b64decode(src.removeprefix("data:image/png;base64,"))
        assert embedded == (report_dir / f"{name}.png").read_bytes()
    external = [(t, k, v) for t, a in tags for k, v in a if k in ("src", "href")]
    assert all(v.startswith(("data:", "#")) for _, _, v in external), external
    scripts = [dict(a) for t, a in tags if t == "script"]
    assert scripts  # the interactive view's plotly.js and its call, inline
    assert not [s for s in scripts if "src" in s]


def test_the_page_names_the_figures_numbers_and_configuration(session: Path, report_dir: Path):
    page = (report_dir / "report.html").read_text()
    manifest = json.loads((session / "manifest.json").read_text())
    for title in TITLES:
        assert title in page
    model = SessionStore(session).read_model(ModelKey.COARSE)
    assert model is not None
    plan = json.loads((session / "plans" / "level-1.json").read_text())
    numbers = {
        "coarse points (with a return)": manifest["points_coarse"],
        "fine points": manifest["points_fine"],
        "merged points": manifest["points_merged"],
        "GNG nodes": model[0].size,
        "ROIs scanned": len(plan["rois"]),
    }
    for label, value in numbers.items():
        assert f"<th>{label}</th><td class='num'>{value}</td>" in page, label
    assert f"{manifest['points_coarse']} points with a return" in page
    sweep = plan["sweep"]  # the time-aware plan: its shape and the model's price of it
    assert (
        f"<th>level 1 plan</th><td class='num'>{sweep['shape']}: "
        f"{sweep['model_seconds']:.1f} s by the model" in page
    )
    assert "&quot;step_deg&quot;: 2.0" in page  # the configuration, escaped
    assert manifest["versions"]["numpy"] in page


def test_figures_show_the_session_data(session: Path):
    manifest = json.loads((session / "manifest.json").read_text())
    view = load_session(session)
    assert view.coarse.shape[0] == manifest["points_coarse"]
    assert sum(f.points.shape[0] for f in view.fine) == manifest["points_fine"]
    assert view.merged is not None
    assert view.merged.shape[0] == manifest["points_merged"]
    assert view.map is not None
    kept = view.map.detection.kept_edges
    lengths = np.linalg.norm(
        view.map.neural_map.nodes[kept[:, 0]] - view.map.neural_map.nodes[kept[:, 1]], axis=1
    )
    assert lengths.max() <= view.map.detection.mean_edge_length + 1e-12


def test_cli_auto_falls_back_quietly_or_uses_open3d(session: Path, tmp_path: Path, capfd):
    code = main(["report", str(session), "--out", str(tmp_path / "r")])
    out, err = capfd.readouterr()
    assert code == ExitCode.OK
    assert err == ""
    works, reason = probe_open3d()
    assert ("Open3D offscreen renderer" if works else f"unavailable here: {reason}") in out
    assert (tmp_path / "r" / "report.html").exists()
    assert sorted(p.stem for p in (tmp_path / "r").glob("*.png")) == sorted(FIGURES)


def test_open3d_asked_for_where_it_cannot_run_is_a_usage_error(session: Path, tmp_path, capsys):
    if probe_open3d()[0]:
        pytest.skip("Open3D offscreen rendering works on this machine")
    code = main(["report", str(session), "--out", str(tmp_path), "--renderer", "open3d"])
    assert code == ExitCode.USAGE
    assert "--renderer matplotlib" in capsys.readouterr().err


def test_open3d_failing_on_a_figure_falls_back_to_matplotlib(
    session: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    from controller.report import build

    def broken(spec: object) -> bytes:
        raise RuntimeError("Filament: out of memory")

    monkeypatch.setattr(build, "choose_renderer", lambda name: (broken, "Open3D"))
    report = write_report(session, tmp_path, "auto")
    assert report.renderer.endswith("the Open3D offscreen renderer failed: Filament: out of memory")
    assert len(report.figures) == len(FIGURES)
    assert "Filament: out of memory" in report.html.read_text()
    with pytest.raises(RendererUnavailable, match="out of memory"):
        write_report(session, tmp_path, "open3d")


def test_an_unfinished_session_reports_what_it_has(session: Path, tmp_path: Path, capsys):
    partial = tmp_path / "partial"
    partial.mkdir()
    shutil.copy(session / "manifest.json", partial / "manifest.json")
    shutil.copytree(session / "rasters" / "coarse", partial / "rasters" / "coarse")
    code = main(["report", str(partial), "--renderer", "matplotlib"])
    out = capsys.readouterr().out
    assert code == ExitCode.OK
    assert [p.stem for p in (partial / "report").glob("*.png")] == ["coarse"]
    assert "not been modelled yet" in out
    assert "not been merged yet" in (partial / "report" / "report.html").read_text()


def test_default_output_is_inside_the_session(session: Path):
    page = session / "report" / "report.html"
    try:
        assert main(["report", str(session), "--renderer", "matplotlib"]) == ExitCode.OK
        assert page.exists()
    finally:
        shutil.rmtree(session / "report", ignore_errors=True)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p / "missing", "no such session directory"),
        (lambda p: p, "not a selscan session (no manifest.json)"),
        (lambda p: SessionStore.create(p / "new", {"state": "idle"}).root, "has no data yet"),
    ],
    ids=["missing", "not-a-session", "no-data"],
)
def test_bad_input_is_named_with_exit_code_input(tmp_path: Path, capsys, make, message):
    code = main(["report", str(make(tmp_path)), "--renderer", "matplotlib"])
    assert code == ExitCode.INPUT
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1


def test_a_foreign_manifest_is_refused(tmp_path: Path, capsys):
    (tmp_path / "manifest.json").write_text('{"format": "something-else/2"}')
    assert main(["report", str(tmp_path), "--renderer", "matplotlib"]) == ExitCode.INPUT
    assert "not a selscan session manifest" in capsys.readouterr().err


def test_a_running_session_keeps_its_files_in_flight(session: Path, tmp_path: Path):
    live = tmp_path / "live"
    shutil.copytree(session, live, ignore=shutil.ignore_patterns("report"))
    in_flight = live / "rasters" / "coarse" / ".rows-00099-00099.npz.abc.tmp"
    in_flight.write_bytes(b"being written by the session")
    write_report(live, tmp_path / "out", "matplotlib")
    assert in_flight.exists()


def test_a_coarse_scan_without_returns_is_refused(session: Path, tmp_path: Path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    shutil.copy(session / "manifest.json", empty / "manifest.json")
    (empty / "rasters" / "coarse").mkdir(parents=True)
    shutil.copy(session / "rasters" / "coarse" / "window.json", empty / "rasters" / "coarse")
    assert main(["report", str(empty), "--renderer", "matplotlib"]) == ExitCode.INPUT
    assert "0 points with a return" in capsys.readouterr().err


def test_an_unwritable_output_is_a_storage_error(session: Path, tmp_path: Path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code = main(["report", str(session), "--out", str(blocker), "--renderer", "matplotlib"])
    assert code == ExitCode.STORAGE
    assert "choose a writable --out" in capsys.readouterr().err
