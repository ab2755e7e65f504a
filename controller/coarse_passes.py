"""Whether the coarse stage is shot in two passes, and what the operator is told of each.

The passes are :mod:`selscan.coarse_fill`'s: every other coarse row over the whole window, then
the rows between only where the first pass returned. ``[coarse] two_pass = true`` (the default)
asks for it; it applies when the window has at least three rows and the head reports its
timing (the second pass is swept as the device-time model finds fastest). A session begun
before two passes existed is resumed in one (``controller.resume_checks.STARTED_WITHOUT``).
"""

from __future__ import annotations

from controller.config import SessionConfig
from selscan.coarse_fill import MIN_ROWS, every_row_between, first_pass
from selscan.windows import ScanWindow

FIRST_PASS_NOTE = (
    "at most: every other row first, then the rows between only where the first returned"
)
SECOND_PASS_NOTE = "with the rows between the first pass's, where it returned"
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
    window: ScanWindow, first: ScanWindow | None, probes: bool = False
) -> tuple[list[ScanWindow], str | None]:
    """What the coarse stage is estimated on before it moves, and the note that goes with it:
    the raster; or its first pass and every row between in full, which the second pass's rows
    cost at most (it shoots them only where the first pass returned). Its probe columns
    (``probes``: ``[coarse] probe_gaps``) are planned from the first pass, so they are first
    estimated with the second pass (:data:`PROBES_LATER_NOTE`)."""
    if first is None:
        return [window], None
    return [first, every_row_between(window)], FIRST_PASS_NOTE + (
        PROBES_LATER_NOTE if probes else ""
    )
