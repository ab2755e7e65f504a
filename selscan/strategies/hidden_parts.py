"""Hidden parts: what the probe columns found between two coarse rows, as cells to rescan.

The probe columns (:mod:`selscan.gap_probes`) sweep the tilt at the fine step through the gaps
of the coarse rows. A probe return that lies between two rows, at a column where neither row
returned, belongs to a part no row crossed (a rung, a rail, a wire along the rows): no cue of
the coarse grid can see it. Its nearer row's run of missed cells through that column is
flagged, so the part is rescanned along the gap; with the rule's margin the windows reach the
return's side of the row.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from selscan.scan_cloud import ScanCloud
from selscan.strategies.range_image import RangeImage

BoolArray = npt.NDArray[np.bool_]

ON_ROW = 0.15
"""A probe return within this many rows of a coarse row is the row's to see, not hidden."""


def hidden_cells(image: RangeImage, probes: ScanCloud) -> BoolArray:
    """The cells of ``image`` (the coarse grid) to rescan for the hidden parts ``probes`` hit.

    A probe return more than :data:`ON_ROW` rows from a row, at a column where neither row
    around it returned, is hidden. The nearer of those two rows that was measured at that
    column has its run of missed cells through the column flagged (with a margin of half a
    coarse step its windows then reach the return, at most one row away).
    """
    out = np.zeros(image.shape, dtype=bool)
    h, w = image.shape
    if h == 0 or w == 0 or probes.pan_deg.size == 0:
        return out
    measured, hit = image.measured, image.hit
    u = (probes.tilt_deg - image.tilt0_deg) / image.tilt_step_deg
    c = np.rint((probes.pan_deg - image.pan0_deg) / image.pan_step_deg)
    keep = probes.valid & np.isfinite(u) & np.isfinite(c)
    keep &= np.abs(u - np.rint(u)) > ON_ROW
    keep &= (c >= 0) & (c < w) & (u > -1) & (u < h)
    for ui, ci in zip(u[keep], c[keep].astype(np.int64), strict=True):
        around = [r for r in (int(np.floor(ui)), int(np.floor(ui)) + 1) if 0 <= r < h]
        if any(hit[r, ci] for r in around):
            continue  # a row returned here: what the probe saw is the row's to see
        rows = [r for r in around if measured[r, ci]]  # a second pass leaves rows unmeasured
        if not rows:
            continue
        r = min(rows, key=lambda r: abs(r - ui))
        miss = measured[r] & ~hit[r]
        a = b = int(ci)
        while a > 0 and miss[a - 1]:
            a -= 1
        while b < w - 1 and miss[b + 1]:
            b += 1
        out[r, a : b + 1] = True
    return out
