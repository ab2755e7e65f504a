"""Reading a written report.html back: its tags, and the points of its interactive 3D view."""

from __future__ import annotations

import base64
import json
import re
from html.parser import HTMLParser

import numpy as np

Attrs = list[tuple[str, str]]


class _Tags(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, Attrs]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, [(k, v or "") for k, v in attrs]))


def page_tags(page: str) -> list[tuple[str, Attrs]]:
    """Every start tag of the page with its attributes (script bodies are not parsed as tags)."""
    parser = _Tags()
    parser.feed(page)
    return parser.tags


def view_traces(page: str) -> list[dict]:
    """The data of the 3D view, as passed to ``Plotly.newPlot`` (one dict per trace)."""
    match = re.search(r'Plotly\.newPlot\(\s*"view3d",\s*', page)
    assert match, "no interactive 3D view in the page"
    traces, _ = json.JSONDecoder().raw_decode(page, match.end())
    return traces


def _array(value: dict | list) -> np.ndarray:
    if isinstance(value, dict):  # a typed array: {"dtype": "f4", "bdata": base64}
        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=np.dtype(value["dtype"]))
    return np.asarray(value)


def trace_points(trace: dict) -> np.ndarray:
    """(n, 3) the points one trace draws."""
    return np.stack([_array(trace[axis]) for axis in "xyz"], axis=1)
