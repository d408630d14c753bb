"""``python -m smallobs_lite`` — the command-line interface (see :mod:`smallobs_lite.cli`)."""

import sys

from .cli import main

sys.exit(main())
