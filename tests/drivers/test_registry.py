"""The driver registry: entry points, import paths, options."""

from __future__ import annotations

from pathlib import Path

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


def test_import_path_names_a_driver_only_with_the_opt_in() -> None:
    name = "drivers.serial_driver:SerialScannerDriver"
    assert load_factory(name, allow_import_path=True) is SerialScannerDriver
    with pytest.raises(UnknownDriverError, match="is an import path, not an installed driver"):
        load_factory(name)
    with pytest.raises(UnknownDriverError, match="allow_import_path"):
        create_driver(name, "loop://")


def test_an_import_path_that_is_not_a_driver_class_is_never_called(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    for name in ("os:system", "subprocess:getoutput", "builtins:str", "drivers.registry:json"):
        with pytest.raises(UnknownDriverError, match="without the methods of"):
            create_driver(name, f"touch {marker}", allow_import_path=True)
    assert not marker.exists()


def test_unknown_driver_lists_the_installed_ones() -> None:
    with pytest.raises(UnknownDriverError, match=r"installed: .*serial"):
        load_factory("nonesuch")
    with pytest.raises(UnknownDriverError, match="cannot import"):
        load_factory("no.such.module:Driver", allow_import_path=True)


def test_bad_options_name_the_driver() -> None:
    with pytest.raises(ValueError, match="'serial' does not accept the options \\['colour'\\]"):
        create_driver("serial", "loop://", {"colour": "red"})


class _NotADriver:
    def __init__(self, url: str) -> None:
        self.url = url


def test_a_class_without_the_interface_is_refused() -> None:
    with pytest.raises(UnknownDriverError, match="is a class without the methods of"):
        load_factory(f"{__name__}:_NotADriver", allow_import_path=True)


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


@pytest.mark.parametrize("raw", ["nan", "NaN", "inf", "-Infinity", "1e999", "[1,NaN]"])
def test_parse_option_rejects_non_finite_numbers(raw: str) -> None:
    with pytest.raises(ValueError, match="is not a finite number"):
        parse_option(f"baudrate={raw}")


def test_parse_option_rejects_a_bare_word() -> None:
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_option("verbose")
