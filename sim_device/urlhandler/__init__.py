"""pyserial URL handlers of the emulator: ``scansim://`` runs an emulated head in-process."""

from __future__ import annotations

PACKAGE = "sim_device.urlhandler"


def register_url_handler() -> None:
    """Make ``serial.serial_for_url("scansim://...")`` open an in-process emulated head.

    Idempotent: the package is added to ``serial.protocol_handler_packages`` once.
    """
    import serial

    if PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(PACKAGE)
