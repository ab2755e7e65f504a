"""``python -m controller`` runs the ``selscan`` CLI."""

import sys

from controller.cli import main

sys.exit(main())
