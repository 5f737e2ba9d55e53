"""Reproduction of published performance tables (``tuner reproduce paper``).

A reproduction file (``problems/reproductions/NAME.toml``) lists a paper's tables as printed: for
each loop, rows of parameter values and indices, plus the known transcription errors. Each table is
recomputed for every variant (which design scores which loop) and set beside the printed numbers
with the relative error; corrected rows are flagged and compared with their corrected values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tuner import names, toml
from tuner.certificate import verify
from tuner.errors import SpecError
from tuner.scoring.family import score
from tuner.spec import problem as problem_mod
from tuner.spec.problem import Problem
from tuner.toml import Table

INDICES = ("ise", "iae", "itae")

#: Where reproduction files live, next to the package in a source checkout.
REPRODUCTIONS = Path(__file__).resolve().parents[2] / "problems" / "reproductions"


@dataclass(frozen=True)
class PublishedRow:
    """One printed row: parameters, indices as compared (corrected) and as printed, and a flag."""

    parameters: dict[str, float]
    values: dict[str, float]
    printed: dict[str, float]
    flag: str = ""


@dataclass(frozen=True)
class PublishedTable:
    """One published table: which reference design it scores, and its rows per loop."""

    id: str
    title: str
    reference: str
    note: str
    rows: dict[str, list[PublishedRow]]


@dataclass(frozen=True)
class Reproduction:
    """A reproduction file, parsed: the problem, the tables and the variants."""

    problem: Problem
    tables: tuple[PublishedTable, ...]
    variants: dict[str, str]
    links: dict[str, int]
    source: str


def resolve(name: str) -> Path:
    """A reproduction file from a name (``paper``) or a path."""
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        return path
    names.check_name(name, "reproduction name (not a .toml file)", key="NAME")
    candidate = names.inside(REPRODUCTIONS, f"{name}.toml")
    if not candidate.exists():
        known = (
            sorted(p.stem for p in REPRODUCTIONS.glob("*.toml")) if REPRODUCTIONS.is_dir() else []
        )
        raise SpecError(
            f"no reproduction named {name!r}", expected=f"one of {known} or a .toml file"
        )
    return candidate


def load(name: str) -> Reproduction:
    """Read and validate a reproduction file and the problem it refers to."""
    path = resolve(name)
    top = toml.load(path, "reproduction file")
    problem = problem_mod.load(path.parent / top.string("problem", required=True))
    links = top.table("links", required=True)
    link_numbers = {loop: links.integer(loop, minimum=1) for loop in links}
    variants = top.table("variants", required=True)
    chosen = {variant: variants.string(variant) for variant in variants}
    for variant, loop in chosen.items():
        if loop:
            _located(lambda loop=loop: problem.loop(loop), variants, variant)
    raw = top.raw("tables", required=True)
    if not isinstance(raw, list):
        raise top.error("tables", "wrong type", expected="a list of tables", got=raw)
    tables = tuple(_table(Table(t, top.source, f"tables[{i}]"), problem) for i, t in enumerate(raw))
    for table in (top, links, variants):
        table.finish()
    return Reproduction(problem, tables, chosen, link_numbers, top.source)


def _located(build, table: Table, name: str):
    try:
        return build()
    except SpecError as exc:
        raise table.error(name, exc.detail, exc.expected, exc.got) from None


def _table(table: Table, problem: Problem) -> PublishedTable:
    rows_table = table.table("rows", required=True)
    rows = {loop: _rows(rows_table, loop, problem) for loop in rows_table}
    corrections = table.raw("corrections") or []
    if not isinstance(corrections, list):
        raise table.error("corrections", "wrong type", expected="a list of tables", got=corrections)
    for j, correction in enumerate(corrections):
        _apply_correction(Table(correction, table.source, table.key(f"corrections[{j}]")), rows)
    found = PublishedTable(
        id=table.string("id", required=True),
        title=table.string("title", required=True),
        reference=table.string("reference", required=True),
        note=table.string("note"),
        rows=rows,
    )
    rows_table.finish()
    table.finish()
    return found


def _rows(table: Table, loop_name: str, problem: Problem) -> list[PublishedRow]:
    """The printed rows of one loop: parameter values, then the indices."""
    names = _located(lambda: problem.loop(loop_name), table, loop_name).plant.names
    width = len(names) + len(INDICES)
    printed = table.raw(loop_name)
    parsed = []
    for i, row in enumerate(printed if isinstance(printed, list) else [printed]):
        ok = (
            isinstance(row, list)
            and len(row) == width
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)
        )
        if not ok:
            expected = f"{width} numbers: {[*names, *INDICES]}"
            raise table.error(f"{loop_name}[{i}]", "bad row", expected=expected, got=row)
        params = dict(zip(names, map(float, row[: len(names)]), strict=True))
        values = dict(zip(INDICES, map(float, row[len(names) :]), strict=True))
        parsed.append(PublishedRow(params, values, dict(values)))
    return parsed


def _apply_correction(table: Table, rows: dict[str, list[PublishedRow]]) -> None:
    loop = table.string("loop", required=True)
    note = table.string("note")
    if loop not in rows:
        raise table.error("loop", "no such loop in this table", got=loop)
    published = rows[loop]

    def find(point: list) -> int:
        for i, row in enumerate(published):
            if list(row.parameters.values()) == [float(v) for v in point]:
                return i
        raise table.error("rows", "no row at these parameters", got=point)

    if table.has("swap_columns"):
        first, second = table.raw("swap_columns")
        for point in table.raw("rows", required=True):
            i = find(point)
            row = published[i]
            values = dict(row.values)
            values[first], values[second] = values[second], values[first]
            published[i] = PublishedRow(row.parameters, values, row.printed, note)
    elif table.has("swap_rows"):
        i, k = (find(point) for point in table.raw("swap_rows"))
        a, b = published[i], published[k]
        published[i] = PublishedRow(a.parameters, b.values, a.printed, note)
        published[k] = PublishedRow(b.parameters, a.values, b.printed, note)
    else:
        raise SpecError(
            "a correction needs swap_columns or swap_rows", source=table.source, key=table.path
        )
    table.finish()


def reproduce(reproduction: Reproduction) -> list[dict[str, Any]]:
    """Recompute every published row for every variant.

    Returns
    -------
    list of dict
        One row per (table, variant, loop, parameter point) with keys ``table``, ``variant``,
        ``link``, ``loop``, the parameter values, ``ise``/``iae``/``itae`` (ours),
        ``paper_*`` (as compared: corrected where flagged), ``printed_*``, ``rel_err_*``,
        ``design`` (which loop's design was used) and ``flag``.
    """
    records = []
    for table in reproduction.tables:
        for variant, design_loop in reproduction.variants.items():
            for loop_name, published in table.rows.items():
                loop = reproduction.problem.loop(loop_name)
                source_loop = reproduction.problem.loop(design_loop or loop_name)
                design = source_loop.reference(table.reference).design(loop_name)
                samples = loop.plant.points([row.parameters for row in published])
                scores = score(loop, design, samples)
                for i, row in enumerate(published):
                    record: dict[str, Any] = {
                        "table": table.id,
                        "variant": variant,
                        "link": reproduction.links.get(loop_name),
                        "loop": loop_name,
                        **row.parameters,
                        "design": f"{source_loop.name}.{table.reference}",
                    }
                    for index in INDICES:
                        ours = float(getattr(scores.indices, index)[i])
                        paper = row.values[index]
                        record[index] = ours
                        record[f"paper_{index}"] = paper
                        record[f"printed_{index}"] = row.printed[index]
                        record[f"rel_err_{index}"] = (ours - paper) / paper if paper else math.nan
                    record["flag"] = row.flag
                    records.append(record)
    return records


def certify_references(problem: Problem) -> list[dict[str, Any]]:
    """The independent certificate of every reference design of every loop, one row each.

    Rows hold ``loop``, ``reference``, ``passed``, ``stable``, and per spec its margin (dB) or,
    for the reported H∞ norm, its value.
    """
    rows = []
    for loop in problem.loops.values():
        for name, reference in loop.references.items():
            certificate = verify(loop, reference.design(loop.name))
            row: dict[str, Any] = {
                "loop": loop.name,
                "reference": name,
                "passed": certificate.passed,
                "stable": certificate.stability.passed,
            }
            for spec in certificate.specs:
                row[spec.name] = spec.value if spec.passed is None else spec.margin_db
            rows.append(row)
    return rows
