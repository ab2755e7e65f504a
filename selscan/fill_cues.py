"""The rows between the first pass's that the second pass needs: where the first pass's cues fire.

A coarse stage in two passes (:mod:`selscan.coarse_fill`) shoots every other row first. Where
the first pass's rows show a smooth surface, the row between them adds a sample that the fine
level will not rescan anyway: no cue fires on a smooth surface at either spacing. Where they
show an edge, the row between is what locates it to one coarse step. So the second pass
shoots a row between two first-pass rows only across the columns where either of them holds a
cue cell, at the first pass's own spacing (its rows at the coarse pan step, every other row),
widened by :attr:`FillCues.grow_columns` coarse columns on each side:

- the cues of the session's edge rule (silhouettes, depth steps, creases over noise-safe
  baselines: :func:`selscan.strategies.range_cues.range_cues`,
  :func:`selscan.strategies.scaled_creases.scaled_crease_cells`), with its thresholds but for
  the crease angle, taken at :data:`CREASE_SHARE` of the rule's: a crease that runs between two
  first-pass rows bends each of them by about half its angle;
- the thin runs of the first pass's rows where they were shot finer than the grid
  (:mod:`selscan.strategies.thin_parts`);
- the first pass's gaps: misses between returns along a row, where a part can lie between two
  rows (:func:`selscan.gap_probes.interior_misses`; the probe columns look there too).

The cells left out are *unmeasured* (:mod:`selscan.strategies.range_image`), never misses, so
no cue of the whole coarse grid fires on them: the rule reads them at the first pass's
spacing. What this cannot see, beyond what the first pass's rows show: a feature lying wholly
between two first-pass rows on a surface smooth at both (a groove along the rows narrower than
two coarse steps, or a bump lower than the crease threshold bends two coarse steps). Pure numpy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from selscan.coarse_fill import column_ratio, row_between
from selscan.gap_probes import interior_misses
from selscan.scan_cloud import ScanCloud
from selscan.strategies.bands import RefineBandsStrategy
from selscan.strategies.range_cues import RangeCueParams, range_cues
from selscan.strategies.range_edges import RangeEdgesStrategy
from selscan.strategies.range_image import neighbour, range_image
from selscan.strategies.refine_edges import RefineEdgesStrategy
from selscan.strategies.scaled_creases import scaled_crease_cells
from selscan.strategies.thin_parts import thin_cells
from selscan.windows import ScanWindow

BoolArray = npt.NDArray[np.bool_]

#: The longest crease baseline, in cells, of a rule that names none (``refine_edges``').
DEFAULT_MAX_SCALE = 4
#: The first pass's crease threshold as a share of the rule's (a crease between two of its
#: rows bends each by about half). Measured on the door at a 1.03 deg coarse step: at the
#: rule's own angle the rows between missed 8 of the 56 crease cells the whole grid flags on
#: them and the model lost 2.7 points of feature completeness; at the rule's angle along the
#: rows and half of it across, 4 cells and 1.2 points; at half of it every way, none and none
#: (``docs/experiments.md``).
CREASE_SHARE = 0.5


@dataclass(frozen=True)
class FillCues:
    """The cue thresholds the first pass is read with, and the columns added each side."""

    params: RangeCueParams = field(default_factory=RangeCueParams)
    max_scale: int = DEFAULT_MAX_SCALE
    grow_columns: int = 1

    def __post_init__(self) -> None:
        if self.max_scale < 1 or self.grow_columns < 0:
            raise ValueError("max_scale must be >= 1 cell and grow_columns >= 0 columns")


def fill_cues_for(rule: object) -> FillCues | None:
    """The first pass's cues for a session's ROI rule, or None where they cannot stand in for
    the rule's own: an edge rule (``refine_edges``, ``range_edges``, ``refine_bands`` with
    ``curvature = false``) lends its thresholds and crease baseline. A rule with a curvature
    cue reads neighbourhoods of 5 x 5 cells of the whole grid, and a map rule (``paper``,
    ``gng_edges``, ``gng_curvature``) a map trained on every coarse return: with the smooth
    parts read at the first pass's spacing they lost what they found there (the relief's bumps
    to ``refine_curvature``, the figurine's smooth part to ``gng_curvature``, 4.6 points of the
    chair to ``paper``; ``docs/experiments.md``), so their sessions shoot the rows between
    wherever the first pass returned."""
    # The built-in classes themselves: a subclass may add a cue of its own.
    if type(rule) is RangeEdgesStrategy:
        return FillCues(rule.cue_params())
    if type(rule) is RefineEdgesStrategy or (
        type(rule) is RefineBandsStrategy and not rule.curvature
    ):
        return FillCues(rule.cue_params(), rule.max_scale)
    return None


def first_pass_cells(
    window: ScanWindow, column_step_deg: float, first: ScanCloud, cues: FillCues
) -> BoolArray:
    """The first pass's cue cells, widened along its rows, on ``window``'s coarse grid: a
    (rows, columns) mask over every row of ``window`` (rows the first pass does not shoot are
    all False), columns every ``column_step_deg`` from its lowest pan.

    ``first`` is the first pass as shot (its poses as reported, NaN range for a miss, its
    points as the session computes them: beam offset included); its rows may be shot at
    ``window.pan_step_deg``, finer than the columns.
    """
    k = column_ratio(window, column_step_deg)
    n_cols = (window.n_cols - 1) // k + 1
    cells = np.zeros((window.n_rows, n_cols), dtype=bool)
    if not (np.isfinite(first.pan_deg).all() and np.isfinite(first.tilt_deg).all()):
        raise ValueError("the first pass has shots with NaN or infinite poses")
    if first.pan_deg.size == 0:
        return cells
    rows = dataclasses.replace(
        first, step_deg=window.pan_step_deg, tilt_step_deg=2 * window.tilt_step_deg
    )
    grid = rows.every_nth_column(k, window.pan_min_deg) if k > 1 else rows
    image = range_image(grid)
    if 0 in image.shape:
        return cells
    found = range_cues(image, cues.params)
    share = dataclasses.replace(cues.params, crease_deg=CREASE_SHARE * cues.params.crease_deg)
    creases, _ = scaled_crease_cells(image, share, cues.max_scale)
    flagged = found.silhouette | found.depth_step | creases
    if k > 1:
        flagged |= thin_cells(image, rows, cues.params.jump_factor)
    flagged |= interior_misses(image.hit, image.measured)
    grown = flagged.copy()
    for d in range(1, cues.grow_columns + 1):
        grown |= neighbour(flagged, 0, d, False) | neighbour(flagged, 0, -d, False)
    row0 = round((image.tilt0_deg - window.tilt_min_deg) / window.tilt_step_deg)
    col0 = round((image.pan0_deg - window.pan_min_deg) / column_step_deg)
    h, w = image.shape
    r = row0 + 2 * np.arange(h)
    c = col0 + np.arange(w)
    keep_r = (r >= 0) & (r < window.n_rows)
    keep_c = (c >= 0) & (c < n_cols)
    sub = np.ix_(r[keep_r], c[keep_c])
    cells[sub] = grown[np.ix_(keep_r, keep_c)]
    return cells


def cue_rows(
    window: ScanWindow, column_step_deg: float, first: ScanCloud, cues: FillCues
) -> list[ScanWindow]:
    """The second pass's wanted rows: for each row between two first-pass rows, a single-row
    window over each run of coarse columns where either neighbour holds a cue cell
    (:func:`first_pass_cells`), at the window's pan step; in row order, then pan order.

    Raises
    ------
    ValueError
        If ``column_step_deg`` is not a whole multiple of the window's pan step, or a shot's
        pose is not finite.
    """
    cells = first_pass_cells(window, column_step_deg, first, cues)
    out: list[ScanWindow] = []
    for r in range(1, window.n_rows, 2):
        want = cells[r - 1] | (cells[r + 1] if r + 1 < window.n_rows else False)
        cols = np.flatnonzero(want)
        if cols.size == 0:
            continue
        cuts = np.flatnonzero(np.diff(cols) > 1)
        for lo, hi in zip(cols[np.r_[0, cuts + 1]], cols[np.r_[cuts, cols.size - 1]], strict=True):
            out.append(row_between(window, r, int(lo), int(hi), column_step_deg))
    return out
