"""Markdown tables that every renderer shows as tables: a pipe inside a cell is escaped (``final |e1|``)
and every row has the header's number of cells.

>>> print("\\n".join(table(["law", "final |e1| [m]"], [["geometric", "1e-08"]])))
| law | final \\|e1\\| [m] |
|---|---|
| geometric | 1e-08 |
>>> cells("| a \\\\| b | c |")
['a \\\\| b', 'c']
"""
from __future__ import annotations

import re
from collections.abc import Sequence

__all__ = ["table", "cell", "cells"]


def cell(text: object) -> str:
    """One cell: its text on one line, each ``|`` escaped."""
    return " ".join(str(text).split()).replace("|", r"\|")


def table(header: Sequence[object], rows: Sequence[Sequence[object]]) -> list[str]:
    """The lines of a table; a row with another number of cells than ``header`` is a ``ValueError``."""
    n = len(header)
    for row in rows:
        if len(row) != n:
            raise ValueError(f"a table row has {len(row)} cells, its header {n}: {list(row)!r}")
    return ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * n,
            *("| " + " | ".join(cell(c) for c in row) + " |" for row in rows)]


_SPLIT = re.compile(r"(?<!\\)\|")


def cells(line: str) -> list[str]:
    """The cells of a table line as a renderer reads them (split at the pipes that are not escaped)."""
    inner = line.strip()
    inner = inner[1:] if inner.startswith("|") else inner
    inner = inner[:-1] if inner.endswith("|") and not inner.endswith(r"\|") else inner
    return [c.strip() for c in _SPLIT.split(inner)]
