"""Find scanner drivers by name: the ``selscan.drivers`` entry-point group.

A distribution adds a driver without touching selscan by declaring, in its ``pyproject.toml``::

    [project.entry-points."selscan.drivers"]
    mylidar = "mylidar.driver:MyLidarDriver"

The entry point names a callable ``factory(url, **options)`` that returns an object satisfying
:class:`drivers.interface.ScannerDriver` (a class whose constructor takes the URL is such a
callable). A name of the form ``package.module:attribute`` is imported directly, which serves
drivers that are not installed as distributions. See ``docs/drivers.md``.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable, Mapping
from importlib.metadata import EntryPoint, entry_points
from typing import cast

from drivers.interface import ScannerDriver

ENTRY_POINT_GROUP = "selscan.drivers"
DEFAULT_DRIVER = "serial"

DriverFactory = Callable[..., ScannerDriver]


class UnknownDriverError(LookupError, ValueError):
    """No driver of that name is installed; the message lists the ones that are."""


def available_drivers() -> dict[str, EntryPoint]:
    """Installed drivers by name."""
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def load_factory(name: str) -> DriverFactory:
    """The factory registered as ``name`` (or imported from ``module:attribute``).

    Raises
    ------
    UnknownDriverError
        If there is no such driver; the message names the installed ones.
    """
    if ":" in name:
        module_name, _, attribute = name.partition(":")
        try:
            target: object = importlib.import_module(module_name)
            for part in attribute.split("."):
                target = getattr(target, part)
        except (ImportError, AttributeError) as err:
            raise UnknownDriverError(f"cannot import driver {name!r}: {err}") from err
        return cast(DriverFactory, target)
    drivers = available_drivers()
    if name not in drivers:
        known = ", ".join(sorted(drivers)) or "none"
        raise UnknownDriverError(
            f"no scanner driver named {name!r} (installed: {known}); install the distribution "
            f"that provides it, or give its import path as 'package.module:Class'"
        )
    try:
        return cast(DriverFactory, drivers[name].load())
    except (ImportError, AttributeError) as err:
        raise UnknownDriverError(f"driver {name!r} is registered but fails to load: {err}") from err


def create_driver(
    name: str, url: str, options: Mapping[str, object] | None = None
) -> ScannerDriver:
    """Build (not open) the driver ``name`` for ``url`` with keyword ``options``.

    Raises
    ------
    UnknownDriverError
        For an unknown name.
    ValueError
        If the driver rejects the options (the message names the driver and the options).
    """
    factory = load_factory(name)
    kwargs = dict(options or {})
    try:
        driver = factory(url, **kwargs)
    except TypeError as err:
        raise ValueError(
            f"driver {name!r} does not accept the options {sorted(kwargs)}: {err}"
        ) from err
    if not isinstance(driver, ScannerDriver):
        raise ValueError(f"driver {name!r} did not return a ScannerDriver (got {driver!r})")
    return driver


def parse_option(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` from a command line; the value is read as JSON when it parses as JSON.

    ``retries=3`` gives an int, ``beam_offset_m=[0,0,0.05]`` a list, ``port=/dev/x`` a string.
    """
    key, sep, raw = text.partition("=")
    key = key.strip().replace("-", "_")
    if not sep or not key.isidentifier():
        raise ValueError(f"driver option {text!r} is not KEY=VALUE")
    try:
        value: object = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key, value
