"""``ContextManagedDriver``: the ``with`` behaviour every driver shares (drivers/lifecycle.py)."""

from __future__ import annotations

import pytest

from drivers.lifecycle import ContextManagedDriver


class RecordingDriver(ContextManagedDriver):
    """A driver reduced to its lifecycle, as a third-party driver would mix it in."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self._open = False

    @property
    def is_open(self) -> bool:
        return self._open

    def open(self) -> None:
        self.calls.append("open")
        self._open = True

    def safe_stop(self) -> None:
        self.calls.append("safe_stop")

    def close(self) -> None:
        self.calls.append("close")
        self._open = False


def test_with_opens_then_stops_safely_and_closes() -> None:
    driver = RecordingDriver()
    with driver as entered:
        assert entered is driver
        assert driver.calls == ["open"]
    assert driver.calls == ["open", "safe_stop", "close"]


def test_an_open_driver_is_not_opened_again() -> None:
    driver = RecordingDriver()
    driver.open()
    with driver:
        pass
    assert driver.calls == ["open", "safe_stop", "close"]


def test_an_error_in_the_block_still_makes_the_head_safe_and_propagates() -> None:
    driver = RecordingDriver()
    with pytest.raises(RuntimeError, match="scan failed"), driver:
        raise RuntimeError("scan failed")
    assert driver.calls == ["open", "safe_stop", "close"]


def test_the_in_tree_composite_driver_uses_it() -> None:
    from drivers.composite import CompositeScannerDriver
    from drivers.interface import ScannerDriver

    assert issubclass(CompositeScannerDriver, ContextManagedDriver)
    driver = CompositeScannerDriver("loop://", rangefinder="loop://")
    assert isinstance(driver, ScannerDriver)
    assert not driver.is_open
