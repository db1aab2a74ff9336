"""Text shared by the experiment modules: values in labels and messages,
JSON-able values, Markdown tables and CSV text.

One definition each, so that a label, a table or a CSV file reads the same
whichever command wrote it.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence

import numpy as np


def fmt_value(v) -> str:
    """A short, readable rendering of a value for labels and messages."""
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}" if float(f"{v:g}") == v else repr(v)
    if isinstance(v, tuple):
        return "[" + ",".join(fmt_value(x) for x in v) + "]"
    return str(v)


def jsonable(o):
    """``o`` as strict JSON: tuples as lists, numpy values as Python ones,
    non-finite floats as ``null``, paths and other objects as strings."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return jsonable(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if o is None or isinstance(o, (bool, int, str)):
        return o
    return str(o)


def md_cell(text) -> str:
    """A Markdown table cell: ``|`` escaped."""
    return str(text).replace("|", "\\|")


def md_table(head: Sequence, rows: Iterable[Sequence], align: str | None = None) -> str:
    """A Markdown table, one line per row and a final newline.

    Args:
        head: the column titles.
        rows: the cells, row by row (``str()`` of each, ``|`` escaped).
        align: the rule after ``|`` (default: the first column left, the
            others right, ``"---|---:|..."``).
    """
    align = align or ("---|" + "---:|" * (len(head) - 1))
    lines = ["| " + " | ".join(md_cell(c) for c in head) + " |", "|" + align]
    lines += ["| " + " | ".join(md_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def csv_text(columns: Sequence, rows: Iterable) -> str:
    """CSV text (the ``csv`` module, ``\\n`` line ends) of ``rows``: sequences
    in ``columns`` order, or dicts keyed by them (other keys ignored).
    Floats are written with ``repr``, which reads back exactly."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        if isinstance(row, dict):
            row = [row.get(c, "") for c in columns]
        w.writerow([repr(x) if isinstance(x, float) else x for x in row])
    return buf.getvalue()


__all__ = ["csv_text", "fmt_value", "jsonable", "md_cell", "md_table"]
