"""``resumed``: the same ``$RS`` from another row, still validated like any RasterCommand."""

from __future__ import annotations

import dataclasses

import pytest

from drivers import protocol as p
from drivers.raster_stream import resumed

COMMAND = p.RasterCommand(-194, 194, 97, -97, 97, 97, p.RasterMode.SERPENTINE)


def test_resumed_changes_only_the_start_row() -> None:
    again = resumed(COMMAND, 2)
    assert again.start_row == 2
    assert dataclasses.replace(again, start_row=0) == COMMAND
    assert p.encode_command(again) == b"$RS-194,194,97,-97,97,97,2,2 "  # docs/protocol.md 11.1


def test_resuming_past_the_last_row_is_refused() -> None:
    with pytest.raises(p.CommandError, match=r"start row must be 0\.\.2"):
        resumed(COMMAND, 3)
