"""Start-up stays light (issue 18, item 5): ``tuner --help`` and ``tuner check`` import no heavy
package. A property, not a wall time: the figures are ``benchmarks/startup.py``'s
(``results/benchmarks/startup.md``)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: What start-up must not import: each costs from 0.1 s to over 1 s (scipy.stats alone about 1 s).
HEAVY = ("scipy.stats", "casadi", "cvxpy", "clarabel", "matplotlib", "optuna", "dask", "control")
#: Runs the command line in-process (as ``python -m tuner.cli``), then lists the heavy modules
#: it left in ``sys.modules``. ``-c`` puts the working folder (this worktree) first on the path.
PROBE = """
import json, runpy, sys
argv, heavy = json.loads(sys.argv[1]), json.loads(sys.argv[2])
sys.argv = ["tuner", *argv]
try:
    runpy.run_module("tuner.cli", run_name="__main__")
    code = None
except SystemExit as done:
    code = done.code
loaded = [m for m in sorted(sys.modules) if any(m == h or m.startswith(h + ".") for h in heavy)]
print(json.dumps({"exit": code, "heavy": loaded}))
"""


@pytest.mark.parametrize(
    "argv", [["--help"], ["check", "problems/manipulator.toml"], ["design", "--help"]],
    ids=["help", "check", "design-help"],
)  # fmt: skip
def test_start_up_imports_no_heavy_package(argv):
    done = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(argv), json.dumps(HEAVY)],
        capture_output=True, text=True, cwd=ROOT, check=True,
    )  # fmt: skip
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found["exit"] in (None, 0)  # the command ran and succeeded
    assert found["heavy"] == []


def test_help_imports_neither_numpy_nor_the_registry():
    # `tuner --help` declares no command's arguments (tuner.cli.parser.build's ``only``): only
    # the list of commands, so not even numpy or the designer registry is imported.
    argv, heavy = ["--help"], ["numpy", "tuner.designers", "tuner.spec"]
    done = subprocess.run(
        [sys.executable, "-c", PROBE, json.dumps(argv), json.dumps(heavy)],
        capture_output=True, text=True, cwd=ROOT, check=True,
    )  # fmt: skip
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found == {"exit": 0, "heavy": []}
