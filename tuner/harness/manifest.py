"""The manifest of a run: everything that fixes its records (versions, revision, seeds, options)."""

from __future__ import annotations

import datetime
import importlib.metadata
import platform
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from tuner import __version__, settings
from tuner.designers.options import Options
from tuner.spec.problem import Problem

#: Packages whose versions the manifest records (absent ones are recorded as null).
PACKAGES = ("numpy", "scipy", "control", "casadi", "cvxpy", "clarabel", "slycot", "matplotlib")


def manifest(
    problem: Problem,
    methods: Sequence[str],
    options: Mapping[str, Options],
    *,
    samples: int | None,
    seed: int | None,
    loops: Sequence[str],
    available: Mapping[str, str | None],
) -> dict[str, Any]:
    """The manifest of a benchmark run: the methods with every option they used (seeds
    included), the scoring's and the certificate's plant samples, versions and revision."""
    evaluate_settings = {
        name: {
            "horizon": problem.loop(name).evaluate.horizon,
            "random_plants": problem.loop(name).evaluate.samples if samples is None else samples,
            "seed": problem.loop(name).evaluate.seed if seed is None else seed,
        }
        for name in loops
    }
    return {
        "tuner": __version__,
        "python": platform.python_version(),
        "packages": versions(),
        "git": git_revision(),
        "problem": {"name": problem.name, "source": problem.source},
        "loops": list(loops),
        "methods": list(methods),
        "unavailable": {k: v for k, v in available.items() if v is not None},
        "options": {name: o.to_dict() for name, o in options.items()},
        "seeds": {
            "evaluate": evaluate_settings,
            "certificate": {
                "random_plants": settings.VERIFY_RANDOM_SAMPLES,
                "seed": settings.VERIFY_SEED,
            },
        },
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": platform.machine()},
    }


def versions() -> dict[str, str | None]:
    """The installed version of every package of :data:`PACKAGES` (None if absent)."""
    found = {}
    for package in PACKAGES:
        try:
            found[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            found[package] = None
    return found


def git_revision() -> dict[str, Any] | None:
    """The checkout's revision and whether it has uncommitted changes (None outside git)."""
    here = Path(__file__).resolve().parent

    def git(*argv: str) -> str:
        done = subprocess.run(
            ["git", *argv], cwd=here, capture_output=True, text=True, check=True, timeout=30
        )
        return done.stdout.strip()

    try:
        return {"revision": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain"))}
    except (OSError, subprocess.SubprocessError):
        return None
