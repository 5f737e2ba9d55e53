"""The ``tuner`` command: check, verify, evaluate, reproduce.

Exit codes: 0 success (for ``verify``: the design passed), 1 ``verify`` found the design failing,
2 bad input (a clear message on standard error, no traceback), 130 interrupted. With ``--json``
standard output holds only the JSON document; logs go to standard error.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tuner import __version__, files
from tuner.errors import SpecError, TunerError
from tuner.spec import problem as problem_mod
from tuner.spec.design import Design, load_design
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
    design.add_argument("--method", default="qft", choices=["qft"], help="design method")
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
    return parser


# --- commands ----------------------------------------------------------------------------------


def _check(args: argparse.Namespace) -> int:
    problem = problem_mod.load(args.problem)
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
    from tuner.verify import verify

    problem, loop, design = _load_design_args(args)
    certificate = verify(loop, design)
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
    from tuner.evaluate import evaluate

    problem, loop, design = _load_design_args(args)
    evaluation = evaluate(loop, design)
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
    from tuner import settings
    from tuner.designers import qft

    problem = problem_mod.load(args.problem)
    names = list(problem.loops) if args.loop == ["all"] else args.loop
    loops = [problem.loop(name) for name in names]
    kwargs: dict[str, Any] = {
        "controller": _structure_option(args),
        "prefilter": args.prefilter,
        "objective": Objective.parse(args.objective) if args.objective else None,
        "frequencies": _float_list(args.frequencies, "--frequencies"),
        "limits": dict(_limit_option(text) for text in args.limit),
        "starts": settings.QFT_STARTS if args.starts is None else args.starts,
        "seed": settings.QFT_SEED if args.seed is None else args.seed,
    }
    documents, comparisons = [], []
    for loop in loops:
        print(f"tuner: designing {loop.name} ...", file=sys.stderr)
        record = qft.design(loop, **kwargs)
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


def _comparison(loop: Loop, record: Design) -> list[dict[str, Any]]:
    from tuner import compare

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
            f"# QFT designs for {problem.name}\n\nRegenerate with `{command}` "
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
    from tuner import plot

    written = plot.design_figures(loop, record, folder)
    print(f"tuner: wrote {len(written)} figure(s) into {folder}", file=sys.stderr)


def _reproduce(args: argparse.Namespace) -> int:
    from tuner import reproduce as reproduce_mod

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


# --- helpers -----------------------------------------------------------------------------------


def _load_design_args(args: argparse.Namespace) -> tuple[Problem, Loop, Design]:
    problem = problem_mod.load(args.problem)
    loop = problem.loop(args.loop)
    if args.design in loop.references:
        return problem, loop, loop.reference(args.design).design(loop.name)
    path = Path(args.design)
    if not path.exists() and path.suffix != ".json":
        raise SpecError(
            f"{args.design!r} is neither a design file nor a reference of loop {loop.name!r}",
            expected=f"a JSON file or one of {sorted(loop.references)}",
        )
    design = load_design(path)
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


if __name__ == "__main__":
    sys.exit(main())
