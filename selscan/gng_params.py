"""The parameters of a Growing Neural Gas run, validated on construction.

Their own module so that the run's state (:mod:`selscan._gng_state`) and the training loop
(:mod:`selscan.gng`, whose docstring states every step and default) both read them without
importing each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

InsertionVariant = Literal["nips1995", "tutorial1997"]
SAFETY_EPOCHS = 200
"""Epoch bound when only max_nodes and/or target_error are given (so a run always ends)."""


def _positive_int(name: str, value: int | None, minimum: int = 1) -> None:
    if value is None:
        return
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")


def _unit_interval(name: str, value: float, *, closed_low: bool = False) -> None:
    ok = (0.0 <= value <= 1.0) if closed_low else (0.0 < value <= 1.0)
    if not (math.isfinite(value) and ok):
        side = "[0, 1]" if closed_low else "(0, 1]"
        raise ValueError(f"{name} must lie in {side}; got {value!r}")


@dataclass(frozen=True)
class GNGParams:
    """Growing Neural Gas parameters (validated on construction).

    Attributes
    ----------
    eps_b, eps_n : float
        Step sizes of the winner and of its topological neighbours, in (0, 1].
    lam : int
        Signals between insertions (lambda). The paper: 3.
    a_max : int
        Maximum edge age. The paper: 20.
    alpha : float
        Factor on E_q and E_f at an insertion, in (0, 1].
    d : float
        Factor on every error after every signal, in (0, 1].
    insertion : {"nips1995", "tutorial1997"}
        How the new node's error is set (see the module docstring).
    max_nodes : int or None
        Training stops when an insertion brings the map to this size (>= 3).
    target_error : float or None
        Stop once the mean quantisation error (space trained in) is at or below this.
    check_every : int or None
        Signals between target-error checks; default max(100, ceil(N / 20)).
    max_signals, max_epochs : int or None
        Bounds on signals processed and on passes over the data.
    """

    eps_b: float = 0.2
    eps_n: float = 0.006
    lam: int = 3
    a_max: int = 20
    alpha: float = 0.5
    d: float = 0.995
    insertion: InsertionVariant = "nips1995"
    max_nodes: int | None = None
    target_error: float | None = None
    check_every: int | None = None
    max_signals: int | None = None
    max_epochs: int | None = None

    def __post_init__(self) -> None:
        _unit_interval("eps_b", self.eps_b)
        _unit_interval("eps_n", self.eps_n, closed_low=True)
        _unit_interval("alpha", self.alpha)
        _unit_interval("d", self.d)
        _positive_int("lam", self.lam)
        _positive_int("a_max", self.a_max, minimum=0)
        _positive_int("max_nodes", self.max_nodes, minimum=3)
        _positive_int("check_every", self.check_every)
        _positive_int("max_signals", self.max_signals)
        _positive_int("max_epochs", self.max_epochs)
        if self.insertion not in ("nips1995", "tutorial1997"):
            raise ValueError(
                f"insertion must be 'nips1995' or 'tutorial1997'; got {self.insertion!r}"
            )
        if self.target_error is not None and not (
            math.isfinite(self.target_error) and self.target_error > 0.0
        ):
            raise ValueError(f"target_error must be a positive number; got {self.target_error!r}")

    def signal_budget(self, n_points: int) -> int:
        """Most signals a run on n_points may take, after the default and safety rules."""
        bounds = []
        if self.max_signals is not None:
            bounds.append(self.max_signals)
        epochs = self.max_epochs
        if epochs is None and self.max_signals is None:
            no_rule = self.max_nodes is None and self.target_error is None
            epochs = 1 if no_rule else SAFETY_EPOCHS
        if epochs is not None:
            bounds.append(epochs * n_points)
        return min(bounds)

    def checks_every(self, n_points: int) -> int:
        """Signals between target-error checks for a cloud of n_points."""
        if self.check_every is not None:
            return self.check_every
        return max(100, math.ceil(n_points / 20))
