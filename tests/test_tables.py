"""Tests of zptlib/evaluation/tables.py: a table is written as the Markdown and the CSV it holds."""

from __future__ import annotations

import csv

from zptlib.evaluation.tables import Column, Table, fixed, percent


def test_table_writes_markdown_and_csv(tmp_path):
    t = Table("toy", "Toy", ["intro"], [Column("set", "set"), Column("pmd_cm", "PMD", lambda x: f"{x:.2f}")],
              [{"set": "a", "pmd_cm": 1.234}, {"set": "b", "pmd_cm": None}], ["outro"])  # fmt: skip
    md, cs = t.write(tmp_path)
    assert "| a | 1.23 |" in md.read_text() and "| b | - |" in md.read_text()
    rows = list(csv.DictReader(cs.open()))
    assert rows == [{"set": "a", "pmd_cm": "1.234"}, {"set": "b", "pmd_cm": ""}]


def test_formats():
    assert fixed(2)(1.005) in ("1.00", "1.01") and fixed(0)(2.6) == "3"
    assert percent(0.8123) == "81.2%"
