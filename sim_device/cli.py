"""``sim-device``: the emulated scanner head (not built yet)."""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``sim-device`` console script."""
    print("sim-device: not built yet", file=sys.stderr)
    return 2
