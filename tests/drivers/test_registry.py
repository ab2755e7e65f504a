"""The driver registry: entry points, import paths, options."""

from __future__ import annotations

import pytest

from drivers.registry import (
    UnknownDriverError,
    available_drivers,
    create_driver,
    load_factory,
    parse_option,
)
from drivers.serial_driver import SerialScannerDriver


def test_serial_driver_is_registered_by_entry_point() -> None:
    assert "serial" in available_drivers()
    assert load_factory("serial") is SerialScannerDriver


def test_create_driver_passes_url_and_options() -> None:
    driver = create_driver("serial", "loop://", {"retries": 5, "beam_offset_m": [0, 0, 0.1]})
    assert isinstance(driver, SerialScannerDriver)
    assert driver.retries == 5
    assert driver.beam_offset_m == (0.0, 0.0, 0.1)


def test_import_path_names_a_driver_without_an_entry_point() -> None:
    assert load_factory("drivers.serial_driver:SerialScannerDriver") is SerialScannerDriver


def test_unknown_driver_lists_the_installed_ones() -> None:
    with pytest.raises(UnknownDriverError, match=r"installed: .*serial"):
        load_factory("nonesuch")
    with pytest.raises(UnknownDriverError, match="cannot import"):
        load_factory("no.such.module:Driver")


def test_bad_options_name_the_driver() -> None:
    with pytest.raises(ValueError, match="'serial' does not accept the options \\['colour'\\]"):
        create_driver("serial", "loop://", {"colour": "red"})


def test_not_a_driver_is_refused() -> None:
    with pytest.raises(ValueError, match="did not return a ScannerDriver"):
        create_driver("builtins:str", "loop://")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("retries=3", ("retries", 3)),
        ("beam-offset-m=[0,0,0.05]", ("beam_offset_m", [0, 0, 0.05])),
        ("rangefinder=socket://127.0.0.1:5", ("rangefinder", "socket://127.0.0.1:5")),
    ],
)
def test_parse_option(text: str, expected: tuple[str, object]) -> None:
    assert parse_option(text) == expected


def test_parse_option_rejects_a_bare_word() -> None:
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_option("verbose")
