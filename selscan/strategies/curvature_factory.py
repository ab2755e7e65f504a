"""The registry's factory for ``refine_curvature``, importable by :mod:`selscan.selection`.

It imports the rule only when called: the rule imports :mod:`selscan.selection`, which holds
the registry, so a module-level import there would be a cycle.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from selscan.selection import SelectionStrategy


def refine_curvature(**options: Any) -> SelectionStrategy:
    """A :class:`~selscan.strategies.curvature.RefineCurvatureStrategy` with ``options``."""
    from selscan.strategies.curvature import RefineCurvatureStrategy

    return RefineCurvatureStrategy(**options)
