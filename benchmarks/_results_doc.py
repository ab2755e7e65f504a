"""Shared by the benchmarks that write their own section of docs/results.md.

Each such script owns one ``## `` section: it replaces that section's body (or appends the
section) and leaves every other section, written by other scripts or by hand, untouched.
"""

from __future__ import annotations

import re
from pathlib import Path


def replace_section(results: Path, heading: str, body: str) -> None:
    """Replace (or append) the section ``heading`` of ``results``, leaving the rest alone.

    Parameters
    ----------
    results
        The markdown file (docs/results.md); created with a ``# Results`` title if missing.
    heading
        The section's whole heading line, e.g. ``"## Table 1: GNG vs NG map size"``.
    body
        The new text under the heading; it runs up to the next ``## `` heading.
    """
    text = results.read_text() if results.exists() else "# Results\n"
    section = f"{heading}\n\n{body.strip()}\n"
    pattern = re.compile(rf"^{re.escape(heading)}\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(text):
        text = pattern.sub(lambda _: section + "\n", text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    results.write_text(text.rstrip("\n") + "\n")
