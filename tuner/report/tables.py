"""Tables as text: Markdown, LaTeX (booktabs), CSV and fixed-width text; formatting only.

A :class:`Table` is rows of cells under :class:`Column` headers (built by whoever knows what the
rows mean: the benchmark's layouts in :mod:`tuner.harness.layouts`, a sweep's trials); this
module only writes it out. Markdown and LaTeX show ``settings.TABLE_DIGITS`` significant digits;
CSV keeps every digit (a float's shortest round-trip text), so a CSV table holds exactly the
values. LaTeX needs ``\\usepackage{booktabs}``; each table is a ``table`` float ready to
``\\input``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from tuner import settings
from tuner.errors import SpecError
from tuner.report.text import text_table

#: Formats :func:`render` knows, and the file suffix of each.
SUFFIXES = {"markdown": "md", "latex": "tex", "csv": "csv"}


@dataclass(frozen=True)
class Column:
    """One column: the CSV header (``key``), Markdown and LaTeX headers, and the cell getter."""

    key: str
    markdown: str
    latex: str
    get: Callable[[Any], Any]
    numeric: bool = True


@dataclass(frozen=True)
class Table:
    """Rows of cells under columns.

    ``split`` names a column by which Markdown and LaTeX show one table per value (CSV keeps it
    as a column); ``group`` names a column whose repeats Markdown and LaTeX leave blank, with a
    rule between groups in LaTeX.
    """

    title: str
    label: str
    columns: tuple[Column, ...]
    rows: list[list[Any]]
    split: str | None = None
    group: str | None = None


def rows_table(rows: Sequence[Mapping[str, Any]], title: str = "", label: str = "") -> Table:
    """A table of dict rows: a column per key (in order of first appearance), headers = keys."""
    keys = list(dict.fromkeys(k for row in rows for k in row))
    columns = tuple(
        Column(k, k, k, lambda row, k=k: row.get(k), numeric=_numeric(rows, k)) for k in keys
    )
    return Table(title, label, columns, [[c.get(row) for c in columns] for row in rows])


def _numeric(rows: Sequence[Mapping[str, Any]], key: str) -> bool:
    found = [row.get(key) for row in rows if row.get(key) is not None]
    return bool(found) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in found
    )


def render(table: Table, fmt: str) -> str:
    """The table as text in ``fmt``: markdown, latex, csv, or text (fixed width).

    Raises
    ------
    SpecError
        For an unknown format.
    """
    renderers = {"markdown": markdown, "latex": latex, "csv": csv_text, "text": text}
    if fmt not in renderers:
        raise SpecError("unknown table format", expected=f"one of {list(SUFFIXES)}", got=fmt)
    return renderers[fmt](table)


def text(table: Table) -> str:
    """A fixed-width text table (the command line's)."""
    return text_table(
        [{c.key: v for c, v in zip(table.columns, row, strict=True)} for row in table.rows]
    )


def _number(value: Any, digits: int = settings.TABLE_DIGITS) -> str:
    """``value`` to ``digits`` significant digits; inf as "inf"."""
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return f"{value:.{digits}g}"


def _cell(value: Any, missing: str, infinity: str, escape: Callable[[str], str]) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return missing
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        if isinstance(value, float) and math.isinf(value):
            return infinity if value > 0 else "-" + infinity
        return _number(value)
    return escape(str(value))


def _split_values(table: Table) -> list[Any]:
    """The distinct values of the split column, in order (``[None]`` without one)."""
    if table.split is None:
        return [None]
    index = [c.key for c in table.columns].index(table.split)
    return list(dict.fromkeys(row[index] for row in table.rows))


def _slug(value: Any) -> str:
    """``value`` as a LaTeX label part: letters, digits and dashes only."""
    return "".join(ch if ch.isascii() and ch.isalnum() else "-" for ch in str(value))


def _parts(table: Table) -> list[tuple[str, list[list[Any]], tuple[Column, ...]]]:
    """(title, rows, columns) of each table Markdown and LaTeX show (one per split value)."""
    if table.split is None:
        return [(table.title, table.rows, table.columns)]
    index = [c.key for c in table.columns].index(table.split)
    keep = tuple(c for c in table.columns if c.key != table.split)
    values = _split_values(table)
    return [
        (
            f"{table.title}: {value}",
            [row[:index] + row[index + 1 :] for row in table.rows if row[index] == value],
            keep,
        )
        for value in values
    ]


def _blank_repeats(rows: list[list[str]], columns: tuple[Column, ...], group: str | None):
    """Rows with repeated group cells blanked, and where each group starts."""
    if group is None or group not in [c.key for c in columns]:
        return rows, set()
    index = [c.key for c in columns].index(group)
    out, starts, previous = [], set(), object()
    for i, row in enumerate(rows):
        if row[index] != previous:
            starts.add(i)
            previous = row[index]
            out.append(row)
        else:
            out.append([*row[:index], "", *row[index + 1 :]])
    return out, starts


def _markdown_escape(text: str) -> str:
    return text.replace("|", "\\|")


def markdown(table: Table) -> str:
    """GitHub-flavoured Markdown: a bold title line (if the table has a title) and a pipe table
    per part."""
    blocks = []
    for title, rows, columns in _parts(table):
        cells = [[_cell(v, "–", "∞", _markdown_escape) for v in row] for row in rows]
        cells, _ = _blank_repeats(cells, columns, table.group)
        head = "| " + " | ".join(c.markdown for c in columns) + " |"
        rule = "| " + " | ".join("---:" if c.numeric else "---" for c in columns) + " |"
        body = ["| " + " | ".join(row) + " |" for row in cells]
        heading = [f"**{title}**", ""] if title else []
        blocks.append("\n".join([*heading, head, rule, *body]) + "\n")
    return "\n".join(blocks)


#: LaTeX's special characters in text and what stands for each.
_LATEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    # The captions' symbols, as math (pdflatex's utf8 input knows none of them).
    "γ": r"$\gamma$",
    "∞": r"$\infty$",
    "±": r"$\pm$",
    "≤": r"$\le$",
    "−": "-",
    "—": "---",
    "×": r"$\times$",
}


def latex_escape(text: str) -> str:
    """``text`` with every LaTeX special character escaped (safe in a tabular cell)."""
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in text)


def latex(table: Table) -> str:
    """One booktabs ``table`` float per part (needs ``\\usepackage{booktabs}``)."""
    blocks = ["% Generated by tuner (tuner table); needs \\usepackage{booktabs}."]
    keys = _split_values(table)
    for k, (title, rows, columns) in enumerate(_parts(table)):
        cells = [[_cell(v, "--", r"$\infty$", latex_escape) for v in row] for row in rows]
        cells, starts = _blank_repeats(cells, columns, table.group)
        spec = "".join("r" if c.numeric else "l" for c in columns)
        label = table.label if table.split is None else f"{table.label}-{_slug(keys[k])}"
        lines = [
            r"\begin{table}[htbp]",
            r"\centering",
            r"\small",
            rf"\caption{{{latex_escape(title)}}}",
            rf"\label{{{label}}}",
            rf"\begin{{tabular}}{{{spec}}}",
            r"\toprule",
            " & ".join(c.latex for c in columns) + r" \\",
            r"\midrule",
        ]
        for i, row in enumerate(cells):
            if i in starts and i > 0:
                lines.append(r"\midrule")
            lines.append(" & ".join(row) + r" \\")
        lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def _csv_value(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # the shortest text that reads back as the same float
    return str(value)


def csv_text(table: Table) -> str:
    """One CSV table (a header of column keys; every digit kept, empty where missing)."""
    stream = io.StringIO()
    writer = csv.writer(stream, lineterminator="\n")
    writer.writerow([c.key for c in table.columns])
    for row in table.rows:
        writer.writerow([_csv_value(v) for v in row])
    return stream.getvalue()
