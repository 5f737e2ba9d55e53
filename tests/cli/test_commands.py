"""The tuner command: exit codes, JSON-only standard output, clear errors without tracebacks."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tuner.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, main
from tuner.designers.qft import QFT

ROOT = Path(__file__).resolve().parents[2]
MANIPULATOR = str(ROOT / "problems" / "manipulator.toml")

SIMPLE = """
name = "simple"
[loops.main]
plant = "K/(s*(s + 1))"
parameters = { K = [1, 2] }
[loops.main.qft]
stability = 1.5
[loops.main.evaluate]
horizon = 20
"""


def run(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_check_summarises_the_manipulator(capsys):
    code, out, _ = run(capsys, "check", MANIPULATOR)
    assert code == EXIT_OK
    assert "3 loop(s)" in out and "joint3" in out


def test_check_json_is_the_only_output(capsys):
    code, out, _ = run(capsys, "check", MANIPULATOR, "--json")
    assert code == EXIT_OK
    summary = json.loads(out)
    assert summary["loops"]["joint1"]["parameters"] == {"K": [0.825, 0.975], "T": [0.05, 0.4]}


def test_verify_reference_design_json(capsys):
    code, out, _ = run(
        capsys, "verify", MANIPULATOR, "--loop", "joint1", "--design", "paper_qft", "--json"
    )
    record = json.loads(out)
    certificate = record["certificate"]
    # Table I's Link 1 design misses the upper tracking bound by about 0.011 dB near 0.2 rad/s
    # (checked independently in tests/test_verify.py), so the certificate fails: exit 1.
    assert code == EXIT_FAILED
    assert certificate["passed"] is False
    assert certificate["stability"]["passed"] is True
    names = [spec["name"] for spec in certificate["specs"]]
    assert names == ["stability", "tracking_upper", "tracking_lower", "hinf_norm"]
    stability = certificate["specs"][0]
    assert stability["passed"] and stability["margin_db"] > 0.8
    assert set(stability["parameters"]) == {"K", "T"}


def test_verify_passing_design_file_exits_zero(capsys, tmp_path):
    problem = tmp_path / "simple.toml"
    problem.write_text(SIMPLE)
    design = tmp_path / "design.json"
    # C = 0.5 (s + 0.2)/(s + 2): a lead compensator; |T| peaks well below 1.5 over K in [1, 2].
    design.write_text(json.dumps({"controller": {"num": [0.5, 0.1], "den": [1, 2]}}))
    code, out, _ = run(capsys, "verify", str(problem), "--loop", "main", "--design", str(design))
    assert code == EXIT_OK, out
    assert "PASSED" in out


def test_evaluate_json_has_corners_and_random_summary(capsys):
    code, out, _ = run(
        capsys, "evaluate", MANIPULATOR, "--loop", "joint2", "--design", "paper_hinf", "--json"
    )
    assert code == EXIT_OK
    record = json.loads(out)
    assert len(record["corners"]) == 4
    assert record["error_signal"] == "r - y"
    assert record["random"]["count"] == 200
    assert set(record["random"]["worst"]) >= {"ise", "iae", "itae", "overshoot"}


@pytest.mark.slow
def test_reproduce_json_and_out(capsys, tmp_path):
    out_dir = tmp_path / "repro"
    code, out, err = run(capsys, "reproduce", "paper", "--json", "--out", str(out_dir))
    assert code == EXIT_OK
    rows = json.loads(out)
    assert {r["variant"] for r in rows} == {"own", "link1"}
    assert json.loads((out_dir / "reproduction.json").read_text()) == rows
    assert "tuner reproduce paper" in (out_dir / "README.md").read_text()
    assert "wrote" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["check", "missing.toml"], "missing.toml: cannot read problem file"),
        (["verify", MANIPULATOR, "--loop", "joint9", "--design", "paper_qft"], "no loop 'joint9'"),
        (["verify", MANIPULATOR, "--loop", "joint1", "--design", "nope"], "neither a design file"),
        (["evaluate", MANIPULATOR, "--loop", "joint1", "--design", "x.json"], "cannot read"),
        (["reproduce", "nope"], "no reproduction named"),
    ],
)
def test_bad_input_exits_2_with_a_message(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == EXIT_BAD_INPUT
    assert message in err
    assert out == ""


def test_bad_problem_file_names_file_and_key(capsys, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(SIMPLE.replace("K = [1, 2]", "K = [2, 1]"))
    code, _, err = run(capsys, "check", str(path))
    assert code == EXIT_BAD_INPUT
    assert f"{path}: loops.main.parameters.K" in err


def test_bad_design_file_names_file_and_key(capsys, tmp_path):
    design = tmp_path / "d.json"
    design.write_text(json.dumps({"controller": {"num": [1], "den": "s+1"}}))
    code, _, err = run(capsys, "verify", MANIPULATOR, "--loop", "joint1", "--design", str(design))
    assert code == EXIT_BAD_INPUT
    assert f"{design}: controller.den" in err


@pytest.mark.slow
def test_unwritable_output_is_a_message_not_a_traceback(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = run(capsys, "reproduce", "paper", "--out", str(blocker / "sub"))
    assert code == EXIT_BAD_INPUT
    assert "tuner: error:" in err


@pytest.mark.slow
def test_console_script_exit_code_without_traceback(tmp_path):
    # The installed entry point, as a user runs it.
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\n[loops.a]\nplant = "K"\nparameters = { K = [1, 2] }\n')
    result = subprocess.run(
        [sys.executable, "-m", "tuner.cli", "check", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == EXIT_BAD_INPUT
    assert "not a function of s" in result.stderr
    assert "Traceback" not in result.stderr


def test_design_json_and_out(capsys, tmp_path):
    problem = tmp_path / "simple.toml"
    problem.write_text(SIMPLE)
    out = tmp_path / "design.json"
    code, stdout, _ = run(
        capsys, "design", str(problem), "--loop", "main", "--controller", "pid", "--starts", "2",
        "--json", "--out", str(out),
    )  # fmt: skip
    assert code == EXIT_OK
    record = json.loads(stdout)
    assert record["status"] == "certified" and record["method"] == "qft"
    assert set(record["gains"]) == {"kp", "ki", "kd"}
    assert record["certificate"]["passed"] is True
    assert json.loads(out.read_text()) == record
    # The written design is a design file: tuner verify reads it back and agrees.
    assert run(capsys, "verify", str(problem), "--loop", "main", "--design", str(out))[0] == 0


def test_design_infeasible_exits_1_with_a_diagnosis(capsys, tmp_path):
    problem = tmp_path / "hard.toml"
    # |S| <= 0.1 up to 10 rad/s needs loop gain >~ 10 there, |C S| <= 0.01 forbids it.
    problem.write_text(
        SIMPLE.replace(
            "stability = 1.5",
            "stability = 1.5\nsensitivity = { bound = 0.1, up_to = 10 }\ncontrol_effort = 0.01",
        )
    )
    code, stdout, _ = run(
        capsys, "design", str(problem), "--loop", "main", "--controller", "gain", "--starts", "2",
        "--json",
    )  # fmt: skip
    assert code == EXIT_FAILED
    record = json.loads(stdout)
    assert record["status"] == "infeasible"
    assert {item["spec"] for item in record["diagnosis"]} & {"sensitivity", "control_effort"}


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--controller", "foo"], "unknown controller structure"),
        (["--zeros", "2"], "structure options need --controller"),
        (["--controller", "lead-lag", "--zeros", "3", "--poles", "1"], "zeros <= poles"),
        (["--prefilter", "third-order"], "options.prefilter: unknown value"),
        (["--limit", "kd=3"], "GAIN=LOW:HIGH"),
        (["--frequencies", "1,-2"], "positive and finite"),
        (["--objective", "speed"], "unknown objective"),
    ],
)
def test_design_bad_options_exit_2(capsys, tmp_path, options, message):
    problem = tmp_path / "simple.toml"
    problem.write_text(SIMPLE)
    code, stdout, err = run(capsys, "design", str(problem), "--loop", "main", *options)
    assert code == EXIT_BAD_INPUT
    assert message in err
    assert stdout == ""


BENCH_REFERENCES = """
[loops.main.reference.lead]
controller = "0.5*(s + 0.2)/(s + 2)"
[loops.main.reference.slow]
controller = "0.2*(s + 0.2)/(s + 2)"
"""
BENCH_PROBLEM = SIMPLE + BENCH_REFERENCES


def test_bench_writes_records_and_tables_that_table_re_renders(capsys, tmp_path):
    problem = tmp_path / "bench.toml"
    problem.write_text(BENCH_PROBLEM)
    out = tmp_path / "out"
    code, stdout, err = run(
        capsys, "bench", str(problem), "--methods", "reference", "--out", str(out),
        "--samples", "5", "--seed", "3", "--no-plots",
    )  # fmt: skip
    assert code == EXIT_OK
    # Progress on standard error, one line per step; the summary table on standard output.
    assert "[1/1] main: lead certified" in err and "[1/1] main: slow" in err
    assert "| main | lead |" in stdout
    records = [json.loads(line) for line in (out / "records.jsonl").read_text().splitlines()]
    assert [r["design"] for r in records] == ["lead", "slow"]
    assert all(r["random"]["count"] == 5 and r["random"]["seed"] == 3 for r in records)
    for layout, fmt, suffix in (("paper", "latex", "tex"), ("summary", "csv", "csv")):
        code, stdout, _ = run(
            capsys, "table", str(out / "records.jsonl"), "--format", fmt, "--layout", layout
        )
        assert code == EXIT_OK
        assert stdout == (out / f"{layout}.{suffix}").read_text()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"].startswith("tuner bench ")
    assert "--methods reference" in manifest["command"]


@pytest.mark.slow
def test_bench_robot_validates_each_method_on_the_nonlinear_robot(capsys, tmp_path):
    # The identified PUMA 560 problem (make robot) and its robot: one joint, QFT, a few plants.
    root = Path(__file__).resolve().parents[2]
    out = tmp_path / "out"
    code, _, err = run(
        capsys, "bench", str(root / "results/robot/puma560_identified.toml"), "--methods", "qft",
        "--loop", "joint6", "--samples", "3", "--no-plots", "--out", str(out),
        "--robot", str(root / "problems/robots/puma560.toml"),
    )  # fmt: skip
    assert code == EXIT_OK
    assert "validating every method's joint designs on puma560" in err
    records = [json.loads(line) for line in (out / "robot.jsonl").read_text().splitlines()]
    assert [(r["loop"], r["design"]) for r in records] == [("joint6", "qft")]
    assert records[0]["worst_iae"] > 0 and records[0]["linear_worst_iae"] > 0
    code, stdout, _ = run(capsys, "table", str(out / "robot.jsonl"), "--layout", "robot")
    assert code == EXIT_OK
    assert stdout == (out / "robot.md").read_text()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["bench", MANIPULATOR, "--methods", "lqr"], "unknown method"),
        (["bench", MANIPULATOR, "--loop", "joint9", "--methods", "reference"], "no loop 'joint9'"),
        (["bench", MANIPULATOR, "--samples", "-1"], "--samples must be >= 0"),
        (["table", "missing.jsonl"], "cannot read records"),
    ],
)
def test_bench_and_table_bad_input_exit_2(capsys, argv, message):
    code, stdout, err = run(capsys, *argv)
    assert code == EXIT_BAD_INPUT
    assert message in err
    assert stdout == ""


# --- output locations (issue 16: safe files) -------------------------------------------------

TWO_LOOPS = SIMPLE + SIMPLE.split("\n", 2)[2].replace("loops.main", "loops.other")


@pytest.fixture
def no_design(monkeypatch):
    """Makes any design a failure of the test: a refusal must come before anything runs."""
    from tuner import api

    def refused(*args, **kwargs):
        raise AssertionError("a design ran before the refusal")

    monkeypatch.setattr(api, "design", refused)
    monkeypatch.setattr(api, "bench", refused)
    monkeypatch.setattr(api, "reproduce", refused)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--loop", "main", "--compare", "--out", "{tmp}/d.json"],
         "a .json path is the file of one design, but this run writes several (--compare)"),
        (["--loop", "all", "--out", "{tmp}/d.json"],
         "a .json path is the file of one design, but this run writes several (2 loops)"),
        (["--loop", "main", "--out", "{tmp}/file"], "--out: is a file, expected a folder"),
        (["--loop", "main", "--out", "{tmp}/file/d.json"], "cannot create a file here"),
        (["--loop", "main", "--plot", "{tmp}/file/figures"], "--plot: cannot create a folder"),
    ],
)  # fmt: skip
def test_design_refuses_a_contradictory_out_before_designing(
    capsys, tmp_path, no_design, argv, message
):
    problem = tmp_path / "two.toml"
    problem.write_text(TWO_LOOPS)
    (tmp_path / "file").write_text("")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code, out, err = run(capsys, "design", str(problem), *argv)
    assert code == EXIT_BAD_INPUT
    assert message in err and "Traceback" not in err and out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "two.toml"]  # nothing made


def test_design_out_is_a_folder_unless_it_ends_in_json(capsys, tmp_path):
    # The demo's pattern on a one-loop problem: --out DIR with the figures inside it.
    problem = tmp_path / "simple.toml"
    problem.write_text(SIMPLE)
    out = tmp_path / "DIR"
    code, _, _ = run(
        capsys, "design", str(problem), "--loop", "all", "--starts", "1", "--out", str(out),
        "--plot", str(out / "figures"),
    )  # fmt: skip
    assert code == EXIT_OK
    assert json.loads((out / "main.json").read_text())["status"] == "certified"
    assert any((out / "figures").glob("*.png"))
    assert not list(tmp_path.rglob("*.tmp"))
    # An existing folder is a folder, whatever its name.
    folder = tmp_path / "designs.json"
    folder.mkdir()
    code, _, _ = run(capsys, "design", str(problem), "--loop", "main", "--starts", "1",
                     "--out", str(folder))  # fmt: skip
    assert code == EXIT_OK and (folder / "main.json").is_file()


def test_bench_refuses_a_folder_of_the_users_before_computing(capsys, tmp_path, no_design):
    problem = tmp_path / "bench.toml"
    problem.write_text(BENCH_PROBLEM)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    code, _, err = run(capsys, "bench", str(problem), "--methods", "reference", "--out", str(mine))
    assert code == EXIT_BAD_INPUT
    assert "holds files that are not an earlier output of this command" in err
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]


def test_reproduce_refuses_an_unwritable_out_before_computing(capsys, tmp_path, no_design):
    (tmp_path / "file").write_text("")
    code, _, err = run(capsys, "reproduce", "paper", "--out", str(tmp_path / "file" / "sub"))
    assert code == EXIT_BAD_INPUT and "cannot create a folder here" in err


def test_an_interrupted_bench_resumes_without_running_the_finished_designs(
    capsys, tmp_path, monkeypatch
):
    from tuner.designers import DESIGNERS
    from tuner.harness import run as harness

    problem = tmp_path / "bench.toml"
    problem.write_text(BENCH_PROBLEM)
    argv = ["bench", str(problem), "--methods", "qft,reference", "--samples", "3", "--no-plots"]
    fresh = tmp_path / "fresh"
    assert run(capsys, *argv, "--out", str(fresh))[0] == EXIT_OK
    # Ctrl-C while scoring the references: the QFT design is finished and kept.
    out = tmp_path / "out"
    score = harness.score

    def interrupted(loop, design, **kwargs):
        if design.method.startswith("reference"):
            raise KeyboardInterrupt
        return score(loop, design, **kwargs)

    monkeypatch.setattr(harness, "score", interrupted)
    code, _, err = run(capsys, *argv, "--out", str(out))
    assert code == EXIT_INTERRUPTED and "with --resume skips them" in err
    assert len(list((out / ".partial").glob("*.json"))) == 1
    monkeypatch.setattr(harness, "score", score)
    monkeypatch.setitem(DESIGNERS, "qft", _Refusing())
    code, _, err = run(capsys, *argv, "--out", str(out), "--resume")
    assert code == EXIT_OK and "qft certified" in err and "not run again" in err
    records = [json.loads(line) for line in (out / "records.jsonl").read_text().splitlines()]
    previous = [json.loads(line) for line in (fresh / "records.jsonl").read_text().splitlines()]
    timeless = [[{k: v for k, v in r.items() if k != "timings"} for r in rs]
                for rs in (records, previous)]  # fmt: skip
    assert timeless[0] == timeless[1]
    assert not (out / ".partial").exists()


class _Refusing(QFT):
    """QFT, except that designing anything fails the test (a resumed bench must not)."""

    def design(self, loop, options):
        raise AssertionError("a finished design was run again")


def test_hinf_design_says_what_it_judged_and_require_all_sets_the_exit_code(capsys):
    # Joint 1's H∞ design (results/manipulator/summary.md): certified in its scope (closed-loop
    # stability, no max_norm), γ = 4.78 at the nominal plant (the LMI optimum 4.777), and it
    # misses the loop's QFT specs (tracking_upper by 2.0 dB).
    argv = ("design", MANIPULATOR, "--loop", "joint1", "--method", "hinf")
    code, out, _ = run(capsys, *argv)
    assert code == EXIT_OK  # --require scope, the default: today's exit code
    headline, judged, gamma, *_ = out.splitlines()
    assert "CERTIFIED (hinf scope)" in headline
    assert judged.strip().startswith(
        "certified in the hinf scope (closed-loop stability; no max_norm set) — all loop specs: "
        "not met (tracking_upper -"
    )
    found = re.match(r"\s*γ = ([\d.]+) > 1: the weighted mixed-sensitivity specs W_S, W_U, W_T "
                     r"are not met \(at the design plant K=0.825 T=0.05\); worst over the box "
                     r"([\d.]+)$", gamma)  # fmt: skip
    assert found and 1 < float(found.group(1)) < float(found.group(2))
    code, out, _ = run(capsys, *argv, "--require", "all", "--json")
    assert code == EXIT_FAILED  # not every spec of the loop is met
    record = json.loads(out)
    assert record["status"] == "certified" and record["gamma"] > 1


def test_require_all_passes_a_design_that_meets_every_spec(capsys, tmp_path):
    problem = tmp_path / "simple.toml"
    problem.write_text(SIMPLE)  # QFT specs only: every spec is in the QFT scope
    code, out, _ = run(
        capsys, "design", str(problem), "--loop", "main", "--starts", "2", "--require", "all"
    )
    assert code == EXIT_OK
    assert (
        "certified in the qft scope (closed-loop stability, stability) — all loop specs: met" in out
    )
    assert "within the certificate's tolerance of ±1e-06 dB shown as 0" in out


def test_evaluate_names_its_error_and_error_chooses_it(capsys):
    argv = ("evaluate", MANIPULATOR, "--loop", "joint1", "--design", "paper_qft")
    scores = {}
    for error in ("reference", "prefiltered"):
        code, out, _ = run(capsys, *argv, "--error", error, "--json")
        assert code == EXIT_OK
        scores[error] = json.loads(out)
        assert scores[error]["error"] == error
    assert scores["reference"]["error_signal"] == "r - y"
    assert scores["prefiltered"]["error_signal"] == "F r - y"
    # The two numbers for this design: worst IAE 0.3016 on r - y (the bench summary),
    # 0.066 on F r - y (the paper's convention): the prefilter's lag counts only in r - y.
    worst = {e: s["random"]["worst"]["iae"] for e, s in scores.items()}
    assert worst["reference"] > 3 * worst["prefiltered"]
    _, default, _ = run(capsys, *argv, "--json")
    assert json.loads(default) == scores["reference"]  # the loop's [evaluate] error: reference
    _, text, _ = run(capsys, *argv, "--error", "prefiltered")
    assert text.splitlines()[0].endswith("(error F r - y: --error prefiltered)")


def test_bench_error_is_the_records_and_the_summary_captions(capsys, tmp_path):
    problem = tmp_path / "bench.toml"
    problem.write_text(BENCH_PROBLEM)
    out = tmp_path / "out"
    code, stdout, _ = run(
        capsys, "bench", str(problem), "--methods", "reference", "--out", str(out),
        "--samples", "3", "--no-plots", "--error", "prefiltered",
    )  # fmt: skip
    assert code == EXIT_OK
    records = [json.loads(line) for line in (out / "records.jsonl").read_text().splitlines()]
    assert {r["tracking"]["error"] for r in records} == {"prefiltered"}
    assert "ISE, IAE, ITAE of the error F r - y (r - y without a prefilter)" in stdout
    assert "the paper's convention" in (out / "paper.md").read_text()
