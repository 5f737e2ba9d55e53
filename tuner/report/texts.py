"""What the command line prints: texts of problems, certificates, scores and runs (no computing).

Each function takes the data a command has (a problem, a certificate, an evaluation, records)
and returns the text; a design record's own text is its designer's
(:meth:`tuner.designers.base.Designer.lines`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from tuner.certificate import Certificate
from tuner.designs import Design
from tuner.report.text import cell, text_table, verdict
from tuner.scoring import Evaluation
from tuner.spec.problem import Loop, Problem
from tuner.spec.specs import TIME_SPECS, Band


def problem_summary(problem: Problem) -> dict[str, Any]:
    """A problem as plain data: per loop its plant, box, nominal, specs, weights, references."""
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
        if loop.time.present:  # only then, so that summaries of loops without stay as they were
            loops[name]["time"] = {"reference": loop.time.reference, **loop.time.limits()}
            if loop.time.steady_state_error is not None:
                loops[name]["time"]["disturbance"] = loop.time.disturbance
    return {"problem": problem.name, "source": problem.source, "loops": loops}


def _band_text(band: Band) -> str:
    parts = []
    if band.low > 0:
        parts.append(f"from {band.low:g}")
    if math.isfinite(band.high):
        parts.append(f"up to {band.high:g}")
    return f" ({', '.join(parts)} rad/s)" if parts else ""


def problem_text(problem: Problem) -> str:
    """``tuner check``'s summary of a valid problem."""
    lines = [f"{problem.source}: problem {problem.name!r} is valid, {len(problem.loops)} loop(s)"]
    for name, info in problem_summary(problem)["loops"].items():
        box = ", ".join(f"{k} in {v}" for k, v in info["parameters"].items())
        lines.append(f"  {name}: P(s) = {info['plant']}  ({box or 'no parameters'})")
        lines += [f"    qft  {spec}" for spec in info["qft"]]
        lines += [f"    hinf {weight} = {text}" for weight, text in info["hinf"].items()]
        lines += [f"    time {key} = {value:g}" for key, value in info.get("time", {}).items()]
        if info["references"]:
            lines.append(f"    references: {', '.join(info['references'])}")
    return "\n".join(lines)


def certificate_text(loop: Loop, design: Design, certificate: Certificate) -> str:
    """``tuner verify``'s text: the verdict, stability, and per spec its worst margin."""
    samples, grid = certificate.samples, certificate.grid
    st = certificate.stability
    state = "stable" if st.passed else f"UNSTABLE on {st.unstable_samples} plant(s)"
    rows = [
        {
            "spec": spec.name,
            "": verdict(spec.passed),
            "margin dB": spec.margin_db,
            "w rad/s": spec.frequency,
            "value": spec.value,
            "limit": spec.limit,
            "at": ""
            if spec.parameters is None
            else " ".join(f"{k}={v:.4g}" for k, v in spec.parameters.items()),
        }
        for spec in certificate.specs
    ]
    return "\n".join(
        [
            f"{loop.name}: {design.method} {'PASSED' if certificate.passed else 'FAILED'} on "
            f"{samples['count']} plants x {grid['points']} frequencies ({grid['low']:.3g} to "
            f"{grid['high']:.3g} rad/s)",
            f"  closed loop {state}; rightmost pole Re = {st.worst_real_part:.4g} at "
            f"{st.parameters}" + ("" if st.prefilter_stable else "; prefilter UNSTABLE"),
            text_table(rows),
        ]
    )


def evaluation_text(loop: Loop, design: Design, evaluation: Evaluation) -> str:
    """``tuner evaluate``'s text: the indices at every corner, worst and mean of the random."""
    scores = evaluation.to_dict()
    rows = [{**r["parameters"], **r["indices"]} for r in scores["corners"]]
    summary = scores["random"]
    return "\n".join(
        [
            f"{loop.name}: step response of {design.method} over {evaluation.horizon:g} s "
            f"(error {evaluation.error_signal})",
            text_table(rows),
            f"{summary['count']} random plants (seed {summary['seed']}):",
            text_table([{"": k, **summary[k]} for k in ("worst", "mean")]),
        ]
    )


def comparison_text(rows: Sequence[Mapping[str, Any]]) -> str:
    """``tuner design --compare``'s table: each design's verdict, gains, margins, worst indices."""
    table = []
    for c in rows:
        row = {"loop": c["loop"], "design": c["design"], "certified": c["certified"]}
        row.update({k: v for k, v in c["gains"].items() if k in ("kp", "ki", "kd", "alpha")})
        row["hf gain"] = c["hf_gain"]
        row.update({f"{k} dB": v for k, v in c["all_specs"]["margins_db"].items()})
        row.update({f"worst {k}": c["worst"][k] for k in ("iae", "itae", "peak_effort")})
        table.append(row)
    columns = list(dict.fromkeys(k for r in table for k in r))
    return text_table([{k: r.get(k) for k in columns} for r in table])


def reproduction_text(
    reproduction: Any, records: Sequence[Mapping[str, Any]], certificates: list[dict[str, Any]]
) -> str:
    """``tuner reproduce``'s text: per table and variant ours beside the printed indices, the
    corrections, and the certificates of the published designs."""
    blocks = []
    names = reproduction.problem.loops[next(iter(reproduction.problem.loops))].plant.names
    for table in reproduction.tables:
        for variant in reproduction.variants:
            rows = [r for r in records if r["table"] == table.id and r["variant"] == variant]
            worst = max(abs(r[f"rel_err_{i}"]) for r in rows for i in ("iae", "itae"))
            blocks.append(
                f"Table {table.id} ({table.title}), variant {variant}: "
                f"worst IAE/ITAE error {100 * worst:.2f} %\n"
                f"{text_table([_reproduction_row(r, names) for r in rows])}"
            )
        flagged = sorted({r["flag"] for r in records if r["table"] == table.id and r["flag"]})
        if flagged:
            blocks.append("  * corrected transcription: " + "; ".join(flagged))
        if table.note:
            blocks.append(f"  note: {table.note}")
    blocks.append(
        "Certificates of the published designs against their loops' specs "
        "(margins in dB, positive = met; hinf_norm is the mixed-sensitivity norm, reported):\n"
        + text_table(certificates)
    )
    return "\n\n".join(blocks)


def _reproduction_row(record: Mapping[str, Any], names: Sequence[str]) -> dict[str, Any]:
    row = {"link": record["link"], **{n: record[n] for n in names}}
    for index in ("ise", "iae", "itae"):
        row[index] = record[index]
        row[f"paper {index}"] = record[f"paper_{index}"]
        row[f"{index} err %"] = 100 * record[f"rel_err_{index}"]
    row["flag"] = "*" if record["flag"] else ""
    return row


def identification_text(result: Any) -> str:
    """``tuner identify``'s text: every fit, and the intervals covering them."""
    rows = [
        {
            "joint": e.joint, "step V": e.step, "K": e.fit.K, "T": e.fit.T, "nrmse": e.fit.nrmse,
            "resid/noise": e.noise_ratio, "explained": e.explained,
            "physical K": e.physical_K, "physical T": e.physical_T,
        }
        for e in result.experiments
    ]  # fmt: skip
    box = [
        {"loop": f"joint{j}", "K": str(result.interval(j, "K")), "T": str(result.interval(j, "T"))}
        for j in result.joints
    ]
    return (
        f"{result.robot}: K/(s(Ts+1)) fitted to {len(rows)} step response(s)\n"
        f"{text_table(rows)}\nintervals (covering every fit, padded {100 * result.pad:g} %):\n"
        f"{text_table(box)}"
    )


#: The indices of ``tuner simulate``'s table.
_VALIDATION = ("iae", "itae", "overshoot", "settling_time", "peak_voltage", "saturated_time")


def validation_text(validation: Any, rows: Sequence[Mapping[str, Any]]) -> str:
    """``tuner simulate``'s text: per case and joint the indices, beside the linear model's."""
    table = []
    for row in rows:
        out = {"case": row["case"], "joint": row["joint"]}
        for name in _VALIDATION:
            out[name] = row[name]
            if f"linear {name}" in row:
                out[f"lin {name}"] = row[f"linear {name}"]
        out["settled"] = row["settled"]
        table.append(out)
    seconds = [c.seconds for c in validation.cases]
    verdict_text = "every joint settled" if validation.stable else "NOT every joint settled"
    return (
        f"{validation.robot}: {validation.method} designs on joints {validation.joints}, "
        f"{len(validation.cases)} case(s), {verdict_text}; integration {min(seconds):.2f}-"
        f"{max(seconds):.2f} s per case\n{text_table(table)}"
    )


def time_lines(certificate: Mapping[str, Any] | None) -> list[str]:
    """The printout's line of a design's time-domain specs (none when its loop has none):
    each value, its limit and the verdict, from a certificate's JSON form."""
    found = [s for s in (certificate or {}).get("specs", []) if s["name"] in TIME_SPECS]
    if not found:
        return []
    items = [
        f"{s['name']} {cell(s['value'])} (limit {cell(s['limit'])}, {verdict(s['passed'])})"
        for s in found
    ]
    return [f"  time specs: {'; '.join(items)}"]
