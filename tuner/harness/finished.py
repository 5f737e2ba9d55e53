"""A benchmark run's finished designs, recorded as each (loop, method) step finishes, so that an
interrupted ``tuner bench`` keeps them and ``--resume`` skips them.

Each step's records and designs go atomically into one JSON file of the folder
(``OUT/.partial/KEY.json``), named by the digest of everything that fixes them: the problem's
name, the loop's whole spec (plant, specs, references, scoring settings), the method, its full
options (seeds included) and the scoring's plant count and seed. A step whose spec or options
changed since has another key, so it runs afresh. The folder goes when the run's output folder is
replaced (:func:`tuner.harness.output.write`).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tuner import files
from tuner.designers.options import Options
from tuner.designs import Design
from tuner.spec.problem import Loop, Problem

#: The folder of the finished steps inside a bench output folder.
PARTIAL = ".partial"

#: One design a step gave: its label, its record, and its design (None if there is none to draw).
Finding = tuple[str, dict[str, Any], Design | None]


def step_key(
    problem: Problem,
    loop: Loop,
    method: str,
    options: Options | None,
    *,
    samples: int | None,
    seed: int | None,
) -> str:
    """The digest of everything that fixes a step's records (see the module's docstring)."""
    return files.digest(
        {
            "problem": problem.name,
            "loop": loop,
            "method": method,
            "options": None if options is None else options.to_dict(),
            "samples": samples,
            "seed": seed,
        }
    )


@dataclass(frozen=True)
class Finished:
    """The finished steps in ``folder`` (one JSON file each)."""

    folder: Path

    @classmethod
    def open(cls, folder: str | Path, *, resume: bool) -> Finished:
        """The steps recorded in ``folder``; without ``resume``, the folder is emptied first (a
        fresh run keeps nothing of an interrupted one)."""
        folder = Path(folder)
        if not resume:
            shutil.rmtree(folder, ignore_errors=True)
        return cls(folder)

    def __len__(self) -> int:
        return len(list(self.folder.glob("*.json"))) if self.folder.is_dir() else 0

    def get(self, key: str) -> list[Finding] | None:
        """The findings of step ``key``, or None if it has not finished (or its file is not
        one of ours)."""
        path = self.folder / f"{key}.json"
        if not path.is_file():
            return None
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            if data["key"] != key:
                return None
            return [
                (label, record, None if design is None else Design.from_dict(design))
                for label, record, design in data["findings"]
            ]
        except (ValueError, KeyError, TypeError):  # unreadable: the step runs again
            return None

    def put(self, key: str, findings: list[Finding]) -> None:
        """Record the findings of step ``key`` (atomically; infinities kept, as JSON's
        ``Infinity``, so that a resumed record is the one scored)."""
        found = [
            [label, record, None if design is None else design.to_dict()]
            for label, record, design in findings
        ]
        text = json.dumps({"key": key, "findings": found}, indent=1) + "\n"
        files.write_text(self.folder / f"{key}.json", text)
