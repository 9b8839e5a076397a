"""``python -m zptlib``: the command line (:mod:`zptlib.pipeline.cli`)."""

import sys

from zptlib.pipeline.cli import main

sys.exit(main())
