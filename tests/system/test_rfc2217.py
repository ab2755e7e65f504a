"""The serial driver over ``rfc2217://``: a terminal server's protocol, on a real TCP socket.

The emulated head serves a pty; :mod:`rfc2217_bridge` (pyserial's ``PortManager`` in a
thread) puts it on 127.0.0.1 as an RFC 2217 server, and the driver is built by name from the
URL, as ``selscan --device rfc2217://HOST:PORT`` builds it. The pty server hears the host
only when the pty's baud rate is the head's, so a link-baud switch that RFC 2217 did not
carry to the far port would fail the raster.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from emulator_fixtures import emulator
from rfc2217_bridge import Rfc2217Bridge
from test_driver_on_emulator import scan, window_on

from drivers.interface import SampleBlock
from drivers.registry import create_driver
from selscan.windows import ScanWindow

pytestmark = [
    pytest.mark.pty,
    # pyserial 3.5's rfc2217 client names its reader thread with the old Thread API.
    pytest.mark.filterwarnings("ignore:setDaemon\\(\\) is deprecated:DeprecationWarning"),
    pytest.mark.filterwarnings("ignore:setName\\(\\) is deprecated:DeprecationWarning"),
]

SCENE = "figurine"


@pytest.fixture
def bridge() -> Iterator[Rfc2217Bridge]:
    with emulator("pty", SCENE) as emu, Rfc2217Bridge(emu.url) as running:
        yield running


@pytest.fixture(scope="module")
def window() -> ScanWindow:
    return window_on(SCENE, half_deg=1.0, step_deg=0.25)


@pytest.fixture(scope="module")
def expected(window: ScanWindow) -> list[SampleBlock]:
    """The same raster from the in-process emulator (noise off, so it is reproducible)."""
    with emulator("scansim", SCENE) as reference:
        blocks, _ = scan(reference.url, window)
    return blocks


def _raster_over(url: str, window: ScanWindow, **options: object) -> tuple[str, list[SampleBlock]]:
    driver = create_driver("serial", url, dict(options))
    with driver:
        model = driver.identify().model
        blocks = list(driver.raster(window))
    return model, blocks


def _assert_same(got: list[SampleBlock], expected: list[SampleBlock]) -> None:
    assert len(got) == len(expected)
    for a, b in zip(expected, got, strict=True):
        assert np.array_equal(a.row, b.row)
        assert np.array_equal(a.pan_deg, b.pan_deg)
        assert np.array_equal(a.tilt_deg, b.tilt_deg)
        assert np.array_equal(a.range_m, b.range_m, equal_nan=True)
        assert np.array_equal(a.flags, b.flags)


def test_bridge_url_is_rfc2217_on_loopback(bridge: Rfc2217Bridge) -> None:
    assert bridge.url.startswith("rfc2217://127.0.0.1:")
    assert int(bridge.url.rsplit(":", 1)[1]) > 0


def test_raster_over_rfc2217_equals_the_in_process_raster(
    bridge: Rfc2217Bridge, window: ScanWindow, expected: list[SampleBlock]
) -> None:
    model, got = _raster_over(bridge.url, window)
    assert model == "SELSCAN-H1"
    assert sum(len(b) for b in got) == window.n_points
    assert np.isfinite(np.concatenate([b.range_m for b in got])).any()
    _assert_same(got, expected)


def test_link_baud_switch_travels_over_rfc2217(
    bridge: Rfc2217Bridge, window: ScanWindow, expected: list[SampleBlock]
) -> None:
    """``link_baud`` sets the far port's rate by RFC 2217 SET-BAUDRATE; the head follows."""
    _, got = _raster_over(bridge.url, window, link_baud=921600)
    _assert_same(got, expected)


def test_a_second_session_reconnects_through_the_bridge(
    bridge: Rfc2217Bridge, window: ScanWindow, expected: list[SampleBlock]
) -> None:
    """Closing the driver ends its RFC 2217 connection; the next one is served afresh."""
    for _ in range(2):
        _, got = _raster_over(bridge.url, window)
        _assert_same(got, expected)
    assert bridge.clients_served >= 1
