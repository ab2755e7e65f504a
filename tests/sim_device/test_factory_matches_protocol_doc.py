"""The emulator's factory settings and the driver's assumptions are those docs/protocol.md states.

``sim_device.factory`` (the device) and ``drivers.protocol.HOST_ASSUMES`` (the host) are kept
apart so that one wrong value cannot move both; this test reads the values from the tables of
docs/protocol.md sections 1 and 2 (and the homing time of section 7) and checks each side, and
what the emulated head answers, against the document.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from drivers import protocol as p
from sim_device.device import EmulatedScanner
from sim_device.factory import FACTORY

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
NUMBER = r"-?\d+(?:\.\d+)?"


def _section(number: int) -> str:
    text = DOC.read_text(encoding="utf-8")
    match = re.search(rf"^## {number}\. .*?(?=^## )", text, flags=re.M | re.S)
    assert match, f"docs/protocol.md has no section {number}"
    return match.group(0)


def _table(number: int) -> dict[str, list[str]]:
    """First cell (markdown stripped) -> the other cells, for each row of the section's table."""
    rows = {}
    for line in _section(number).splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and not set(cells[0]) <= {"-", " "}:
            rows[cells[0].split(" (")[0]] = cells[1:]
    return rows


def _numbers(cell: str) -> list[float]:
    return [float(v) for v in re.findall(NUMBER, cell)]


@pytest.fixture(scope="module")
def documented() -> dict[str, float]:
    """The factory values as docs/protocol.md states them, by FactorySettings field name."""
    units = _table(2)
    value = {row: cells[1] for row, cells in units.items()}  # the "power-up / DF value" column
    pan_lim, tilt_lim = _numbers(value["pan limits"]), _numbers(value["tilt limits"])
    hard = _numbers(value["hard stops"])
    bounds = _numbers(value["speed bounds"])
    bound_range = _numbers(units["speed bounds"][2])
    accel_range = _numbers(units["acceleration"][2])
    resolution = _numbers(value["pan and tilt resolution"])[0]
    homing = re.search(rf"homing is done \(about ({NUMBER}) s", _section(7))
    assert homing, "section 7 no longer states the homing time"
    baud = re.search(r"\| default baud \| (\d+)", _section(1))
    assert baud, "section 1 no longer states the default baud rate"
    return {
        "pan_resolution_arcsec": resolution,
        "tilt_resolution_arcsec": resolution,
        "pan_min_pos": pan_lim[0],
        "pan_max_pos": pan_lim[1],
        "tilt_min_pos": tilt_lim[0],
        "tilt_max_pos": tilt_lim[1],
        "pan_hard_min_pos": hard[0],
        "pan_hard_max_pos": hard[1],
        "tilt_hard_min_pos": hard[2],
        "tilt_hard_max_pos": hard[3],
        "speed_pos_s": _numbers(value["speed"])[0],
        "accel_pos_s2": _numbers(value["acceleration"])[0],
        "base_speed_pos_s": _numbers(value["base speed"])[0],
        "speed_lower_pos_s": bounds[0],
        "speed_upper_pos_s": bounds[1],
        "speed_bound_max_pos_s": bound_range[1],
        "accel_max_pos_s2": accel_range[1],
        "baud": float(baud.group(1)),
        "measure_s": _numbers(value["measurement time"])[0],
        "settle_s": _numbers(value["settle time"])[0],
        "homing_s": float(homing.group(1)),
    }


def test_every_factory_setting_is_the_documented_value(documented: dict[str, float]) -> None:
    factory = {name: float(getattr(FACTORY, name)) for name in documented}
    assert factory == documented
    assert set(documented) == set(vars(FACTORY)), "a factory setting is missing from the test"


def test_the_host_assumes_only_documented_values(documented: dict[str, float]) -> None:
    for name, assumed in vars(p.HOST_ASSUMES).items():
        assert float(assumed) == documented[name], name


@pytest.mark.parametrize(
    ("command", "field"),
    [
        ("PR", "pan_resolution_arcsec"),
        ("TR", "tilt_resolution_arcsec"),
        ("PN", "pan_min_pos"),
        ("PX", "pan_max_pos"),
        ("TN", "tilt_min_pos"),
        ("TX", "tilt_max_pos"),
        ("PS", "speed_pos_s"),
        ("TS", "speed_pos_s"),
        ("PA", "accel_pos_s2"),
        ("PU", "speed_upper_pos_s"),
        ("PL", "speed_lower_pos_s"),
        ("PB", "base_speed_pos_s"),
        ("TB", "base_speed_pos_s"),
    ],
)
def test_the_head_answers_the_documented_value(
    documented: dict[str, float], command: str, field: str
) -> None:
    head = EmulatedScanner(None)
    head.take_boot_output()
    reply = b"".join(head.receive(f"{command} ".encode())).decode().strip()
    assert reply.startswith("* "), reply
    assert float(reply[2:]) == documented[field]
