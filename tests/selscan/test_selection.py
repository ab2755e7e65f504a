"""The ROI strategy interface, its registry and the paper's rule on a raster-like scan."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

import selscan.selection as selection_module
from selscan.geometry import points_from_polar
from selscan.gng import GNGParams, train_gng
from selscan.merge import inside_windows
from selscan.normalize import fit_normalization
from selscan.planning import AngularLimits, GridOrigin
from selscan.scan_cloud import ScanCloud
from selscan.selection import available_strategies, make_strategy, register_strategy
from selscan.strategies.base import MapModel, SelectionRequest
from selscan.strategies.paper import PaperStrategy

if TYPE_CHECKING:  # only type checkers see this name: get_type_hints cannot resolve it
    from selscan.strategies.base import Selection as _HiddenRequest


def bumpy_raster(step: float = 1.0) -> ScanCloud:
    pan, tilt = np.meshgrid(np.arange(-15, 15 + 1e-9, step), np.arange(-10, 10 + 1e-9, step))
    pan, tilt = pan.ravel(), tilt.ravel()
    # A wall at 1.2 m with a sharp box in front of it on the left.
    rng = 1.2 / np.cos(np.radians(pan)) / np.cos(np.radians(tilt))
    box = (pan > -10) & (pan < -4) & (tilt > -3) & (tilt < 3)
    rng = np.where(box, rng - 0.15, rng)
    rng[:3] = np.nan  # a few no-returns
    return ScanCloud(step, pan, tilt, rng, points_from_polar(pan, tilt, rng))


def trained(scan: ScanCloud) -> MapModel:
    valid = np.flatnonzero(scan.valid).astype(np.int64)
    pts = scan.points[valid]
    norm = fit_normalization(pts)
    params = GNGParams(eps_b=0.05, eps_n=0.0006, lam=3, a_max=20, max_nodes=len(pts) // 4)
    return MapModel(train_gng(norm.apply(pts), params, np.random.default_rng(1)), norm, valid)


def test_paper_strategy_regions_are_covered_by_their_windows():
    scan = bumpy_raster()
    model = trained(scan)
    request = SelectionRequest(
        GridOrigin(-15, -10), AngularLimits(-60, 60, -30, 30), 0.5, first_roi_id=10
    )
    selection = make_strategy("paper").select(scan, model, request)
    assert selection.rois
    assert {r.roi_id for r in selection.rois} == set(range(10, 10 + len(selection.rois)))
    assert selection.info["threshold"] == pytest.approx(selection.info["mean_edge_length"])
    values = [r.value for r in selection.rois]
    assert values == sorted(values, reverse=True)
    plan = selection.plan
    all_windows = [w.window for w in plan.windows]
    for roi in selection.rois:
        assert scan.valid[roi.sample_ids].all()
        inside = inside_windows(scan.pan_deg[roi.sample_ids], scan.tilt_deg[roi.sample_ids],
                                all_windows)  # fmt: skip
        if roi.roi_id in plan.roi_points:
            assert inside.all(), f"ROI {roi.roi_id} has points outside every window"


def test_registry_names_and_errors():
    assert "paper" in available_strategies()
    assert isinstance(make_strategy("paper", {"factor": 0.8}), PaperStrategy)
    with pytest.raises(ValueError, match="unknown ROI strategy 'nope'"):
        make_strategy("nope")
    with pytest.raises(ValueError, match="bad options"):
        make_strategy("paper", {"colour": "red"})
    with pytest.raises(ValueError, match="already registered"):
        register_strategy("paper", PaperStrategy)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"row_bands": "false"}, "row_bands must be true or false, not 'false'"),
        ({"thin_parts": 0}, "thin_parts must be true or false, not 0"),
        ({"max_scale": 2.5}, "max_scale must be a whole number, not 2.5"),
        ({"grow_cells": True}, "grow_cells must be a whole number, not True"),
        ({"jump_factor": "3"}, "jump_factor must be a number, not '3'"),
        ({"crease_deg": False}, "crease_deg must be a number, not False"),
    ],
)
def test_a_strategy_option_of_the_wrong_type_is_named_not_coerced(
    options: dict[str, object], message: str
) -> None:
    with pytest.raises(ValueError, match=f"ROI strategy 'refine_edges': bad options: {message}"):
        make_strategy("refine_edges", options)


def test_options_of_the_right_type_pass_and_an_integer_is_a_number() -> None:
    rule = make_strategy("refine_edges", {"crease_deg": 40, "row_bands": False, "max_scale": 2})
    assert rule.crease_deg == 40
    assert make_strategy("refine_curvature", {"max_growth": float("inf")})


def test_strategies_package_lists_every_module():
    import selscan.strategies as package

    folder = Path(package.__file__).parent
    modules = {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}
    listed = set(re.findall(r":mod:`selscan\.strategies\.(\w+)`", package.__doc__ or ""))
    assert modules - listed == set(), "add them to selscan/strategies/__init__.py's docstring"
    assert listed - modules == set(), "the docstring names modules that do not exist"


def test_numpy_scalars_are_options_of_their_kind() -> None:
    rule = make_strategy(
        "refine_edges",
        {"max_scale": np.int64(3), "crease_deg": np.float32(40.0), "row_bands": np.False_},
    )
    assert rule.max_scale == 3
    with pytest.raises(ValueError, match="max_scale must be a whole number"):
        make_strategy("refine_edges", {"max_scale": np.float64(2.5)})


def test_a_plug_in_whose_annotations_name_type_checking_imports_still_builds() -> None:
    """``typing.get_type_hints`` cannot resolve a name imported under ``TYPE_CHECKING``: the
    type check steps aside and the plug-in checks its own options."""
    register_strategy("hinted_rule_for_test", _HintedRule)
    try:
        rule = make_strategy("hinted_rule_for_test", {"size": 2})
        assert isinstance(rule, _HintedRule)
        assert rule.size == 2
    finally:
        del selection_module._REGISTRY["hinted_rule_for_test"]


@dataclass(frozen=True)
class _HintedRule:
    """A plug-in rule whose field names a type only type checkers import."""

    hint: _HiddenRequest | None = None
    size: int = 1
    name: str = "hinted"

    def select(self, scan: Any, model: Any, request: Any) -> Any:
        raise NotImplementedError
