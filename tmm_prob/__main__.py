"""``python -m tmm_prob`` runs the ``tmm-prob`` command."""

import sys

from .cli import main

sys.exit(main())
