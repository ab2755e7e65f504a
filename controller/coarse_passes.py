"""Whether the coarse stage is shot in two passes, and what the operator is told of each.

The passes are :mod:`selscan.coarse_fill`'s: every other coarse row over the whole window, then
the rows between only where they are wanted (``[coarse] second_pass``: where the first pass's
rows show a cue, :mod:`selscan.fill_cues`, or wherever they returned). ``[coarse] two_pass =
true`` (the default)
asks for it; it applies when the window has at least three rows and the head reports its
timing (the second pass is swept as the device-time model finds fastest). A session begun
before two passes existed is resumed in one (``controller.resume_checks.STARTED_WITHOUT``).
"""

from __future__ import annotations

from collections.abc import Sequence

from controller.config import SessionConfig
from selscan.coarse_fill import MIN_ROWS, every_row_between, first_pass
from selscan.fill_cues import FillCues, fill_cues_for
from selscan.selection import make_strategy
from selscan.windows import ScanWindow

#: How the second pass chose its rows between: by the first pass's cues, wherever it returned
#: (:func:`second_pass_cues`), or every row in full where that was no slower
#: (:func:`selscan.coarse_fill.second_pass`); the stored plan records which.
ROWS_BETWEEN = {
    "cues": "where the first pass's rows show an edge, a crease, a thin part or a gap",
    "returns": "where the first pass returned",
    "all": "in full (no slower than the rows wanted)",
}


def second_pass_cues(config: SessionConfig) -> FillCues | None:
    """The cues the second pass reads the first pass's rows with, or None where it shoots the
    rows between wherever the first pass returned: ``[coarse] second_pass = "returns"``, or a
    ROI rule whose cues the first pass cannot stand in for
    (:func:`selscan.fill_cues.fill_cues_for`)."""
    if config.coarse.second_pass != "cues":
        return None
    return fill_cues_for(make_strategy(config.roi.strategy, dict(config.roi.options)))


def rows_between_form(
    window: ScanWindow, planned: Sequence[ScanWindow], cues: FillCues | None
) -> str:
    """Which :data:`ROWS_BETWEEN` a second pass ``planned`` for ``window`` is (its rows, not
    its probe columns)."""
    rows = tuple(w for w in planned if not w.by_columns)
    if rows and rows == (every_row_between(window),):
        return "all"
    return rows_between_of(cues)


def rows_between_of(cues: FillCues | None) -> str:
    """The :data:`ROWS_BETWEEN` the second pass is planned by, before it is planned."""
    return "returns" if cues is None else "cues"


def rows_between_words(form: str | None) -> str:
    """The words for a stored plan's form (a plan stored before it was recorded: returns)."""
    return ROWS_BETWEEN.get(form or "returns", ROWS_BETWEEN["returns"])


def first_pass_note(where: str) -> str:
    """The first estimate's note: the second pass is bounded by every row between."""
    return f"at most: every other row first, then the rows between only {ROWS_BETWEEN[where]}"


def second_pass_note(form: str | None) -> str:
    """The note of the estimate made once the second pass is planned (``form``: the stored
    plan's, :meth:`controller.store.SessionStore.second_pass_rows_between`)."""
    return f"with the rows between {rows_between_words(form)}"


PROBES_NOTE = "and {n} probe column(s) through the gaps of its rows"
PROBES_LATER_NOTE = "; probe columns through the first pass's gaps, if any, are estimated with it"


def first_pass_of(
    config: SessionConfig, window: ScanWindow, timed: bool
) -> tuple[ScanWindow | None, str | None]:
    """The first pass of the coarse ``window`` (None: the stage is shot in one pass) and, when
    the config asked for two passes and gets one, what to tell the operator (``timed``: whether
    the head reports its timing)."""
    if not config.coarse.two_pass:
        return None, None
    if not timed:
        return None, (
            "the head reports no timing, so the coarse stage is shot in one pass (two passes "
            "plan the rows between by the device-time model)"
        )
    first = first_pass(window)
    if first is None:
        return None, (
            f"the coarse window has {window.n_rows} row(s), so it is shot in one pass (two "
            f"need {MIN_ROWS} rows or more)"
        )
    return first, None


def estimated_before(
    window: ScanWindow,
    first: ScanWindow | None,
    probes: bool = False,
    cues: FillCues | None = None,
) -> tuple[list[ScanWindow], str | None]:
    """What the coarse stage is estimated on before it moves, and the note that goes with it:
    the raster; or its first pass and every row between in full, which the second pass's rows
    cost at most (it shoots them only where the first pass's ``cues`` show, or, None,
    wherever it returned: :func:`second_pass_cues`). Its probe columns
    (``probes``: ``[coarse] probe_gaps``) are planned from the first pass, so they are first
    estimated with the second pass (:data:`PROBES_LATER_NOTE`)."""
    if first is None:
        return [window], None
    return [first, every_row_between(window)], first_pass_note(rows_between_of(cues)) + (
        PROBES_LATER_NOTE if probes else ""
    )
