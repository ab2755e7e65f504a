"""Find scanner drivers by name: the ``selscan.drivers`` entry-point group.

A distribution adds a driver without touching selscan by declaring, in its ``pyproject.toml``::

    [project.entry-points."selscan.drivers"]
    mylidar = "mylidar.driver:MyLidarDriver"

The entry point names a callable ``factory(url, **options)`` that returns an object satisfying
:class:`drivers.interface.ScannerDriver` (a class whose constructor takes the URL is such a
callable). Installing a distribution is how a driver is trusted.

A name of the form ``package.module:Class`` imports that class directly, for drivers that are not
installed as distributions. Since the name comes from a config file or a command line, that is
refused unless the caller opts in (``[driver] allow_import_path = true``, ``--allow-import-path``),
and even then the object must be a class with the driver interface's methods before it is
called: ``os:system`` would otherwise run the URL as a shell command. See ``docs/drivers.md``.
"""

from __future__ import annotations

import importlib
import json
import math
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


def _installed() -> str:
    return ", ".join(sorted(available_drivers())) or "none"


def is_import_path(name: str) -> bool:
    """True for a ``package.module:Class`` name (entry-point names hold no colon)."""
    return ":" in name


def check_driver_name(name: str, *, allow_import_path: bool = False) -> None:
    """Refuse a name that is neither an installed driver nor an allowed import path.

    Cheap (nothing is imported for an entry-point name), so a config check can call it.

    Raises
    ------
    UnknownDriverError
        Naming the installed drivers and, for an import path, the opt-in it needs.
    """
    if name in available_drivers():
        return
    if not is_import_path(name):
        raise UnknownDriverError(
            f"no scanner driver named {name!r} (installed: {_installed()}); install the "
            "distribution that provides it"
        )
    if not allow_import_path:
        raise UnknownDriverError(
            f"driver {name!r} is an import path, not an installed driver (installed: "
            f"{_installed()}); an import path runs code named by the config, so it is refused "
            "unless you trust the config and set [driver] allow_import_path = true "
            "(selscan raster: --allow-import-path)"
        )


def _import_driver_class(name: str) -> DriverFactory:
    module_name, _, attribute = name.partition(":")
    try:
        target: object = importlib.import_module(module_name)
        for part in attribute.split("."):
            target = getattr(target, part)
    except (ImportError, AttributeError, ValueError) as err:
        raise UnknownDriverError(f"cannot import driver {name!r}: {err}") from err
    # Checked before anything is called: only a class with the interface's methods is built.
    if not isinstance(target, type) or not issubclass(target, ScannerDriver):
        kind = "a class" if isinstance(target, type) else type(target).__name__
        raise UnknownDriverError(
            f"driver {name!r} is {kind} without the methods of drivers.interface.ScannerDriver; "
            "an import path must name a driver class"
        )
    return cast(DriverFactory, target)


def load_factory(name: str, *, allow_import_path: bool = False) -> DriverFactory:
    """The factory registered as ``name`` (or, when allowed, the class at ``module:Class``).

    Raises
    ------
    UnknownDriverError
        If there is no such driver (the message names the installed ones), the name is an
        import path that is not allowed, or it names something other than a driver class.
    """
    check_driver_name(name, allow_import_path=allow_import_path)
    drivers = available_drivers()
    if name not in drivers:
        return _import_driver_class(name)
    try:
        return cast(DriverFactory, drivers[name].load())
    except (ImportError, AttributeError) as err:
        raise UnknownDriverError(f"driver {name!r} is registered but fails to load: {err}") from err


def create_driver(
    name: str,
    url: str,
    options: Mapping[str, object] | None = None,
    *,
    allow_import_path: bool = False,
) -> ScannerDriver:
    """Build (not open) the driver ``name`` for ``url`` with keyword ``options``.

    ``allow_import_path`` lets ``name`` be ``package.module:Class`` (see the module docstring).

    Raises
    ------
    UnknownDriverError
        For an unknown name, or an import path that is refused.
    ValueError
        If the driver rejects the options (the message names the driver and the options).
    """
    factory = load_factory(name, allow_import_path=allow_import_path)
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
    A non-finite number (``nan``, ``inf``, JSON's ``NaN``) is refused: no driver option means
    it, and as a string it would reach the device and fail there, as a device error.

    Raises
    ------
    ValueError
        For text that is not ``KEY=VALUE`` or a value that is not a finite number.
    """
    key, sep, raw = text.partition("=")
    key = key.strip().replace("-", "_")
    if not sep or not key.isidentifier():
        raise ValueError(f"driver option {text!r} is not KEY=VALUE")
    try:
        value: object = json.loads(raw, parse_constant=_non_finite(text))
    except json.JSONDecodeError:
        value = raw
        if _is_non_finite_number(raw):
            _non_finite(text)(raw)
    items = value if isinstance(value, list) else [value]
    if any(isinstance(v, float) and not math.isfinite(v) for v in items):  # 1e999 is inf
        _non_finite(text)(raw)
    return key, value


def _is_non_finite_number(raw: str) -> bool:
    try:
        return not math.isfinite(float(raw))
    except ValueError:
        return False


def _non_finite(text: str) -> Callable[[str], object]:
    def refuse(constant: str) -> object:
        raise ValueError(
            f"driver option {text!r}: {constant} is not a finite number; give a number "
            "such as 115200"
        )

    return refuse
