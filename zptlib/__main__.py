"""``python -m zptlib``: the command line (:mod:`zptlib.cli`)."""

import sys

from zptlib.cli import main

sys.exit(main())
