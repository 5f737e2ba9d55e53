"""The ``tuner`` command: check, verify, evaluate, design, reproduce, bench, table, batch, sweep.

``check``, ``verify``, ``evaluate``, ``design``, ``bench`` and ``table`` are thin layers over
:mod:`tuner.api` (the same calls a script makes, so the same results and errors): what is left
here is parsing options and printing. ``reproduce``, ``batch``, ``sweep``, ``identify`` and
``simulate`` drive their own modules (:mod:`tuner.reproduce`, :mod:`tuner.batch`, ...).

Exit codes: 0 success (for ``verify``: the design passed), 1 ``verify`` found the design failing,
2 bad input (a clear message on standard error, no traceback), 130 interrupted. With ``--json``
standard output holds only the JSON document; logs go to standard error.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tuner import __version__, api, files
from tuner.designs import Design
from tuner.errors import SpecError, TunerError
from tuner.spec.problem import Loop, Problem
from tuner.spec.specs import ControllerStructure, Objective

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = _parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv  # the command as typed, for "regenerate with" lines
    try:
        return args.run(args)
    except TunerError as exc:
        print(f"tuner: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        # Output folders that cannot be written, and the like: a message, not a traceback.
        print(
            f"tuner: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "),
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("tuner: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tuner", description="Robust controller tuning for uncertain plants, certified."
    )
    parser.add_argument("--version", action="version", version=f"tuner {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    check = commands.add_parser("check", help="validate a problem file and summarise it")
    check.add_argument("problem", help="problem file (TOML)")
    check.add_argument("--json", action="store_true", help="print JSON only")
    check.set_defaults(run=_check)

    for name, run, text in (
        ("verify", _verify, "certify a design against every spec of a loop"),
        ("evaluate", _evaluate, "score a design's step responses over the plant family"),
    ):
        sub = commands.add_parser(name, help=text)
        sub.add_argument("problem", help="problem file (TOML)")
        sub.add_argument("--loop", required=True, help="loop name")
        sub.add_argument(
            "--design", required=True, help="design file (JSON) or a reference name of the loop"
        )
        sub.add_argument("--json", action="store_true", help="print JSON only")
        sub.set_defaults(run=run)

    design = commands.add_parser("design", help="design a controller for a loop, certified")
    design.add_argument("problem", help="problem file (TOML)")
    design.add_argument(
        "--loop", required=True, action="append", help="loop name (repeatable), or 'all'"
    )
    design.add_argument(
        "--method", default="qft", choices=["qft", "hinf", "hinf-robust"], help="design method"
    )
    design.add_argument(
        "--structure",
        help="hinf-robust: pid (default) or order-N (strictly proper unless --proper)",
    )
    design.add_argument("--proper", action="store_true", help="hinf-robust order-N: proper")
    design.add_argument(
        "--init", help="hinf-robust: auto (default), hinf-reduced, loop-shaping or qft"
    )
    design.add_argument(
        "--order", type=int, help="hinf: reduce the controller to N states (default: full order)"
    )
    design.add_argument(
        "--plant", help="hinf: the plant to synthesise for, 'nominal' (default) or 'K=0.9,T=0.2'"
    )
    design.add_argument(
        "--controller", help="controller structure: pid, pid-filter, lead-lag (default: pid)"
    )
    design.add_argument("--zeros", type=int, help="lead-lag: number of real zeros (default 1)")
    design.add_argument("--poles", type=int, help="lead-lag: number of real poles (default 1)")
    design.add_argument("--integrator", action="store_true", help="lead-lag: add an integrator")
    design.add_argument("--filter", type=float, help="pid-filter: fixed derivative filter N")
    design.add_argument("--prefilter", help="none, first-order or second-order")
    design.add_argument(
        "--objective", help="hf-gain (default), crossover, or 'hf-gain=1,crossover=0.1'"
    )
    design.add_argument("--frequencies", help="design frequencies, comma-separated (rad/s)")
    design.add_argument(
        "--limit", action="append", default=[], metavar="GAIN=LOW:HIGH", help="limit a named gain"
    )
    design.add_argument("--starts", type=int, default=None, help="multi-start points")
    design.add_argument("--seed", type=int, default=None, help="seed of the starting points")
    design.add_argument("--json", action="store_true", help="print the JSON record only")
    design.add_argument(
        "--out", type=Path, help="also write the record here (JSON; a folder for several loops)"
    )
    design.add_argument(
        "--compare", action="store_true", help="score the design beside the loop's references"
    )
    design.add_argument("--plot", type=Path, help="also draw the design's figures into this folder")
    design.set_defaults(run=_design)

    reproduce = commands.add_parser("reproduce", help="recompute a paper's published tables")
    reproduce.add_argument("name", help="reproduction name (e.g. paper) or file")
    reproduce.add_argument("--json", action="store_true", help="print JSON only")
    reproduce.add_argument("--out", type=Path, help="also write the records and tables here")
    reproduce.set_defaults(run=_reproduce)

    identify = commands.add_parser(
        "identify", help="identify a robot's joint plants K/(s(Ts+1)) from voltage steps"
    )
    identify.add_argument("robot", help="robot file (TOML), e.g. problems/robots/puma560.toml")
    identify.add_argument("--joints", default="1,2,3", help="joint numbers, comma-separated")
    identify.add_argument("--points", type=int, required=True, help="operating points per joint")
    identify.add_argument("--specs", help="template problem: each loop's specs are copied from it")
    identify.add_argument("--seed", type=int, help="seed of the operating points and the noise")
    identify.add_argument("--noise", type=float, help="encoder noise, rad (standard deviation)")
    identify.add_argument(
        "--out", type=Path, help="write the problem here (TOML), and the fits beside it (.json)"
    )
    identify.add_argument("--json", action="store_true", help="print the fits as JSON only")
    identify.set_defaults(run=_identify)

    simulate = commands.add_parser(
        "simulate", help="run joint designs on the nonlinear robot, all joints at once"
    )
    simulate.add_argument("robot", help="robot file (TOML)")
    simulate.add_argument(
        "--designs", nargs="+", required=True, type=Path, help="design files or folders of them"
    )
    simulate.add_argument(
        "--problem", help="the identified problem of the designs (adds the linear predictions)"
    )
    simulate.add_argument("--configurations", type=int, help="step tests at this many configs")
    simulate.add_argument("--step", type=float, help="step size of every joint, rad")
    simulate.add_argument("--horizon", type=float, help="simulated time per case, s")
    simulate.add_argument("--seed", type=int, help="seed of the configurations")
    simulate.add_argument("--out", type=Path, help="write validation.json and README.md here")
    simulate.add_argument("--plot", type=Path, help="draw every case's trajectories here")
    simulate.add_argument("--json", action="store_true", help="print JSON only")
    simulate.set_defaults(run=_simulate)

    bench = commands.add_parser("bench", help="every design method on every loop, scored alike")
    bench.add_argument("problem", help="problem file (TOML)")
    bench.add_argument(
        "--methods", help="comma-separated methods (default: every available one, and reference)"
    )
    bench.add_argument("--loop", action="append", help="loop name (repeatable; default: all)")
    bench.add_argument("--out", type=Path, help="output folder (default: results/PROBLEM_NAME)")
    bench.add_argument("--samples", type=int, help="random plants scored per loop")
    bench.add_argument("--seed", type=int, help="seed of the random plants")
    bench.add_argument("--no-plots", action="store_true", help="write no figures")
    bench.add_argument(
        "--robot",
        type=Path,
        help="robot file (e.g. problems/robots/puma560.toml): also validate every method's "
        "joint designs on the nonlinear robot (PROBLEM should be its identified problem)",
    )
    bench.set_defaults(run=_bench)

    table = commands.add_parser("table", help="render benchmark records as a table")
    table.add_argument("records", help="records file (JSON lines, from tuner bench)")
    table.add_argument("--format", default="markdown", choices=["markdown", "latex", "csv"])
    table.add_argument(
        "--layout", default="summary", choices=["summary", "paper", "versus", "robot"]
    )
    table.set_defaults(run=_table)

    batch = commands.add_parser(
        "batch", help="run a plan: problems x loops x methods x option grids, in parallel"
    )
    batch.add_argument("plan", help="plan file (TOML), e.g. problems/plans/manipulator-batch.toml")
    batch.add_argument("--out", type=Path, help="output folder (default: results/batch/PLAN_NAME)")
    batch.add_argument("--workers", type=int, default=1, help="parallel worker processes")
    batch.add_argument(
        "--scheduler", help="run on Dask: a scheduler address, or 'local' for a LocalCluster"
    )
    batch.add_argument("--resume", action="store_true", help="skip the tasks done before")
    batch.set_defaults(run=_batch)

    sweep = commands.add_parser(
        "sweep", help="optuna study over a design space (or 'sweep show STUDY': its state)"
    )
    sweep.add_argument("space", help="space file (TOML), or 'show'")
    sweep.add_argument("study", nargs="?", help="with 'show': the study name")
    sweep.add_argument("--out", type=Path, help="output folder (default: results/sweep/NAME)")
    sweep.add_argument("--storage", help="optuna storage URL (default: sqlite in --out)")
    sweep.add_argument("--trials", type=int, help="trials the study should hold in total")
    sweep.add_argument("--timeout", type=float, help="stop starting trials after this many s")
    sweep.add_argument("--workers", type=int, default=1, help="parallel worker processes")
    sweep.add_argument(
        "--scheduler", help="run on Dask: a scheduler address, or 'local' for a LocalCluster"
    )
    sweep.set_defaults(run=_sweep)
    return parser


# --- commands ----------------------------------------------------------------------------------


def _check(args: argparse.Namespace) -> int:
    problem = api.load(args.problem)
    summary = _problem_summary(problem)
    if args.json:
        sys.stdout.write(files.dumps(summary))
        return EXIT_OK
    print(f"{problem.source}: problem {problem.name!r} is valid, {len(problem.loops)} loop(s)")
    for name, info in summary["loops"].items():
        box = ", ".join(f"{k} in {v}" for k, v in info["parameters"].items())
        print(f"  {name}: P(s) = {info['plant']}  ({box or 'no parameters'})")
        for spec in info["qft"]:
            print(f"    qft  {spec}")
        for weight, text in info["hinf"].items():
            print(f"    hinf {weight} = {text}")
        if info["references"]:
            print(f"    references: {', '.join(info['references'])}")
    return EXIT_OK


def _verify(args: argparse.Namespace) -> int:
    problem, loop, design = _load_design_args(args)
    certificate = api.verify(loop, design)
    if args.json:
        record = {
            "problem": problem.name,
            "loop": loop.name,
            **_design_head(design),
            "certificate": certificate.to_dict(),
        }
        sys.stdout.write(files.dumps(record))
    else:
        _print_certificate(loop, design, certificate)
    return EXIT_OK if certificate.passed else EXIT_FAILED


def _evaluate(args: argparse.Namespace) -> int:
    problem, loop, design = _load_design_args(args)
    evaluation = api.evaluate(loop, design)
    if args.json:
        record = {
            "problem": problem.name,
            "loop": loop.name,
            **_design_head(design),
            **evaluation.to_dict(),
        }
        sys.stdout.write(files.dumps(record))
        return EXIT_OK
    print(
        f"{loop.name}: step response of {design.method} over {evaluation.horizon:g} s "
        f"(error {evaluation.error_signal})"
    )
    rows = [{**r["parameters"], **r["indices"]} for r in evaluation.to_dict()["corners"]]
    print(_text_table(rows))
    summary = evaluation.to_dict()["random"]
    print(f"{summary['count']} random plants (seed {summary['seed']}):")
    print(_text_table([{"": k, **summary[k]} for k in ("worst", "mean")]))
    return EXIT_OK


def _design(args: argparse.Namespace) -> int:
    problem = api.load(args.problem)
    names = list(problem.loops) if args.loop == ["all"] else args.loop
    loops = [problem.loop(name) for name in names]
    options = {"hinf": _hinf_options, "hinf-robust": _robust_options, "qft": _qft_options}
    method_options = options[args.method](args)
    documents, comparisons = [], []
    for loop in loops:
        print(f"tuner: designing {loop.name} ...", file=sys.stderr)
        record = api.design(loop, args.method, **method_options)
        documents.append({"problem": problem.name, **record.to_dict()})
        if args.compare:
            comparisons += _comparison(loop, record)
        if args.plot is not None:
            _plot_design(loop, record, args.plot / loop.name if len(loops) > 1 else args.plot)
        if not args.json:
            _print_design(loop, record)
    if args.out is not None:
        _write_designs(args.out, problem, documents, comparisons, len(loops) > 1, args.argv)
    if args.json:
        output = documents[0] if len(documents) == 1 else documents
        if comparisons:
            output = {"designs": documents, "comparison": comparisons}
        sys.stdout.write(files.dumps(output))
    elif comparisons:
        print(_comparison_text(comparisons))
    certified = all(d["status"] == "certified" for d in documents)
    return EXIT_OK if certified else EXIT_FAILED


def _qft_options(args: argparse.Namespace) -> dict[str, Any]:
    """The QFT designer's options from the command line (refusing other methods' options)."""
    from tuner import settings

    for option, value in (("--order", args.order), ("--plant", args.plant)):
        if value is not None:
            raise SpecError(f"{option} is an option of --method hinf", got=value)
    robust = (("--structure", args.structure), ("--init", args.init), ("--proper", args.proper))
    for option, value in robust:
        if value:
            raise SpecError(f"{option} is an option of --method hinf-robust", got=value)
    return {
        "controller": _structure_option(args),
        "prefilter": args.prefilter,
        "objective": Objective.parse(args.objective) if args.objective else None,
        "frequencies": _float_list(args.frequencies, "--frequencies"),
        "limits": dict(_limit_option(text) for text in args.limit),
        "starts": settings.QFT_STARTS if args.starts is None else args.starts,
        "seed": settings.QFT_SEED if args.seed is None else args.seed,
    }


def _hinf_options(args: argparse.Namespace) -> dict[str, Any]:
    """The full-order H∞ designer's options (refusing the QFT options)."""
    qft_only = {
        "--controller": args.controller, "--zeros": args.zeros, "--poles": args.poles,
        "--filter": args.filter, "--prefilter": args.prefilter, "--objective": args.objective,
        "--frequencies": args.frequencies, "--starts": args.starts, "--seed": args.seed,
        "--integrator": args.integrator or None, "--limit": args.limit or None,
    }  # fmt: skip
    given = [option for option, value in qft_only.items() if value is not None]
    if given:
        raise SpecError(f"{', '.join(given)}: QFT option(s), not used by --method hinf")
    if args.order is not None and args.order < 0:
        raise SpecError("--order", expected="a number of states >= 0", got=args.order)
    return {"plant": _plant_option(args.plant), "order": args.order}


def _robust_options(args: argparse.Namespace) -> dict[str, Any]:
    """The robust fixed-order H∞ designer's options (refusing the others')."""
    others = {
        "--controller": args.controller, "--zeros": args.zeros, "--poles": args.poles,
        "--prefilter": args.prefilter, "--objective": args.objective, "--order": args.order,
        "--frequencies": args.frequencies, "--starts": args.starts, "--seed": args.seed,
        "--limit": args.limit or None, "--plant": args.plant,
    }  # fmt: skip
    given = [option for option, value in others.items() if value is not None]
    if given:
        raise SpecError(f"{', '.join(given)}: not option(s) of --method hinf-robust")
    return {
        "structure": args.structure or "pid", "proper": args.proper,
        "integrator": args.integrator, "filter": args.filter, "init": args.init or "auto",
    }  # fmt: skip


def _plant_option(text: str | None) -> str | dict[str, float]:
    """``nominal`` or ``K=0.9,T=0.2`` (parameter values) for ``--plant``."""
    if text is None or text.strip() == "nominal":
        return "nominal"
    values = {}
    for part in text.split(","):
        name, _, value = part.partition("=")
        try:
            values[name.strip()] = float(value)
        except ValueError:
            raise SpecError(
                "--plant", expected="'nominal' or NAME=VALUE,... (e.g. K=0.9,T=0.2)", got=text
            ) from None
        if not math.isfinite(values[name.strip()]):
            raise SpecError("--plant: values must be finite", got=text)
    return values


def _comparison(loop: Loop, record: Design) -> list[dict[str, Any]]:
    from tuner.harness import compare

    designs = {"tuner": record}
    designs.update({name: ref.design(loop.name) for name, ref in loop.references.items()})
    return compare.rows(loop, designs)


def _comparison_text(comparisons: list[dict[str, Any]]) -> str:
    rows = []
    for c in comparisons:
        row = {"loop": c["loop"], "design": c["design"], "certified": c["certified"]}
        row.update({k: v for k, v in c["gains"].items() if k in ("kp", "ki", "kd", "alpha")})
        row["hf gain"] = c["hf_gain"]
        row.update({f"{k} dB": v for k, v in c["margins_db"].items()})
        row.update({f"worst {k}": c["worst"][k] for k in ("iae", "itae", "peak_effort")})
        rows.append(row)
    columns = list(dict.fromkeys(k for r in rows for k in r))
    return _text_table([{k: r.get(k) for k in columns} for r in rows])


def _write_designs(
    out: Path, problem: Problem, documents, comparisons, several: bool, command_line: list[str]
) -> None:
    from tuner import settings

    if not several and not comparisons:
        files.write_text(out, files.dumps(documents[0]))
        print(f"tuner: wrote {out}", file=sys.stderr)
        return
    for document in documents:
        files.write_text(out / f"{document['loop']}.json", files.dumps(document))
    if comparisons:
        files.write_text(out / "comparison.json", files.dumps(comparisons))
        command = " ".join(["tuner", *command_line])
        files.write_text(
            out / "README.md",
            f"# {' and '.join(sorted({d['method'] for d in documents}))} designs for "
            f"{problem.name}\n\nRegenerate with `{command}` "
            "(or `make demo`).\n\nEach designed controller beside the problem's reference "
            "designs, all scored alike: the independent certificate's margins (dB, positive = "
            "met) and the worst step-response indices over the corners and "
            f"{settings.EVALUATE_RANDOM_SAMPLES} random plants.\n\n"
            f"```\n{_comparison_text(comparisons)}\n```\n",
        )
    print(f"tuner: wrote {len(documents)} design(s) into {out}", file=sys.stderr)


def _structure_option(args: argparse.Namespace):
    lead_lag_only = {"--zeros": args.zeros, "--poles": args.poles}
    if args.controller is None:
        if any(v is not None for v in lead_lag_only.values()) or args.integrator or args.filter:
            raise SpecError("structure options need --controller", expected="--controller NAME")
        return None
    return ControllerStructure(
        args.controller,
        zeros=1 if args.zeros is None else args.zeros,
        poles=1 if args.poles is None else args.poles,
        integrator=args.integrator,
        filter=args.filter,
    )


def _float_list(text: str | None, option: str) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise SpecError(f"{option}: not a comma-separated list of numbers", got=text) from None
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise SpecError(f"{option}: frequencies must be positive and finite", got=text)
    return values


def _limit_option(text: str) -> tuple[str, tuple[float, float]]:
    name, _, bounds = text.partition("=")
    low, _, high = bounds.partition(":")
    try:
        return name.strip(), (float(low), float(high))
    except ValueError:
        raise SpecError("--limit", expected="GAIN=LOW:HIGH, e.g. kd=0.1:3", got=text) from None


def _print_design(loop: Loop, record: Design) -> None:
    info = record.info
    if record.method == "hinf":
        _print_hinf(loop, record)
        return
    if record.method == "hinf-robust":
        _print_robust(loop, record)
        return
    print(
        f"{loop.name}: qft {info['structure']} + {info['prefilter_structure']} prefilter, "
        f"objective {info['objective']}: {record.status.upper()} "
        f"after {info['iterations']} round(s), {info['timings']['total']:.2f} s"
    )
    print("  gains: " + ", ".join(f"{k} = {v:.5g}" for k, v in info["gains"].items()))
    print(f"  high-frequency gain: {info['hf_gain']:.5g}")
    print(f"  C(s) = {_tf_text(record.controller)}")
    if record.prefilter is not None:
        print(f"  F(s) = {_tf_text(record.prefilter)}")
    rows = [
        {
            "spec": spec["name"],
            "": {True: "ok", False: "FAIL", None: "info"}[spec["passed"]],
            "margin dB": spec["margin_db"],
            "w rad/s": spec["frequency"],
        }
        for spec in info["certificate"]["specs"]
    ]
    print(_text_table(rows))
    for item in info.get("diagnosis", []):
        print(f"  diagnosis: {item}")


def _print_robust(loop: Loop, record: Design) -> None:
    info = record.info
    print(
        f"{loop.name}: hinf-robust {info['structure']['name']} over the box: "
        f"{record.status.upper()}, {info['timings']['total']:.2f} s"
    )
    if "gamma_worst" in info:
        worst = info["worst_plant"]
        print(
            f"  gamma_worst = {info['gamma_worst']:.6g} (certified) at {worst['parameters']}, "
            f"{worst['frequency']:.4g} rad/s; nominal {info['gamma_nominal']:.6g}; design set "
            f"{info['gamma_design_set']:.6g}; {info['iterations']} iterations, {info['stop']}"
        )
        if info["gains"]:
            print("  gains: " + ", ".join(f"{k} = {v:.5g}" for k, v in info["gains"].items()))
        print(f"  C(s) = {_tf_text(record.controller)}")
    for item in info.get("diagnosis", []):
        print(f"  diagnosis: {item}")


def _print_hinf(loop: Loop, record: Design) -> None:
    info = record.info
    print(
        f"{loop.name}: hinf mixed sensitivity at {info['plant']['parameters']}: "
        f"{record.status.upper()}, {info['timings']['total']:.2f} s"
    )
    if "gamma" in info:
        worst = info["worst_case_norm"]
        print(
            f"  gamma = {info['gamma']:.6g} achieved (LMI optimum {info['gamma_optimal']:.6g},"
            f" built for {info['gamma_bound']:.6g} by the {info['route']} route); order "
            f"{info['order']} (full {info['full_order']}); worst over the samples "
            f"{worst['value']:.6g} at {worst['parameters']}"
        )
        print(f"  C(s) = {_tf_text(record.controller)}")
    for item in info.get("diagnosis", []):
        print(f"  diagnosis: {item}")


def _tf_text(tf) -> str:
    def poly_text(coefficients) -> str:
        n = len(coefficients) - 1
        terms = [
            f"{c:.5g}" + (f" s^{n - k}" if n - k > 1 else " s" if n - k == 1 else "")
            for k, c in enumerate(coefficients)
            if c != 0
        ]
        return " + ".join(terms) or "0"

    return f"({poly_text(tf.num)}) / ({poly_text(tf.den)})"


def _plot_design(loop: Loop, record: Design, folder: Path) -> None:
    from tuner.report import plot

    draw = plot.hinf_figures if record.method == "hinf" else plot.design_figures
    written = draw(loop, record, folder)
    print(f"tuner: wrote {len(written)} figure(s) into {folder}", file=sys.stderr)


def _reproduce(args: argparse.Namespace) -> int:
    from tuner.harness import reproduce as reproduce_mod

    reproduction = reproduce_mod.load(args.name)
    records = reproduce_mod.reproduce(reproduction)
    if args.json and args.out is None:
        sys.stdout.write(files.dumps(records))
        return EXIT_OK
    certificates = reproduce_mod.certify_references(reproduction.problem)
    text = _reproduction_text(reproduction, records, certificates)
    if args.out is not None:
        _write_reproduction(args.out, reproduction, records, certificates, text)
    sys.stdout.write(files.dumps(records) if args.json else text + "\n")
    return EXIT_OK


def _bench(args: argparse.Namespace) -> int:
    from tuner.harness import bench

    problem = api.load(args.problem)
    for option in ("samples", "seed"):
        value = getattr(args, option)
        if value is not None and value < 0:
            raise SpecError(f"--{option} must be >= 0", got=value)
    methods = None
    if args.methods is not None:
        methods = [name.strip() for name in args.methods.split(",") if name.strip()]
    out = args.out if args.out is not None else Path("results") / problem.name
    result = api.bench(
        problem, methods, samples=args.samples, seed=args.seed, loops=args.loop,
        log=bench.progress,
    )  # fmt: skip
    command = " ".join(["tuner", *args.argv])
    written = api.write_results(
        result, out, command=command, plots=not args.no_plots, log=bench.progress
    )
    if args.robot is not None:
        written += _robot_validation(args.robot, problem, result, out)
    bench.progress(f"wrote {len(written)} file(s) into {out}")
    print(api.table(result.records), end="")
    return EXIT_OK


def _robot_validation(path: Path, problem: Problem, result, out: Path) -> list[Path]:
    """``tuner bench --robot``: every method's joint designs on the nonlinear robot, as records
    (robot.jsonl) and tables (robot.md/.tex/.csv)."""
    from tuner.harness import bench
    from tuner.report import tables
    from tuner.robot import model as robot_model
    from tuner.robot import simulate

    robot = robot_model.load(path)
    bench.progress(f"validating every method's joint designs on {robot.name}")
    records = simulate.bench_records(robot, problem, result.designs)
    written, _ = bench.write_records(out, "robot.jsonl", records, [tables.ROBOT_LAYOUT])
    return written


def _table(args: argparse.Namespace) -> int:
    sys.stdout.write(api.table(args.records, args.format, args.layout))
    return EXIT_OK


def _batch(args: argparse.Namespace) -> int:
    from tuner.runs import batch

    plan = batch.load(args.plan)
    out = args.out if args.out is not None else Path("results") / "batch" / plan.name
    try:
        outcome = batch.run(
            plan, out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
            log=batch.progress,
        )  # fmt: skip
    except KeyboardInterrupt:
        batch.progress(f"interrupted; the finished tasks are in {out / batch.TASKS}, --resume")
        raise
    command = " ".join(["tuner", *args.argv])
    written = batch.write(plan, outcome, out, command=command)
    batch.progress(f"wrote {len(written)} file(s) into {out}")
    print(api.table(outcome.records), end="")
    return EXIT_OK


def _sweep(args: argparse.Namespace) -> int:
    from tuner.runs import sweep

    if args.space == "show":
        if not args.study:
            raise SpecError("tuner sweep show needs the study name", expected="sweep show STUDY")
        out = args.out if args.out is not None else Path("results") / "sweep" / args.study
        storage = args.storage or sweep.default_storage(out)
        sys.stdout.write(sweep.summary(sweep.load_study(args.study, storage), storage))
        return EXIT_OK
    if args.study is not None:
        raise SpecError("unexpected argument", expected="tuner sweep SPACE.toml", got=args.study)
    sweep.check_trials(args.trials, args.timeout)
    space = sweep.load(args.space)
    out = args.out if args.out is not None else Path("results") / "sweep" / space.name
    storage = args.storage or sweep.default_storage(out)
    command = " ".join(["tuner", *args.argv])
    try:
        seconds = sweep.run(
            space, storage, trials=args.trials, timeout=args.timeout, workers=args.workers,
            scheduler=args.scheduler,
        )  # fmt: skip
    except BaseException:  # Ctrl-C too: every finished trial is in the storage, and in the report
        # Unless the study was never made (a bad storage): then the error says why, not this.
        with contextlib.suppress(SpecError):
            _sweep_report(space, storage, out, command)
        raise
    study = _sweep_report(space, storage, out, command)
    sweep.progress(f"{len(study.trials)} trial(s) in the study; this run took {seconds:.1f} s")
    sys.stdout.write(sweep.summary(study, storage))
    return EXIT_OK


def _sweep_report(space, storage: str, out: Path, command: str):
    """Write the sweep's report from its study (as it is in the storage); the study."""
    from tuner.runs import sweep

    study = sweep.load_study(space.name, storage)
    written = sweep.report(study, out, command=command, storage=storage)
    sweep.progress(f"wrote {len(written)} file(s) into {out}")
    return study


# --- helpers -----------------------------------------------------------------------------------


def _load_design_args(args: argparse.Namespace) -> tuple[Problem, Loop, Design]:
    problem = api.load(args.problem)
    loop = problem.loop(args.loop)
    if args.design in loop.references:
        return problem, loop, loop.reference(args.design).design(loop.name)
    path = Path(args.design)
    if not path.exists() and path.suffix != ".json":
        raise SpecError(
            f"{args.design!r} is neither a design file nor a reference of loop {loop.name!r}",
            expected=f"a JSON file or one of {sorted(loop.references)}",
        )
    design = api.as_design(path)
    if design.loop is not None and design.loop != loop.name:
        print(
            f"tuner: note: design file is for loop {design.loop!r}, used on {loop.name!r}",
            file=sys.stderr,
        )
    return problem, loop, design


def _design_head(design: Design) -> dict[str, Any]:
    head = design.to_dict()
    return {"design": {k: head[k] for k in ("method", "status", "controller", "prefilter")}}


def _problem_summary(problem: Problem) -> dict[str, Any]:
    loops = {}
    for name, loop in problem.loops.items():
        qft = [f"{m.kind}: {m.bound.text}" + _band_text(m.band) for m in loop.qft.magnitudes]
        if loop.qft.tracking is not None:
            t = loop.qft.tracking
            qft.append(f"tracking: {t.lower.text} .. {t.upper.text}" + _band_text(t.band))
        hinf = {k: getattr(loop.hinf, k).text for k in ("WS", "WU", "WT") if getattr(loop.hinf, k)}
        loops[name] = {
            "plant": loop.plant.expression.text,
            "parameters": {p.name: [p.low, p.high] for p in loop.plant.parameters},
            "nominal": dict(loop.plant.nominal),
            "qft": qft,
            "hinf": hinf,
            "evaluate": {"horizon": loop.evaluate.horizon, "samples": loop.evaluate.samples},
            "references": sorted(loop.references),
        }
    return {"problem": problem.name, "source": problem.source, "loops": loops}


def _band_text(band) -> str:
    parts = []
    if band.low > 0:
        parts.append(f"from {band.low:g}")
    if math.isfinite(band.high):
        parts.append(f"up to {band.high:g}")
    return f" ({', '.join(parts)} rad/s)" if parts else ""


def _print_certificate(loop: Loop, design: Design, certificate) -> None:
    verdict = "PASSED" if certificate.passed else "FAILED"
    samples, grid = certificate.samples, certificate.grid
    print(
        f"{loop.name}: {design.method} {verdict} on {samples['count']} plants x "
        f"{grid['points']} frequencies ({grid['low']:.3g} to {grid['high']:.3g} rad/s)"
    )
    st = certificate.stability
    state = "stable" if st.passed else f"UNSTABLE on {st.unstable_samples} plant(s)"
    print(
        f"  closed loop {state}; rightmost pole Re = {st.worst_real_part:.4g} at {st.parameters}"
        + ("" if st.prefilter_stable else "; prefilter UNSTABLE")
    )
    rows = []
    for spec in certificate.specs:
        mark = {True: "ok", False: "FAIL", None: "info"}[spec.passed]
        rows.append(
            {
                "spec": spec.name,
                "": mark,
                "margin dB": spec.margin_db,
                "w rad/s": spec.frequency,
                "value": spec.value,
                "limit": spec.limit,
                "at": ""
                if spec.parameters is None
                else " ".join(f"{k}={v:.4g}" for k, v in spec.parameters.items()),
            }
        )
    print(_text_table(rows))


def _text_table(rows: list[dict[str, Any]]) -> str:
    """A fixed-width text table of dict rows (numbers to 4 significant figures)."""
    if not rows:
        return ""
    columns = list(rows[0])
    cells = [[_cell(row.get(c)) for c in columns] for row in rows]
    widths = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)).rstrip()]
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)).rstrip() for r in cells]
    return "\n".join("  " + line for line in lines)


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.4g}"
    return str(value)


def _reproduction_text(reproduction, records: list[dict[str, Any]], certificates) -> str:
    blocks = []
    names = reproduction.problem.loops[next(iter(reproduction.problem.loops))].plant.names
    for table in reproduction.tables:
        for variant in reproduction.variants:
            rows = [r for r in records if r["table"] == table.id and r["variant"] == variant]
            body = []
            for r in rows:
                row = {"link": r["link"], **{n: r[n] for n in names}}
                for index in ("ise", "iae", "itae"):
                    row[index] = r[index]
                    row[f"paper {index}"] = r[f"paper_{index}"]
                    row[f"{index} err %"] = 100 * r[f"rel_err_{index}"]
                row["flag"] = "*" if r["flag"] else ""
                body.append(row)
            worst = max(abs(r[f"rel_err_{i}"]) for r in rows for i in ("iae", "itae"))
            blocks.append(
                f"Table {table.id} ({table.title}), variant {variant}: "
                f"worst IAE/ITAE error {100 * worst:.2f} %\n{_text_table(body)}"
            )
        flagged = sorted({r["flag"] for r in records if r["table"] == table.id and r["flag"]})
        if flagged:
            blocks.append("  * corrected transcription: " + "; ".join(flagged))
        if table.note:
            blocks.append(f"  note: {table.note}")
    blocks.append(
        "Certificates of the published designs against their loops' specs "
        "(margins in dB, positive = met; hinf_norm is the mixed-sensitivity norm, reported):\n"
        + _text_table(certificates)
    )
    return "\n\n".join(blocks)


def _write_reproduction(out: Path, reproduction, records, certificates, text: str) -> None:
    command = f"tuner reproduce {Path(reproduction.source).stem} --out {out}"
    files.write_text(out / "reproduction.json", files.dumps(records))
    files.write_text(out / "certificates.json", files.dumps(certificates))
    files.write_text(
        out / "README.md",
        f"# Reproduction of {Path(reproduction.source).name}\n\n"
        f"Regenerate with `{command}` (or `make demo`).\n\n```\n{text}\n```\n",
    )
    print(f"tuner: wrote reproduction.json, certificates.json, README.md in {out}", file=sys.stderr)


# --- robot: identify, simulate -----------------------------------------------------------------


def _identify(args: argparse.Namespace) -> int:
    from tuner import settings
    from tuner.robot import identify, model

    robot = model.load(args.robot)
    joints = _joint_list(args.joints)
    result = identify.identify(
        robot,
        joints,
        args.points,
        seed=settings.IDENTIFY_SEED if args.seed is None else args.seed,
        noise=settings.IDENTIFY_NOISE if args.noise is None else args.noise,
    )
    report = result.to_dict()
    if args.out is not None:
        command = " ".join(["tuner", *args.argv])
        identify.write_problem(result, args.out, specs=args.specs, command=command)
        files.write_text(args.out.with_suffix(".json"), files.dumps(report))
        print(f"tuner: wrote {args.out} and {args.out.with_suffix('.json')}", file=sys.stderr)
    if args.json:
        sys.stdout.write(files.dumps(report))
        return EXIT_OK
    print(_identification_text(result))
    return EXIT_OK


def _identification_text(result) -> str:
    rows = [
        {
            "joint": e.joint,
            "step V": e.step,
            "K": e.fit.K,
            "T": e.fit.T,
            "nrmse": e.fit.nrmse,
            "resid/noise": e.noise_ratio,
            "explained": e.explained,
            "physical K": e.physical_K,
            "physical T": e.physical_T,
        }
        for e in result.experiments
    ]
    box = [
        {"loop": f"joint{j}", "K": str(result.interval(j, "K")), "T": str(result.interval(j, "T"))}
        for j in result.joints
    ]
    return (
        f"{result.robot}: K/(s(Ts+1)) fitted to {len(rows)} step response(s)\n"
        f"{_text_table(rows)}\nintervals (covering every fit, padded {100 * result.pad:g} %):\n"
        f"{_text_table(box)}"
    )


def _joint_list(text: str) -> list[int]:
    try:
        return [int(part) for part in text.split(",")]
    except ValueError:
        raise SpecError(
            "--joints: not a comma-separated list of joint numbers", expected="e.g. 1,2,3", got=text
        ) from None


def _simulate(args: argparse.Namespace) -> int:
    from tuner import settings
    from tuner.robot import model, simulate

    robot = model.load(args.robot)
    designs = [api.as_design(path) for path in _design_files(args.designs)]
    problem = api.load(args.problem) if args.problem else None
    options = {
        "configurations": settings.SIM_CONFIGURATIONS
        if args.configurations is None
        else args.configurations,
        "seed": settings.SIM_SEED if args.seed is None else args.seed,
        "step": settings.SIM_STEP if args.step is None else args.step,
        "horizon": settings.SIM_HORIZON if args.horizon is None else args.horizon,
    }
    validation = simulate.validate(robot, designs, problem=problem, **options)
    text = _validation_text(validation)
    if args.out is not None:
        command = " ".join(["tuner", *args.argv])
        files.write_text(args.out / "validation.json", files.dumps(validation.to_dict()))
        files.write_text(
            args.out / "README.md",
            f"# Nonlinear validation on {robot.name}\n\nRegenerate with `{command}` (or `make "
            f"robot`).\n\nEvery designed joint on the full coupled model (pinocchio), all at "
            f"once, voltage limits on; `linear` columns: the same run on the identified nominal "
            f"plants without limits. Integration: solve_ivp {settings.SIM_METHOD}, rtol "
            f"{settings.SIM_RTOL:g}, atol {settings.SIM_ATOL:g}.\n\n```\n{text}\n```\n",
        )
        print(f"tuner: wrote validation.json and README.md in {args.out}", file=sys.stderr)
    if args.plot is not None:
        from tuner.report import plot

        for case in validation.cases:
            plot.robot_case(case, args.plot / f"{case.scenario.name}.png", robot=robot.name)
        print(f"tuner: wrote {len(validation.cases)} figure(s) into {args.plot}", file=sys.stderr)
    if args.json:
        sys.stdout.write(files.dumps(validation.to_dict()))
    else:
        print(text)
    return EXIT_OK if validation.stable else EXIT_FAILED


def _design_files(paths: list[Path]) -> list[Path]:
    found = []
    for path in paths:
        if path.is_dir():
            inside = sorted(path.glob("joint*.json"))
            if not inside:
                raise SpecError("no design files (joint*.json) in the folder", source=str(path))
            found += inside
        else:
            found.append(path)
    return found


def _validation_text(validation) -> str:
    from tuner.robot import simulate

    columns = ("iae", "itae", "overshoot", "settling_time", "peak_voltage", "saturated_time")
    rows = []
    for row in simulate.summary_rows(validation):
        out = {"case": row["case"], "joint": row["joint"]}
        for name in columns:
            out[name] = row[name]
            if f"linear {name}" in row:
                out[f"lin {name}"] = row[f"linear {name}"]
        out["settled"] = row["settled"]
        rows.append(out)
    seconds = [c.seconds for c in validation.cases]
    verdict = "every joint settled" if validation.stable else "NOT every joint settled"
    return (
        f"{validation.robot}: {validation.method} designs on joints {validation.joints}, "
        f"{len(validation.cases)} case(s), {verdict}; integration {min(seconds):.2f}-"
        f"{max(seconds):.2f} s per case\n{_text_table(rows)}"
    )
