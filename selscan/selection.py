"""The ROI strategy registry: ``roi.strategy`` in the configuration names one of these.

The types a strategy sees and answers are in :mod:`selscan.strategies.base`; this module only
maps names to factories that take the strategy's options as keywords, so that better rules can
be added without touching the controller (``register_strategy``). Shipped strategies
(``docs/architecture.md``, "ROI strategies", states each rule):

``paper``
    :mod:`selscan.strategies.paper`: Cretu, Petriu and Payeur (2008), section III.B: regions of
    short map edges, valued by their node count.

``range_edges``
    :mod:`selscan.strategies.range_edges`: silhouettes, depth steps and creases of the scan's
    range image, at cell granularity.

``gng_edges``
    :mod:`selscan.strategies.gng_edges`: map edges long against their angular separation (and
    optionally node curvature), joined with the range-image cues.

``refine_edges``
    :mod:`selscan.strategies.refine_edges`: the range-image cues with creases measured over a
    baseline the range noise cannot bend, so that a second fine level still finds them.

``refine_curvature``
    :mod:`selscan.strategies.curvature`: ``refine_edges`` plus an isolated PCA curvature cue of
    the range image, for gentle features no edge cue sees.

``gng_curvature``
    :mod:`selscan.strategies.gng_curvature`: ``refine_edges`` plus the 1-ring surface variation
    of a converged GNG map spread over its nodes' Voronoi cells, isolated from the edge cues.

``refine_bands``
    :mod:`selscan.strategies.bands`: ``refine_curvature``'s cues, with silhouettes and depth
    steps rescanned as sub-cell bands between the two coarse samples instead of whole cells.
"""

from __future__ import annotations

import dataclasses
import numbers
import typing
from collections.abc import Callable
from typing import Any

import numpy as np

from selscan.strategies.bands import RefineBandsStrategy
from selscan.strategies.base import SelectionStrategy
from selscan.strategies.curvature import RefineCurvatureStrategy
from selscan.strategies.gng_curvature import GngCurvatureStrategy
from selscan.strategies.gng_edges import GngEdgesStrategy
from selscan.strategies.paper import PaperStrategy
from selscan.strategies.range_edges import RangeEdgesStrategy
from selscan.strategies.refine_edges import RefineEdgesStrategy

StrategyFactory = Callable[..., SelectionStrategy]

_REGISTRY: dict[str, StrategyFactory] = {
    "paper": PaperStrategy,
    "range_edges": RangeEdgesStrategy,
    "gng_edges": GngEdgesStrategy,
    "refine_edges": RefineEdgesStrategy,
    "refine_curvature": RefineCurvatureStrategy,
    "refine_bands": RefineBandsStrategy,
    "gng_curvature": GngCurvatureStrategy,
}


def register_strategy(name: str, factory: StrategyFactory) -> None:
    """Make a strategy available by name; its factory takes the options as keywords.

    Raises
    ------
    ValueError
        When the name is already taken.
    """
    if name in _REGISTRY:
        raise ValueError(f"an ROI strategy named {name!r} is already registered")
    _REGISTRY[name] = factory


def available_strategies() -> tuple[str, ...]:
    """Names of the registered strategies, sorted."""
    return tuple(sorted(_REGISTRY))


def make_strategy(name: str, options: dict[str, Any] | None = None) -> SelectionStrategy:
    """Build a registered strategy with its options.

    Raises
    ------
    ValueError
        For an unknown name or options the strategy does not take (both named).
    """
    if name not in _REGISTRY:
        raise ValueError(
            f"unknown ROI strategy {name!r}; available: {', '.join(available_strategies())}"
        )
    factory = _REGISTRY[name]
    wrong = _mistyped_options(factory, options or {})
    if wrong:
        raise ValueError(f"ROI strategy {name!r}: bad options: {'; '.join(wrong)}")
    try:
        return factory(**(options or {}))
    except TypeError as err:
        raise ValueError(f"ROI strategy {name!r}: bad options {options!r}: {err}") from err


def _mistyped_options(factory: StrategyFactory, options: dict[str, Any]) -> list[str]:
    """What is wrong with the options' types, for a dataclass strategy's bool, int and float
    fields: nothing is coerced, so ``row_bands = "false"`` (truthy) or ``max_scale = 2.5``
    is named instead of run. Other factories check their own options."""
    if not (isinstance(factory, type) and dataclasses.is_dataclass(factory)):
        return []
    try:
        hints = typing.get_type_hints(factory)
    except (NameError, TypeError):  # a plug-in's annotation names a type only type checkers see
        return []
    wrong: list[str] = []
    for key, value in options.items():
        kind = hints.get(key)
        flag = isinstance(value, bool | np.bool_)
        if kind is bool and not flag:
            wrong.append(f"{key} must be true or false, not {value!r}")
        elif kind is int and (flag or not isinstance(value, numbers.Integral)):
            wrong.append(f"{key} must be a whole number, not {value!r}")
        elif kind is float and (flag or not isinstance(value, numbers.Real)):
            wrong.append(f"{key} must be a number, not {value!r}")
    return wrong
