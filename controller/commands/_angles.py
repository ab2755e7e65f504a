"""The ``MIN:MAX`` angle ranges of the command line (``--pan``, ``--tilt``), parsed once."""

from __future__ import annotations

import re
from collections.abc import Sequence

RANGE_FLAGS = ("--pan", "--tilt")
# A MIN:MAX whose MIN is negative: argparse would take "-22:24" for an option.
_NEGATIVE_RANGE = re.compile(r"^-\d*\.?\d+(e-?\d+)?:")


def min_max(text: str) -> tuple[float, float]:
    """``MIN:MAX`` as two numbers (degrees); ValueError unless it is exactly two numbers.

    Each command words its own error (argparse's for ``run``, a CliError for ``raster``).
    """
    low, high = (float(v) for v in text.split(":"))
    return low, high


def join_negative_ranges(argv: Sequence[str]) -> list[str]:
    """``--pan -22:24`` as ``--pan=-22:24``, so that a space works as well as ``=``.

    argparse reads an argument that starts with ``-`` and is not a plain negative number as an
    option, and fails with "expected one argument"; only the word right after a range flag that
    looks like a negative ``MIN:MAX`` is joined to it.
    """
    joined: list[str] = []
    for word in argv:
        if joined and joined[-1] in RANGE_FLAGS and _NEGATIVE_RANGE.match(word):
            joined[-1] = f"{joined[-1]}={word}"
        else:
            joined.append(word)
    return joined
