"""``python -m sim_device``: the same as the ``sim-device`` command."""

from __future__ import annotations

import sys

from sim_device.cli import main

if __name__ == "__main__":
    sys.exit(main())
