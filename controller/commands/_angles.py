"""The ``MIN:MAX`` angle ranges of the command line (``--pan``, ``--tilt``), parsed once."""

from __future__ import annotations


def min_max(text: str) -> tuple[float, float]:
    """``MIN:MAX`` as two numbers (degrees); ValueError unless it is exactly two numbers.

    Each command words its own error (argparse's for ``run``, a CliError for ``raster``).
    """
    low, high = (float(v) for v in text.split(":"))
    return low, high
