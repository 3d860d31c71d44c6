"""``python -m mmphase`` runs the command line."""

import sys

from mmphase.cli import main

sys.exit(main())
