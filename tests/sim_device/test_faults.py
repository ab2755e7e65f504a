"""Fault injection: each fault on its own, reproducible by seed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_device.device import FAULTABLE_COMMANDS
from sim_device.faults import (
    FaultConfig,
    FaultInjector,
    check_command_names,
    parse_byte_counts,
    parse_fail_command,
)

UNITS = [bytes([i % 251]) * 40 for i in range(500)]


def test_no_faults_pass_everything_through() -> None:
    data, drop = FaultInjector().filter(UNITS)
    assert data == b"".join(UNITS)
    assert not drop


def test_corruption_rate_and_reproducibility() -> None:
    config = FaultConfig(seed=3, corrupt_p=0.05)
    first, _ = FaultInjector(config).filter(UNITS)
    second, _ = FaultInjector(config).filter(UNITS)
    assert first == second
    clean = np.frombuffer(b"".join(UNITS), dtype=np.uint8)
    garbled = np.frombuffer(first, dtype=np.uint8)
    assert garbled.size == clean.size
    rate = float(np.mean(garbled != clean))
    assert 0.04 < rate < 0.06
    other, _ = FaultInjector(FaultConfig(seed=4, corrupt_p=0.05)).filter(UNITS)
    assert other != first


def test_drop_removes_whole_units() -> None:
    data, _ = FaultInjector(FaultConfig(seed=1, drop_p=0.2)).filter(UNITS)
    assert len(data) % 40 == 0
    kept = len(data) // 40
    assert 350 < kept < 450
    # Whatever survives is intact and in order.
    chunks = [data[i : i + 40] for i in range(0, len(data), 40)]
    assert all(len(set(c)) == 1 for c in chunks)


def test_faults_draw_from_separate_streams() -> None:
    drop_only, _ = FaultInjector(FaultConfig(seed=5, drop_p=0.3)).filter(UNITS)
    both = FaultInjector(FaultConfig(seed=5, drop_p=0.3, corrupt_p=0.0001))
    data, _ = both.filter(UNITS)
    assert len(data) == len(drop_only)


def test_link_drop_per_connection() -> None:
    faults = FaultInjector(FaultConfig(link_drop_after_bytes=(100, 30)))
    faults.new_connection()
    data, drop = faults.filter([b"x" * 60])
    assert (len(data), drop) == (60, False)
    data, drop = faults.filter([b"y" * 60])
    assert (len(data), drop) == (40, True)
    faults.new_connection()
    data, drop = faults.filter([b"z" * 60])
    assert (len(data), drop) == (30, True)
    faults.new_connection()
    data, drop = faults.filter([b"w" * 1000])
    assert (len(data), drop) == (1000, False)


def test_fail_command_counts_down() -> None:
    faults = FaultInjector(FaultConfig(fail_commands={"PP": 2.0, "$LM": math.inf}))
    assert [faults.fails("PP") for _ in range(3)] == [True, True, False]
    assert all(faults.fails("$lm") for _ in range(10))
    assert not faults.fails("TP")


def test_power_cycle_once() -> None:
    faults = FaultInjector(FaultConfig(power_cycle_after_s=2.0))
    assert not faults.power_cycle_due(1.9)
    assert faults.power_cycle_due(2.0)
    assert not faults.power_cycle_due(5.0)


@pytest.mark.parametrize(("spec", "expected"), [("PP", ("PP", math.inf)), ("$lm:3", ("$LM", 3.0))])
def test_parse_fail_command(spec: str, expected: tuple[str, float]) -> None:
    assert parse_fail_command(spec) == expected


@pytest.mark.parametrize("spec", ["", ":2", "PP:x", "PP:0"])
def test_parse_fail_command_rejects(spec: str) -> None:
    with pytest.raises(ValueError, match="--fail-command"):
        parse_fail_command(spec)


def test_parse_byte_counts() -> None:
    assert parse_byte_counts(["100,200", "300"]) == (100, 200, 300)
    with pytest.raises(ValueError, match="whole number"):
        parse_byte_counts(["1e3"])


@pytest.mark.parametrize(
    "kwargs",
    [{"corrupt_p": 1.5}, {"drop_p": -0.1}, {"delay_ms": -1}, {"power_cycle_after_s": 0}],
)
def test_config_rejects_bad_values(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="must"):
        FaultConfig(**kwargs)  # type: ignore[arg-type]


def test_fail_command_names_are_checked() -> None:
    check_command_names(["PP", "$LM", "$RS", "@", "A"], FAULTABLE_COMMANDS)
    with pytest.raises(ValueError, match=r"did you mean \$LM"):
        check_command_names(["LM"], FAULTABLE_COMMANDS)
    with pytest.raises(ValueError, match="not a command"):
        check_command_names(["XYZ"], FAULTABLE_COMMANDS)
