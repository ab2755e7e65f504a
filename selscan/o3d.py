"""The one place the project imports Open3D.

Open3D's pybind module links against ``libusb-1.0.so.0`` at import time, and a fresh machine
has no system libusb. The ``libusb-package`` wheel ships the library, so before importing
open3d we look for a system copy and, when there is none, load the wheel's copy with
``RTLD_GLOBAL`` so the dynamic loader resolves open3d's dependency against it. That keeps
``pip install`` the whole set-up. Import open3d only through :func:`open3d`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
from types import ModuleType

_SYSTEM_LIBUSB = "libusb-1.0.so.0"


def _system_libusb_loads() -> bool:
    try:
        ctypes.CDLL(_SYSTEM_LIBUSB, mode=ctypes.RTLD_GLOBAL)
    except OSError:
        return False
    return True


def preload_libusb() -> str | None:
    """Make ``libusb-1.0`` resolvable for open3d; return the path loaded from the wheel.

    Returns ``None`` when the system already provides the library.

    Raises
    ------
    ImportError
        Neither the system nor the ``libusb-package`` wheel provides libusb.
    """
    if _system_libusb_loads():
        return None
    try:
        import libusb_package
    except ImportError as err:  # pragma: no cover - it is a hard dependency
        raise ImportError(
            "open3d needs libusb-1.0 and neither the system nor the libusb-package wheel has it; "
            "run `pip install libusb-package`"
        ) from err
    path = libusb_package.get_library_path()
    if path is None:
        raise ImportError("libusb-package has no libusb build for this platform")
    ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    return str(path)


@functools.cache
def open3d() -> ModuleType:
    """Import and return the ``open3d`` module, preloading libusb first when needed."""
    preload_libusb()
    import open3d as o3d

    return o3d
