"""The house's rules, checked on the source (an AST walk over ``tuner/`` and ``tests/``).

- Imports run one way: base -> lti -> the design record -> spec -> certificate | scoring |
  qft_charts -> report -> designers -> harness | robot -> runs -> api -> cli; nothing lower
  imports anything higher (lazy imports inside functions count too).
- Designers never import each other: they reach one another through the registry.
- Each heavy dependency lives in one room: casadi in the QFT designer, cvxpy and clarabel in the
  H∞ designers, optuna in the sweeps, dask in the executors, matplotlib in the figures, pinocchio
  in the robot model; importing the registry (or tuner) imports none of them.
- The certificate never imports a designer or a solver.
- Budgets: a module <= 500 lines, a function <= 60 lines without its docstring, <= 6 positional
  parameters.
- Tests use public names only.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "tuner"

#: Layers, lowest first: a module may import tuner modules of its own layer or lower ones.
LAYERS = (
    ("tuner", "tuner.errors", "tuner.settings", "tuner.names", "tuner.files", "tuner.toml"),
    ("tuner.lti",),
    ("tuner.designs",),
    ("tuner.spec",),
    ("tuner.certificate", "tuner.scoring", "tuner.qft_charts"),
    ("tuner.report",),
    ("tuner.designers",),
    ("tuner.harness", "tuner.robot"),
    ("tuner.runs",),
    ("tuner.api",),
    ("tuner.cli",),
)
#: Each heavy third-party package, and the only places that may import it.
ROOMS = {
    "casadi": ("tuner.designers.qft",),
    "cvxpy": ("tuner.designers.hinf_robust",),
    "clarabel": ("tuner.designers.hinf", "tuner.designers.hinf_robust"),
    "optuna": ("tuner.runs",),
    "dask": ("tuner.runs.executors",),
    "matplotlib": ("tuner.report.figures",),
    "pinocchio": ("tuner.robot",),
}
#: Modules of the designers' package that every designer may import (the contract, the
#: registry and what they share).
SHARED = ("tuner.designers", "tuner.designers.base", "tuner.designers.options",
          "tuner.designers.exchange", "tuner.designers.docs")  # fmt: skip
MODULE_LINES, FUNCTION_LINES, POSITIONAL = 500, 60, 6


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}
TREES = {name: ast.parse(path.read_text(encoding="utf-8")) for name, path in MODULES.items()}


def _imports(tree: ast.AST, module: str) -> list[str]:
    """Every module an AST imports (relative imports resolved against ``module``)."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = module.split(".")[: -node.level] if node.level else []
                base = ".".join([*parent, base] if base else parent)
            found.append(base)
            found += [f"{base}.{alias.name}" for alias in node.names if base.startswith("tuner")]
    return found


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def _layer(name: str) -> int:
    best = (-1, -1)
    for rank, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if _within(name, prefix) and len(prefix) > best[1]:
                best = (rank, len(prefix))
    return best[0]


def _tuner_imports(module: str) -> list[str]:
    """The tuner modules ``module`` imports (an imported name resolved to its module)."""
    found = []
    for name in _imports(TREES[module], module):
        while _within(name, "tuner") and name not in MODULES:
            name = name.rsplit(".", 1)[0]
        if name in MODULES:
            found.append(name)
    return found


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_run_downward(module):
    rank = _layer(module)
    assert rank >= 0, f"{module} is in no layer"
    upward = [name for name in _tuner_imports(module) if _layer(name) > rank]
    assert upward == [], f"{module} (layer {rank}) imports higher layers"


def _designer_package(name: str) -> str | None:
    parts = name.split(".")
    if len(parts) >= 3 and parts[:2] == ["tuner", "designers"] and name not in SHARED:
        return ".".join(parts[:3])
    return None


@pytest.mark.parametrize("module", [m for m in sorted(MODULES) if _designer_package(m)])
def test_designers_never_import_each_other(module):
    own = _designer_package(module)
    others = [
        name for name in _tuner_imports(module)
        if _designer_package(name) not in (None, own)
    ]  # fmt: skip
    assert others == [], f"{module} imports another designer (use the registry)"


@pytest.mark.parametrize("package", sorted(ROOMS))
def test_heavy_dependencies_live_in_one_room(package):
    outside = [
        module for module in MODULES
        if any(_within(name, package) for name in _imports(TREES[module], module))
        and not any(_within(module, room) for room in ROOMS[package])
    ]  # fmt: skip
    assert outside == [], f"{package} imported outside {ROOMS[package]}"


def test_the_certificate_imports_no_designer_and_no_solver():
    for module in (m for m in MODULES if _within(m, "tuner.certificate")):
        names = _imports(TREES[module], module)
        bad = [n for n in names if _within(n, "tuner.designers") or n.split(".")[0] in
               ("casadi", "cvxpy", "clarabel", "optuna")]  # fmt: skip
        assert bad == [], module


def test_importing_tuner_and_the_registry_imports_no_heavy_package():
    code = (
        "import sys, tuner, tuner.designers; tuner.designers.DESIGNERS;"
        "print(sorted(m for m in ('casadi', 'cvxpy', 'clarabel', 'optuna', 'dask', 'matplotlib',"
        " 'pinocchio') if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=ROOT)  # fmt: skip
    assert done.stdout.strip() == "[]"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_budget(module):
    lines = len(MODULES[module].read_text(encoding="utf-8").splitlines())
    assert lines <= MODULE_LINES, f"{module}: {lines} lines"


def _functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


def _length(node: ast.FunctionDef) -> int:
    """Lines of a function (from its ``def``) without its docstring."""
    lines = node.end_lineno - node.lineno + 1
    first = node.body[0]
    docstring = isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
    if docstring and isinstance(first.value.value, str):
        lines -= first.end_lineno - first.lineno + 1
    return lines


def _positional(node: ast.FunctionDef) -> int:
    names = [a.arg for a in (*node.args.posonlyargs, *node.args.args)]
    return len([n for n in names if n not in ("self", "cls")])


@pytest.mark.parametrize("module", sorted(MODULES))
def test_function_budgets(module):
    functions = list(_functions(TREES[module]))
    long = [(f.name, _length(f)) for f in functions if _length(f) > FUNCTION_LINES]
    wide = [(f.name, _positional(f)) for f in functions if _positional(f) > POSITIONAL]
    assert long == [], f"{module}: functions over {FUNCTION_LINES} lines"
    assert wide == [], f"{module}: functions with over {POSITIONAL} positional parameters"


TESTS = sorted((ROOT / "tests").rglob("*.py"))


def _private_uses(tree: ast.AST) -> list[str]:
    """Private names of tuner a test imports, or reads off a tuner module it imported."""
    modules, found = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tuner"):
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    found.append(f"{node.module}.{alias.name}")
                modules.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            modules |= {a.asname or a.name for a in node.names if a.name.startswith("tuner")}
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
            and node.value.id in modules and node.attr.startswith("_")
            and not node.attr.startswith("__")
        ):  # fmt: skip
            found.append(f"{node.value.id}.{node.attr}")
    return found


@pytest.mark.parametrize("path", TESTS, ids=[str(p.relative_to(ROOT)) for p in TESTS])
def test_tests_use_public_names_only(path):
    found = _private_uses(ast.parse(path.read_text(encoding="utf-8")))
    assert found == [], f"{path.name} uses private names"
