"""The session's map converges: stored with its QE before and after and its epochs, emitted in
the modelling summary and shown in the report; ``adapt_epochs = 0`` stores the grown map node
for node; a model stored before the record existed still loads (and is said to lack it)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from controller.artifacts import beam_offset_of
from controller.report import write_report
from controller.report.data import load_session
from controller.session import start_session
from controller.session_keys import ModelKey
from controller.store import SessionStore
from selscan.geometry import points_from_polar
from selscan.gng import train_gng
from selscan.normalize import fit_normalization

from session_helpers import coarse_samples, small_config  # isort: skip


def _session(out: Path, **overrides: object) -> Path:
    outcome = start_session(small_config(out, **overrides))
    assert outcome.error is None, outcome.error
    return out


@pytest.fixture(scope="module")
def converged(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _session(tmp_path_factory.mktemp("conv") / "session")


@pytest.fixture(scope="module")
def faithful(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _session(tmp_path_factory.mktemp("faithful") / "session", gng__adapt_epochs=0)


def _modelling_events(session: Path) -> list[dict]:
    events = SessionStore(session).read_events()
    return [e for e in events if e["kind"] == "stage_summary" and e["stage"] == "modelling"]


def test_the_stored_map_converged_and_the_summary_says_by_how_much(converged: Path) -> None:
    stored = SessionStore(converged).read_model(ModelKey.COARSE)
    assert stored is not None
    neural_map, norm, _ = stored
    record = neural_map.convergence
    assert record is not None
    assert 1 <= record.epochs <= 10
    assert record.error_converged < record.error_grown
    assert neural_map.stop_reason == "max_nodes+adapted"
    (event,) = [e for e in _modelling_events(converged) if e["key"] == "coarse"]
    assert event["adapt_epochs"] == record.epochs
    assert event["qe_grown_m"] == pytest.approx(float(norm.scale_length(record.error_grown)))
    assert event["qe_converged_m"] < event["qe_grown_m"]
    assert event["adapt_seconds"] > 0


def test_zero_adapt_epochs_store_the_grown_map_node_for_node(faithful: Path) -> None:
    store = SessionStore(faithful)
    stored = store.read_model(ModelKey.COARSE)
    assert stored is not None
    neural_map, norm, trained_on = stored
    record = neural_map.convergence
    assert record is not None
    assert record.epochs == 0
    assert record.error_converged == record.error_grown
    assert neural_map.stop_reason == "max_nodes"
    # Today's training on the same points with the session's stream: the same map.
    manifest = store.read_manifest()
    pan, tilt, rng = coarse_samples(store)  # both passes, in order
    pts = points_from_polar(pan, tilt, rng, beam_offset_of(manifest)).reshape(-1, 3)[trained_on]
    config = small_config(faithful)
    grown = train_gng(
        norm.apply(pts),
        config.gng.params(trained_on.size, fit_normalization(pts)),
        np.random.default_rng([config.seed, 1, 0]),
    )
    np.testing.assert_array_equal(neural_map.nodes, grown.nodes)
    np.testing.assert_array_equal(neural_map.edges, grown.edges)
    (event,) = [e for e in _modelling_events(faithful) if e["key"] == "coarse"]
    assert event["adapt_epochs"] == 0


def test_the_report_shows_the_converged_map(converged: Path, tmp_path: Path) -> None:
    write_report(converged, tmp_path, "matplotlib")
    page = (tmp_path / "report.html").read_text()
    record = SessionStore(converged).read_model(ModelKey.COARSE)[0].convergence
    assert record is not None
    text = load_session(converged).map.convergence_text()
    assert text.startswith("QE ")
    assert f"mm, {record.epochs} epochs" in text
    shown = text.replace("->", "-&gt;")
    assert f"<th>GNG convergence</th><td class='num'>{shown}</td>" in page
    assert f"stopped by max_nodes+adapted); {shown}.</figcaption>" in page
    assert (tmp_path / "gng_map.png").stat().st_size > 0


def test_a_faithful_map_is_reported_as_not_adapted(faithful: Path) -> None:
    text = load_session(faithful).map.convergence_text()
    assert text.endswith("not adapted after growth (adapt_epochs = 0)")


def test_a_model_stored_before_convergence_was_recorded_still_loads(
    converged: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "session"
    shutil.copytree(converged, copy)
    path = copy / ModelKey.COARSE.relpath
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    meta = json.loads(str(arrays["meta"]))
    del meta["convergence"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(copy / ModelKey.COARSE.relpath, **arrays)
    stored = SessionStore(copy).read_model(ModelKey.COARSE)
    assert stored is not None
    assert stored[0].convergence is None
    assert stored[0].size > 0
    view = load_session(copy)
    assert view.map is not None
    assert view.map.convergence_text() == "convergence not recorded (a model stored before it was)"
