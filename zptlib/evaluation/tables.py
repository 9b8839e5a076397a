"""Result tables as values: rows under named columns, written as Markdown (to read) and CSV (to compare).

Every table of ``results/`` (:mod:`zptlib.evaluation.reproduce`, :mod:`zptlib.evaluation.paper_tables`) is a
:class:`Table`; the CSV has one row per line of the Markdown and its columns are named with their
units (``pmd_cm``), so two runs can be compared with a diff or pandas.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from zptlib import REPO_ROOT

__all__ = ["Column", "Table", "RESULTS", "fixed", "percent", "interval_text", "gap_text"]

#: Where ``make reproduce`` writes its tables and figures.
RESULTS = REPO_ROOT / "results"


@dataclass(frozen=True)
class Column:
    """One table column: the CSV name (with its unit), the Markdown header and the cell format.

    ``markdown`` / ``csv`` say where it appears: an interval's bounds are two numeric CSV columns
    and one text cell in the Markdown.
    """

    key: str
    header: str
    fmt: Callable[[object], str] = str
    markdown: bool = True
    csv: bool = True


@dataclass
class Table:
    """A result table: rows of values under named columns, with text above and below.

    Attributes
    ----------
    name : file stem under ``results/``.
    title : Markdown heading.
    intro : lines of text between the heading and the table.
    columns : the columns, in order.
    rows : one dict per row, keyed by ``Column.key`` (None prints as ``-``).
    outro : lines of text after the table.
    """

    name: str
    title: str
    intro: list[str]
    columns: list[Column]
    rows: list[dict] = field(default_factory=list)
    outro: list[str] = field(default_factory=list)

    def markdown(self) -> str:
        head = [f"# {self.title}", "", *self.intro, ""] if self.intro else [f"# {self.title}", ""]
        cols = [c for c in self.columns if c.markdown]
        lines = ["| " + " | ".join(c.header for c in cols) + " |", "|" + "---|" * len(cols)]
        for r in self.rows:
            cells = ["-" if r.get(c.key) is None else c.fmt(r[c.key]) for c in cols]
            lines.append("| " + " | ".join(cells) + " |")
        tail = ["", *self.outro] if self.outro else []
        return "\n".join(head + lines + tail + [""])

    def csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        cols = [c for c in self.columns if c.csv]
        w.writerow([c.key for c in cols])
        for r in self.rows:
            w.writerow(["" if r.get(c.key) is None else r[c.key] for c in cols])
        return buf.getvalue()

    def write(self, directory: Path = RESULTS) -> list[Path]:
        directory.mkdir(parents=True, exist_ok=True)
        out = [directory / f"{self.name}.md", directory / f"{self.name}.csv"]
        out[0].write_text(self.markdown())
        out[1].write_text(self.csv())
        return out


def fixed(digits: int) -> Callable[[object], str]:
    """Cell format with ``digits`` decimals."""
    return lambda x: f"{x:.{digits}f}"


def percent(x) -> str:
    """A fraction as a percentage with one decimal."""
    return f"{100 * x:.1f}%"


def interval_text(iv, digits: int, scale: float = 1.0) -> str:
    """``"[low, high]"`` of a :class:`~zptlib.evaluation.metrics.MeanInterval`, times ``scale``."""
    return f"[{scale * iv.low:.{digits}f}, {scale * iv.high:.{digits}f}]"


def gap_text(iv, digits: int, scale: float = 1.0) -> str:
    """A paired gap: ``"+mean [low, high]"``, with ``" (within spread)"`` when the interval holds 0."""
    mark = "" if iv.excludes(0.0) else " (within spread)"
    return f"{scale * iv.mean:+.{digits}f} {interval_text(iv, digits, scale)}{mark}"
