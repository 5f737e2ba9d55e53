"""Benchmark records -> tables in Markdown, LaTeX (booktabs) and CSV; formatting only.

Three layouts, each from the records of :mod:`tuner.bench` alone (no design is re-run):

- ``summary``: one row per loop x design: certificate, step indices (worst over the corners and
  the random plants; mean IAE over the random plants), control effort, high-frequency gain,
  |S| and |T| peaks, gain and phase margins, the mixed-sensitivity norm, design time;
- ``paper``: ISE, IAE and ITAE at the parameter corners, one table per design, rows grouped by
  loop: the seed paper's Tables II/III;
- ``versus``: each designed controller against each reference design of its loop, as ratios
  ours / reference of the summary's quantities.

Markdown and LaTeX show ``settings.TABLE_DIGITS`` significant digits; CSV keeps every digit (a
float's shortest round-trip text), so a CSV table holds exactly the records' values. LaTeX needs
``\\usepackage{booktabs}``; each table is a ``table`` float ready to ``\\input``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tuner import files, settings
from tuner.errors import SpecError

Record = Mapping[str, Any]

#: Layouts and formats :func:`render` knows, and the file suffix of each format.
LAYOUTS = ("summary", "paper", "versus")
SUFFIXES = {"markdown": "md", "latex": "tex", "csv": "csv"}
#: The pseudo-method of the reference designs (as :data:`tuner.bench.REFERENCE`).
REFERENCE = "reference"


@dataclass(frozen=True)
class Column:
    """One column: the CSV header (``key``), Markdown and LaTeX headers, and the cell getter."""

    key: str
    markdown: str
    latex: str
    get: Callable[[Record], Any]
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


# --- reading -----------------------------------------------------------------------------------


def read_records(path: str | Path) -> list[dict[str, Any]]:
    """Records from a JSON-lines file (one JSON object per line, blank lines ignored).

    Raises
    ------
    SpecError
        If the file cannot be read, or a line is not a JSON object with ``loop`` and ``design``.
    """
    path = Path(path)
    text = files.read_text(path, "records")
    records = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise SpecError(
                f"not valid JSON ({exc.msg})", source=str(path), key=f"line {number}"
            ) from None
        if not isinstance(record, dict) or not {"loop", "design"} <= set(record):
            raise SpecError(
                "not a benchmark record",
                source=str(path),
                key=f"line {number}",
                expected="a JSON object with loop and design",
                got=record,
            )
        records.append(record)
    return records


# --- layouts -----------------------------------------------------------------------------------


def _path(*keys: str) -> Callable[[Record], Any]:
    """Getter of a nested value (None where any key is missing)."""

    def get(record: Record) -> Any:
        value: Any = record
        for key in keys:
            if not isinstance(value, Mapping) or key not in value:
                return None
            value = value[key]
        return value

    return get


def _worst_margin(record: Record) -> float | None:
    margins = [m for m in (record.get("margins_db") or {}).values() if m is not None]
    return min(margins) if margins else (None if "margins_db" not in record else math.inf)


def _hf_gain(record: Record) -> float | None:
    value = record.get("hf_gain")
    return None if value is None else abs(value)


#: Quantities of the summary and versus layouts: key, Markdown and LaTeX headers, getter, and
#: whether lower is better.
_QUANTITIES: tuple[tuple[Column, bool], ...] = (
    (Column("worst_margin_db", "worst margin dB", r"worst margin (dB)", _worst_margin), False),
    (Column("ise", "ISE", "ISE", _path("tracking", "worst", "ise")), True),
    (Column("iae", "IAE", "IAE", _path("tracking", "worst", "iae")), True),
    (Column("itae", "ITAE", "ITAE", _path("tracking", "worst", "itae")), True),
    (Column("mean_iae", "mean IAE", "mean IAE", _path("tracking", "random", "mean", "iae")), True),
    (Column("overshoot", "overshoot %", r"overshoot (\%)", _path("worst", "overshoot")), True),
    (Column("settling", "settling s", r"settling (s)", _path("worst", "settling_time")), True),
    (Column("peak_effort", "peak \\|u\\|", r"peak $|u|$", _path("worst", "peak_effort")), True),
    (Column("hf_gain", "HF gain", "HF gain", _hf_gain), True),
    (
        Column(
            "peak_s",
            "\\|S\\| peak",
            r"$|S|$ peak",
            _path("loop_margins", "peak_sensitivity", "value"),
        ),
        True,
    ),
    (
        Column(
            "peak_t",
            "\\|T\\| peak",
            r"$|T|$ peak",
            _path("loop_margins", "peak_complementary", "value"),
        ),
        True,
    ),
    (
        Column("gm_db", "GM dB", r"GM (dB)", _path("loop_margins", "gain_margin_db", "value")),
        False,
    ),
    (
        Column(
            "pm_deg", "PM deg", r"PM ($^\circ$)", _path("loop_margins", "phase_margin_deg", "value")
        ),
        False,
    ),
    (Column("hinf_norm", "H∞ norm", r"$H_\infty$ norm", _path("hinf_norm")), True),
)


def _text(key: str, markdown: str, latex: str, get: Callable[[Record], Any]) -> Column:
    return Column(key, markdown, latex, get, numeric=False)


def _certified(record: Record) -> Any:
    return record.get("certified", record.get("status"))


def summary(records: Sequence[Record]) -> Table:
    """One row per record: loop, design, method, status and every quantity."""
    columns = (
        _text("loop", "loop", "Loop", _path("loop")),
        _text("design", "design", "Design", _path("design")),
        _text("status", "status", "Status", _path("status")),
        _text("certified", "certified", "Certified", _certified),
        *(column for column, _ in _QUANTITIES),
        Column("relative_degree", "r", "$r$", _path("relative_degree")),
        Column("design_s", "design s", "design (s)", _path("timings", "design")),
    )
    rows = [[c.get(r) for c in columns] for r in records]
    return Table(
        "Every design scored alike: worst step indices over the corners and random plants "
        "(ISE, IAE, ITAE of the tracking error r - y), loop margins over the certificate's "
        "plants (r: controller relative degree; a missing value is an infinite one where one "
        "is possible: no phase crossover, a loop still outside the settling band at the "
        "horizon, an improper weighted function)",
        "tab:bench-summary",
        columns,
        rows,
        group="loop",
    )


def _parameter_text(parameters: Mapping[str, float]) -> str:
    return "; ".join(f"{k} = {v:g}" for k, v in parameters.items())


def paper(records: Sequence[Record]) -> Table:
    """ISE, IAE and ITAE at every corner, per design (the paper's Tables II/III)."""
    columns = (
        _text("design", "design", "Design", _path("design")),
        _text("loop", "Arm", "Arm", _path("loop")),
        _text("parameters", "Parameters", "Parameters", _path("parameters")),
        Column("ise", "ISE", "ISE", _path("ise")),
        Column("iae", "IAE", "IAE", _path("iae")),
        Column("itae", "ITAE", "ITAE", _path("itae")),
    )
    order = list(dict.fromkeys(r["design"] for r in records if r.get("corners")))
    rows = []
    for design in order:
        for record in records:
            if record["design"] != design:
                continue
            for corner in record.get("corners") or []:
                flat = {
                    "design": design,
                    "loop": record["loop"],
                    "parameters": _parameter_text(corner["parameters"]),
                    **corner["indices"],
                }
                rows.append([c.get(flat) for c in columns])
    return Table(
        "Performance indices at the corners of the parameter box (error F r - y with a "
        "prefilter, r - y without, as in the paper)",
        "tab:bench-paper",
        columns,
        rows,
        split="design",
        group="loop",
    )


def _ratio(ours: Any, reference: Any) -> float | None:
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (ours, reference)):
        return None
    if reference == 0 or not (math.isfinite(ours) and math.isfinite(reference)):
        return None
    return ours / reference


def pairs(records: Sequence[Record]) -> list[tuple[Record, Record]]:
    """(designed, reference) pairs of scored records of the same loop, in record order."""
    scored = [r for r in records if "certified" in r]
    return [
        (ours, ref)
        for ours in scored
        if ours.get("method") != REFERENCE
        for ref in scored
        if ref.get("method") == REFERENCE and ref["loop"] == ours["loop"]
    ]


#: Quantities compared by ratio in the versus layout (the dB quantities, whose ratio means
#: nothing, are left out; the high-frequency gain only between equal relative degrees).
_RATIOS = tuple(
    (column, lower)
    for column, lower in _QUANTITIES
    if column.key not in ("worst_margin_db", "gm_db")
)


def _ratio_of(column: Column, ours: Record, ref: Record) -> float | None:
    if column.key == "hf_gain" and ours.get("relative_degree") != ref.get("relative_degree"):
        return None
    return _ratio(column.get(ours), column.get(ref))


def versus(records: Sequence[Record]) -> Table:
    """Each designed controller against each reference of its loop: ratios ours / reference."""
    columns = (
        _text("loop", "loop", "Loop", _path("loop")),
        _text("design", "design", "Design", _path("design")),
        _text("reference", "reference", "Reference", _path("reference")),
        _text("certified", "certified", "Certified", _path("certified")),
        _text("reference_certified", "ref. certified", "Ref. certified", _path("ref_cert")),
        *(Column(c.key, c.markdown, c.latex, _path(c.key)) for c, _ in _RATIOS),
    )
    rows = []
    for ours, ref in pairs(records):
        flat = {
            "loop": ours["loop"],
            "design": ours["design"],
            "reference": ref["design"],
            "certified": ours["certified"],
            "ref_cert": ref["certified"],
            **{c.key: _ratio_of(c, ours, ref) for c, _ in _RATIOS},
        }
        rows.append([c.get(flat) for c in columns])
    return Table(
        "Ratios ours / reference (below 1 is better, except PM: above 1 is better; HF gain only "
        "between controllers of equal relative degree)",
        "tab:bench-versus",
        columns,
        rows,
        group="loop",
    )


def verdicts(records: Sequence[Record]) -> list[str]:
    """One Markdown bullet per (designed, reference) pair: where ours is better, where worse."""
    lines = []
    for ours, ref in pairs(records):
        better, worse = [], []
        for column, lower in _QUANTITIES:
            a, b = column.get(ours), column.get(ref)
            if column.key in ("worst_margin_db", "gm_db"):
                if _finite(a) and _finite(b) and _number(a) != _number(b):
                    text = f"{column.markdown} {_number(a)} vs {_number(b)}"
                    (better if a > b else worse).append(text)
                continue
            ratio = _ratio_of(column, ours, ref)
            if ratio is None or _number(ratio) == "1":  # equal at the tables' precision
                continue
            text = f"{column.markdown} {_number(ratio)}×"
            (better if (ratio < 1) == lower else worse).append(text)
        cert = f"certified {_yes(ours['certified'])} vs {_yes(ref['certified'])}"
        lines.append(
            f"- **{ours['loop']}: {ours['design']} vs {ref['design']}** ({cert}): "
            f"better in {len(better)} ({', '.join(better) or 'none'}); "
            f"worse in {len(worse)} ({', '.join(worse) or 'none'})."
        )
    return lines or ["- No designed controller beside a reference design in these records."]


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _yes(value: Any) -> str:
    return "yes" if value else "no"


def robot(records: Sequence[Record]) -> Table:
    """Nonlinear validation rows (``tuner bench --robot``): per design and joint the worst index
    over the robot's cases, beside what the linear nominal model predicted."""
    columns = [
        _text("loop", "loop", "Loop", _path("loop")),
        _text("design", "design", "Design", _path("design")),
        _text("settled", "settled", "Settled", _path("settled")),
    ]
    for index, markdown_name, latex_name in (
        ("iae", "IAE", "IAE"),
        ("itae", "ITAE", "ITAE"),
        ("overshoot", "overshoot", "overshoot"),
        ("settling_time", "settling s", "settling (s)"),
        ("peak_voltage", "peak V", "peak (V)"),
    ):
        columns.append(Column(index, markdown_name, latex_name, _path(f"worst_{index}")))
        columns.append(
            Column(
                f"linear_{index}",
                f"linear {markdown_name}",
                f"linear {latex_name}",
                _path(f"linear_worst_{index}"),
            )
        )
    columns.append(
        Column("saturated", "saturated s", "saturated (s)", _path("worst_saturated_time"))
    )
    rows = [[c.get(r) for c in columns] for r in records]
    return Table(
        "Nonlinear validation on the robot: worst over the step and trajectory cases of each "
        "joint, all joints moving at once, beside the linear nominal model's prediction",
        "tab:bench-robot",
        tuple(columns),
        rows,
        group="loop",
    )


#: The layout of nonlinear validation records (not of design records: not in LAYOUTS).
ROBOT_LAYOUT = "robot"


# --- rendering ---------------------------------------------------------------------------------

_LAYOUT_BUILDERS: dict[str, Callable[[Sequence[Record]], Table]] = {
    ROBOT_LAYOUT: robot,
    "summary": summary,
    "paper": paper,
    "versus": versus,
}


def render(records: Sequence[Record], fmt: str, layout: str = "summary") -> str:
    """The records as a table text in ``fmt`` (markdown, latex or csv) and ``layout``.

    Raises
    ------
    SpecError
        For an unknown format or layout.
    """
    if layout not in _LAYOUT_BUILDERS:
        raise SpecError("unknown table layout", expected=f"one of {list(LAYOUTS)}", got=layout)
    renderers = {"markdown": markdown, "latex": latex, "csv": csv_text}
    if fmt not in renderers:
        raise SpecError("unknown table format", expected=f"one of {list(SUFFIXES)}", got=fmt)
    return renderers[fmt](_LAYOUT_BUILDERS[layout](records))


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
    """GitHub-flavoured Markdown: a bold title line and a pipe table per part."""
    blocks = []
    for title, rows, columns in _parts(table):
        cells = [[_cell(v, "–", "∞", _markdown_escape) for v in row] for row in rows]
        cells, _ = _blank_repeats(cells, columns, table.group)
        head = "| " + " | ".join(c.markdown for c in columns) + " |"
        rule = "| " + " | ".join("---:" if c.numeric else "---" for c in columns) + " |"
        body = ["| " + " | ".join(row) + " |" for row in cells]
        blocks.append("\n".join([f"**{title}**", "", head, rule, *body]) + "\n")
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
