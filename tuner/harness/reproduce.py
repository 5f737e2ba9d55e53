"""Reproduction of published performance tables (``tuner reproduce paper``).

A reproduction file (``problems/reproductions/NAME.toml``) lists a paper's tables as printed: for
each loop, rows of parameter values and indices, plus the known transcription errors. Each table is
recomputed for every variant (which design scores which loop) and set beside the printed numbers
with the relative error; corrected rows are flagged and compared with their corrected values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tuner import files
from tuner.certificate import verify
from tuner.errors import SpecError
from tuner.scoring.evaluate import score
from tuner.spec import problem as problem_mod
from tuner.spec.problem import Problem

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
    candidate = REPRODUCTIONS / f"{name}.toml"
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
    source = str(path)
    data = files.read_toml(path, "reproduction file")
    _only(data, {"problem", "links", "variants", "tables"}, source, "")
    problem = problem_mod.load(path.parent / _get(data, "problem", str, source))
    links = _get(data, "links", dict, source)
    variants = _get(data, "variants", dict, source)
    for variant, loop in variants.items():
        if loop:
            problem.loop(loop)
        if not isinstance(loop, str):
            raise SpecError(
                "wrong type",
                source=source,
                key=f"variants.{variant}",
                expected='a loop name or ""',
                got=loop,
            )
    tables = tuple(
        _table(t, problem, source, f"tables[{i}]")
        for i, t in enumerate(_get(data, "tables", list, source))
    )
    return Reproduction(problem, tables, variants, links, source)


def _get(data: Mapping, key: str, kind: type, source: str, where: str = "") -> Any:
    full = f"{where}.{key}" if where else key
    if key not in data:
        raise SpecError("missing key", source=source, key=full)
    value = data[key]
    if not isinstance(value, kind):
        raise SpecError("wrong type", source=source, key=full, expected=kind.__name__, got=value)
    return value


def _only(data: Mapping, keys: set[str], source: str, where: str) -> None:
    unknown = sorted(set(data) - keys)
    if unknown:
        raise SpecError(
            "unknown key",
            source=source,
            key=f"{where}.{unknown[0]}" if where else unknown[0],
            expected=f"one of {sorted(keys)}",
        )


def _table(data: Mapping, problem: Problem, source: str, where: str) -> PublishedTable:
    _only(data, {"id", "title", "reference", "note", "rows", "corrections"}, source, where)
    rows: dict[str, list[PublishedRow]] = {}
    for loop_name, printed_rows in _get(data, "rows", dict, source, where).items():
        loop = problem.loop(loop_name)
        names = loop.plant.names
        width = len(names) + len(INDICES)
        parsed = []
        for i, row in enumerate(printed_rows):
            ok = (
                isinstance(row, list)
                and len(row) == width
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row)
            )
            if not ok:
                raise SpecError(
                    "bad row",
                    source=source,
                    key=f"{where}.rows.{loop_name}[{i}]",
                    expected=f"{width} numbers: {[*names, *INDICES]}",
                    got=row,
                )
            params = dict(zip(names, map(float, row[: len(names)]), strict=True))
            values = dict(zip(INDICES, map(float, row[len(names) :]), strict=True))
            parsed.append(PublishedRow(params, values, dict(values)))
        rows[loop_name] = parsed
    for j, correction in enumerate(data.get("corrections", [])):
        _apply_correction(correction, rows, source, f"{where}.corrections[{j}]")
    table_id = _get(data, "id", str, source, where)
    return PublishedTable(
        id=table_id,
        title=_get(data, "title", str, source, where),
        reference=_get(data, "reference", str, source, where),
        note=str(data.get("note", "")),
        rows=rows,
    )


def _apply_correction(
    data: Mapping, rows: dict[str, list[PublishedRow]], source: str, where: str
) -> None:
    _only(data, {"loop", "swap_columns", "swap_rows", "rows", "note"}, source, where)
    loop = _get(data, "loop", str, source, where)
    note = str(data.get("note", ""))
    if loop not in rows:
        raise SpecError("no such loop in this table", source=source, key=f"{where}.loop", got=loop)
    table = rows[loop]

    def find(point: list) -> int:
        for i, row in enumerate(table):
            if list(row.parameters.values()) == [float(v) for v in point]:
                return i
        raise SpecError("no row at these parameters", source=source, key=where, got=point)

    if "swap_columns" in data:
        first, second = data["swap_columns"]
        for point in _get(data, "rows", list, source, where):
            i = find(point)
            row = table[i]
            values = dict(row.values)
            values[first], values[second] = values[second], values[first]
            table[i] = PublishedRow(row.parameters, values, row.printed, note)
    elif "swap_rows" in data:
        i, k = (find(point) for point in data["swap_rows"])
        a, b = table[i], table[k]
        table[i] = PublishedRow(a.parameters, b.values, a.printed, note)
        table[k] = PublishedRow(b.parameters, a.values, b.printed, note)
    else:
        raise SpecError("a correction needs swap_columns or swap_rows", source=source, key=where)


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
