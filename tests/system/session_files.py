"""Checks that every file of a session directory is whole (after a crash, say)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from selscan.cloud_io import read_cloud


def is_temp(path: Path) -> bool:
    """A writer's temporary file (``.<name>.<random>.tmp``): never read as data."""
    return path.name.startswith(".") and path.name.endswith(".tmp")


def check_session_files(root: Path) -> dict[str, int]:
    """Parse every file under ``root``; raise AssertionError naming the first torn one.

    Every JSON file and JSONL line must parse, every PLY, npz and npy must load whole.
    Temporary files may be left by a kill, but only under a temp name that readers skip.
    Returns how many files of each kind were checked.
    """
    counts: dict[str, int] = {}
    for path in sorted(root.rglob("*")):
        if path.is_dir() or path.name == ".lock":
            continue
        if is_temp(path):
            kind = "tmp"
        elif path.name.startswith("events.jsonl.torn-"):
            kind = "torn"  # the bytes of a torn last event line, kept aside by a resume
        elif path.suffix == ".json":
            kind = "json"
            obj = json.loads(path.read_text())
            assert isinstance(obj, dict), f"{path}: not a JSON object"
        elif path.suffix == ".jsonl":
            kind = "jsonl"
            text = path.read_text()
            assert text == "" or text.endswith("\n"), f"{path}: a torn last line"
            for n, line in enumerate(text.splitlines(), 1):
                assert isinstance(json.loads(line), dict), f"{path}:{n}: not an object"
        elif path.suffix == ".ply":
            kind = "ply"
            cloud = read_cloud(path)
            assert np.isfinite(cloud.points).all(), f"{path}: non-finite points"
        elif path.suffix == ".npz":
            kind = "npz"
            with np.load(path) as data:
                for key in data.files:
                    np.asarray(data[key])  # decompress every member: a torn zip raises
        elif path.suffix == ".npy":
            kind = "npy"
            np.load(path)
        else:
            raise AssertionError(f"{path}: a file of unknown kind in the session")
        counts[kind] = counts.get(kind, 0) + 1
    return counts
