"""A cloud file's error, in the command line's words, for ``model`` and ``evaluate``."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from selscan.cloud_io import CloudFormatError

# selscan.cloud_io speaks to Python callers; the operator typed flags.
_LIBRARY_ADVICE = "pass drop_nonfinite=True (CLI: --drop-nonfinite)"
_CLI_ADVICE = "add --drop-nonfinite"


def cli_message(err: CloudFormatError) -> str:
    """``err``'s message with the library's keyword advice given as the flag."""
    return str(err).replace(_LIBRARY_ADVICE, _CLI_ADVICE)
