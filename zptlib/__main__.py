"""``python -m zptlib``: the command line (:mod:`zptlib.pipeline.cli`)."""

from zptlib.pipeline.cli import run

run()
