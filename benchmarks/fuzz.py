"""Fuzz run: hostile problem and design files through the API and the command line, counted.

The files are drawn (seeded) from the fuzz suite's hypothesis strategies (``tests/fuzz/
strategies.py``: valid-shaped tables with code-injection payloads, odd tokens, Unicode look-alikes,
extreme and non-finite numbers, wrong types, missing and extra keys, broken text) plus the audit's
oversized inputs (``HOSTILE_SIZES``). Every file goes through the API: a problem is loaded and
each loop's reference designs (or C = 1) get a cheap certificate and step scores; a design is
loaded, certified and scored on a one-parameter loop. Every ``--cli-every``-th file (and every
oversized one) also goes through ``tuner check`` (problems) or ``tuner verify`` (designs, full
certificate) in-process.

Each file runs in one of ``--workers`` worker processes, each under an address-space cap
(``--memory-gb``, RLIMIT_AS), with a per-file wall-clock limit (``--timeout``): a file that takes
longer is a *hang* (its worker is killed and replaced). Outcomes: *accepted* (loaded; for the CLI,
exit 0 or 1), *refused* (a SpecError; exit 2 with a one-line message), *traceback* (any other
exception, an exit code outside 0-2, or "Traceback" on standard error), *hang*, *memory* (a
MemoryError, or a worker killed by a signal). The first few distinct tracebacks are listed with
the file that gave them.

Regenerate: ``.venv/bin/python benchmarks/fuzz.py --out results/benchmarks`` (10,000 problem files
and 1,000 design files, seed 21: about 4 min on two cores).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import datetime  # noqa: E402
import hashlib  # noqa: E402
import importlib  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import multiprocessing  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
import warnings  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's tuner, and the suite's strategies

import hypothesis  # noqa: E402

import tuner  # noqa: E402
from tests.fuzz import strategies  # noqa: E402
from tuner import files  # noqa: E402

OUTCOMES = ("accepted", "refused", "traceback", "hang", "memory")
#: Distinct tracebacks listed per (kind, path), and the excerpt of each file shown.
LISTED, EXCERPT = 8, 300
#: Characters of a failing file kept in the JSON (enough to reproduce all but the oversized ones).
FILE_KEPT = 5000
#: The cheap certificate of the API path (the CLI's verify runs the full one).
CHEAP = {"random_samples": 2, "points": 200}


# --- the work of one file (in a worker) ---------------------------------------------------------


def _limit_memory(gigabytes: float) -> None:
    cap = int(gigabytes * 2**30)
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    warnings.simplefilter("ignore")


def _api_problem(path: Path) -> str:
    from tuner import api
    from tuner.designs import Design
    from tuner.lti.tf import TF

    problem = api.load(path)
    for loop in problem.loops.values():
        designs = [r.design(loop.name) for r in loop.references.values()]
        for design in designs or [Design(TF((1.0,), (1.0,)))]:
            api.verify(loop, design, **CHEAP)
            api.evaluate(loop, design, random=CHEAP["random_samples"])
    return "loaded, verified and scored"


def _api_design(path: Path, tiny: Path) -> str:
    from tuner import api

    loop = api.load(tiny).loop("main")
    design = api.as_design(path)
    certificate = api.verify(loop, design, **CHEAP)
    api.evaluate(loop, design, random=CHEAP["random_samples"])
    return f"passed={certificate.passed}"


def _cli(argv: list[str]) -> tuple[str, str]:
    from tuner.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    text = err.getvalue()
    if "Traceback" in text or code not in (0, 1, 2):
        return "traceback", f"exit {code}: {text.strip()[-EXCERPT:]}"
    return ("refused" if code == 2 else "accepted"), f"exit {code}"


def run_case(case: dict) -> tuple[str, str]:
    """The outcome of one file and a detail (the verdict, or the exception)."""
    from tuner.errors import SpecError

    path, tiny = Path(case["path"]), Path(case["tiny"])
    try:
        if case["via"] == "cli":
            if case["kind"] == "problem":
                return _cli(["check", str(path)])
            return _cli(["verify", str(tiny), "--loop", "main", "--design", str(path)])
        if case["kind"] == "problem":
            return "accepted", _api_problem(path)
        return "accepted", _api_design(path, tiny)
    except SpecError as exc:
        return "refused", str(exc)[:EXCERPT]
    except MemoryError:
        return "memory", "MemoryError"
    except Exception as exc:
        return "traceback", f"{type(exc).__name__} at {_where(exc)}: {str(exc)[:EXCERPT]}"


def _where(exc: BaseException) -> str:
    """The deepest frame in tuner (where the crash site is), and the last one if elsewhere."""
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if Path(f.filename).is_relative_to(ROOT / "tuner")]
    where = [f"{os.path.relpath(f.filename, ROOT)}:{f.lineno}" for f in ours[-1:]]
    if frames and (not ours or frames[-1] is not ours[-1]):
        where.append(f"{Path(frames[-1].filename).name}:{frames[-1].lineno}")
    return " > ".join(where)


def _warm_up(tiny: str) -> None:
    """Import and run once what a case runs: seconds on a loaded machine, which would otherwise
    count against the first case of a fresh worker."""
    from tuner import api

    importlib.import_module("tuner.cli")
    loop = api.load(tiny).loop("main")
    design = {"controller": {"num": [1.0], "den": [1.0]}}
    api.verify(loop, design, **CHEAP)
    api.evaluate(loop, design, random=CHEAP["random_samples"])


def _serve(connection, gigabytes: float) -> None:
    _warm_up(connection.recv())
    _limit_memory(gigabytes)
    connection.send("ready")  # a file's time starts when it is given
    while True:
        case = connection.recv()
        if case is None:
            return
        connection.send(run_case(case))


# --- the pool ------------------------------------------------------------------------------------


class Worker:
    """One worker process and its pipe; replaced when it hangs or dies."""

    def __init__(self, context, gigabytes: float, tiny: str) -> None:
        self.context, self.gigabytes = context, gigabytes
        self.connection, child = context.Pipe()
        self.process = context.Process(target=_serve, args=(child, gigabytes), daemon=True)
        self.process.start()
        self.connection.send(tiny)
        if not (self.connection.poll(120) and self.connection.recv() == "ready"):
            raise RuntimeError("a fuzz worker did not start")
        self.case: dict | None = None
        self.started = 0.0

    def give(self, case: dict) -> None:
        self.case, self.started = case, time.monotonic()
        self.connection.send(case)

    def stop(self) -> None:
        """End this worker's process (by its own handle only)."""
        if self.process.is_alive():
            self.process.kill()
        self.process.join()


def run_all(cases: list[dict], workers: int, timeout: float, gigabytes: float) -> list[tuple]:
    """Every case's (outcome, detail, seconds), the cases spread over the workers."""
    context = multiprocessing.get_context("spawn")
    pool = [Worker(context, gigabytes, cases[0]["tiny"]) for _ in range(workers)]
    results: list[tuple | None] = [None] * len(cases)
    pending = list(range(len(cases)))[::-1]
    busy: dict[int, int] = {}  # worker slot -> case index
    said = [0]
    try:
        while pending or busy:
            for slot, worker in enumerate(pool):
                if slot not in busy and pending:
                    busy[slot] = pending.pop()
                    worker.give(cases[busy[slot]])
            time.sleep(0.002)
            for slot in list(busy):
                outcome = _poll(pool[slot], timeout)
                if outcome is None:
                    continue
                results[busy.pop(slot)] = outcome
                if outcome[0] in ("hang", "memory") and not pool[slot].process.is_alive():
                    pool[slot] = Worker(context, gigabytes, cases[0]["tiny"])
                elif outcome[0] == "hang":
                    pool[slot].stop()
                    pool[slot] = Worker(context, gigabytes, cases[0]["tiny"])
            _progress(results, said)
    finally:
        for worker in pool:
            with contextlib.suppress(OSError):
                worker.connection.send(None)
            worker.stop()
    return results


def _poll(worker: Worker, timeout: float) -> tuple | None:
    """The busy worker's outcome if it has one, a hang past ``timeout``, a death; else None."""
    seconds = time.monotonic() - worker.started
    if worker.connection.poll():
        try:
            outcome, detail = worker.connection.recv()
        except EOFError:
            return "memory", f"worker died (exit {worker.process.exitcode})", seconds
        return outcome, detail, seconds
    if not worker.process.is_alive():
        return "memory", f"worker killed (exit {worker.process.exitcode})", seconds
    if seconds > timeout:
        return "hang", f"over {timeout:g} s", seconds
    return None


def _progress(results: list, said: list[int]) -> None:
    done = sum(r is not None for r in results)
    if done // 250 > said[0]:
        said[0] = done // 250
        print(f"  {done}/{len(results)} cases", file=sys.stderr, flush=True)


# --- the corpus and the report ------------------------------------------------------------------


def corpus(
    problems: int, designs: int, seed: int, folder: Path, cli_every: int
) -> tuple[list[dict], str]:
    """The cases (each file through the API, every ``cli_every``-th also through the CLI) and
    the SHA-256 of the files' texts: the same seed gives the same corpus."""
    count = {"problem": problems, "design": designs}
    tiny = folder / strategies.TINY_FILE
    tiny.write_text(strategies.TINY_PROBLEM, encoding="utf-8")
    hostile = list(strategies.HOSTILE_SIZES.items())
    texts = {
        "problem": [t for n, t in hostile if n.startswith("problem")],
        "design": [t for n, t in hostile if n.startswith("design")],
    }
    oversized = {kind: len(found) for kind, found in texts.items()}
    drawn = {"problem": strategies.problem_texts(), "design": strategies.design_texts()}
    for kind, strategy in drawn.items():
        texts[kind] += strategies.corpus(strategy, max(0, count[kind] - len(texts[kind])), seed)
    digest = hashlib.sha256()
    cases = []
    for kind, found in texts.items():
        suffix = ".toml" if kind == "problem" else ".json"
        for index, text in enumerate(found):
            path = folder / f"{kind}-{index:05d}{suffix}"
            path.write_text(text, encoding="utf-8", errors="surrogatepass")
            digest.update(text.encode("utf-8", "surrogatepass"))
            base = {"kind": kind, "index": index, "path": str(path), "tiny": str(tiny)}
            cases.append({**base, "via": "api"})
            if index % cli_every == 0 or index < oversized[kind]:  # the audit's: all
                cases.append({**base, "via": "cli"})
    return cases, digest.hexdigest()


def summarise(cases: list[dict], results: list[tuple]) -> dict:
    """Counts per (kind, path) and the first distinct tracebacks, hangs and memory errors."""
    counts: dict[str, Counter] = {}
    listed: dict[str, list[dict]] = {}
    for case, (outcome, detail, seconds) in zip(cases, results, strict=True):
        group = f"{case['kind']}s via {case['via']}"
        counts.setdefault(group, Counter())[outcome] += 1
        if outcome in ("traceback", "hang", "memory"):
            seen = listed.setdefault(group, [])
            text = Path(case["path"]).read_text(encoding="utf-8", errors="replace")
            # A traceback is distinct by its type and crash site; a hang by its file.
            key = detail.split(": ")[0] if outcome == "traceback" else text[:80]
            if len(seen) < LISTED and all(item["key"] != key for item in seen):
                seen.append({"key": key, "outcome": outcome, "detail": detail,
                             "seconds": round(seconds, 2), "file": text[:FILE_KEPT]})  # fmt: skip
    order = sorted(range(len(cases)), key=lambda i: -results[i][2])
    slowest = [
        {"files": f"{cases[i]['kind']}s via {cases[i]['via']}", "outcome": results[i][0],
         "seconds": round(results[i][2], 2), "index": cases[i]["index"]}
        for i in order[:LISTED]
    ]  # fmt: skip
    return {
        "counts": {g: {o: c[o] for o in OUTCOMES} for g, c in counts.items()},
        "listed": listed,
        "slowest": slowest,
    }


def markdown(result: dict) -> str:
    lines = [
        "# Fuzz run\n",
        f"Regenerate: `{result['command']}` (date {result['date']}, seed {result['seed']}, "
        f"hypothesis {result['versions']['hypothesis']}; corpus SHA-256 "
        f"`{result['corpus_sha256'][:16]}`).\n",
        f"{result['problems']} problem files and {result['designs']} design files (the audit's "
        f"oversized inputs among them) through the API, and {_cli_share(result['cli_every'])} "
        f"also through the command line; {result['workers']} workers, each "
        f"capped at {result['memory_gb']:g} GB of address space, {result['timeout']:g} s per file. "
        f"Wall time {result['seconds']:.0f} s.\n",
        "| files | " + " | ".join(OUTCOMES) + " |",
        "| --- |" + " ---: |" * len(OUTCOMES),
    ]
    for group, count in result["counts"].items():
        lines.append(f"| {group} | " + " | ".join(str(count[o]) for o in OUTCOMES) + " |")
    slow = ", ".join(f"{s['seconds']} s ({s['files']} #{s['index']}, {s['outcome']})"
                     for s in result["slowest"])  # fmt: skip
    lines.append(f"\nSlowest cases: {slow}.")
    for group, items in result["listed"].items():
        lines.append(f"\n## {group}: the first distinct failures\n")
        for item in items:
            excerpt = item["file"].replace("`", "'").replace("\n", " ⏎ ")[:160]
            lines.append(f"- **{item['outcome']}** ({item['seconds']} s): {item['detail'][:200]}"
                         f"\n  file: `{excerpt}`")  # fmt: skip
    return "\n".join(lines) + "\n"


def _cli_share(every: int) -> str:
    """Which files went through the command line, in words."""
    return "every one" if every == 1 else f"every {every}th and the oversized ones"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=10_000, help="problem files")
    parser.add_argument("--designs", type=int, default=1_000, help="design files")
    parser.add_argument("--seed", type=int, default=21, help="seed of the corpus")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=5.0, help="seconds per file")
    parser.add_argument("--memory-gb", type=float, default=2.0, help="address space per worker")
    parser.add_argument("--cli-every", type=int, default=1, help="every Nth file via the CLI")
    parser.add_argument("--out", type=Path, help="folder for fuzz.{json,md}")
    args = parser.parse_args(argv)
    tic = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tuner-fuzz-") as folder:
        cases, digest = corpus(args.problems, args.designs, args.seed, Path(folder),
                               args.cli_every)  # fmt: skip
        print(f"{len(cases)} cases drawn in {time.perf_counter() - tic:.0f} s", file=sys.stderr)
        results = run_all(cases, args.workers, args.timeout, args.memory_gb)
        summary = summarise(cases, results)
    command = "python benchmarks/fuzz.py --out results/benchmarks"
    defaults = args.problems == 10_000 and args.designs == 1_000 and args.seed == 21
    if not defaults:
        command = (f"python benchmarks/fuzz.py --problems {args.problems} --designs "
                   f"{args.designs} --seed {args.seed} --out results/benchmarks")  # fmt: skip
    result = {
        "benchmark": "fuzz", "command": command, "date": datetime.date.today().isoformat(),
        "seed": args.seed, "corpus_sha256": digest, "problems": args.problems,
        "designs": args.designs,
        "cli_every": args.cli_every, "workers": args.workers, "timeout": args.timeout,
        "memory_gb": args.memory_gb, "seconds": time.perf_counter() - tic, **summary,
        "versions": {"tuner": tuner.__version__, "python": platform.python_version(),
                     "hypothesis": hypothesis.__version__},
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
    }  # fmt: skip
    text = markdown(result)
    print(text)
    if args.out is not None:
        files.write_text(args.out / "fuzz.json", json.dumps(result, indent=2) + "\n")
        files.write_text(args.out / "fuzz.md", text)
        print(f"wrote {args.out}/fuzz.{{json,md}}", file=sys.stderr)
    bad = sum(c[o] for c in result["counts"].values() for o in ("traceback", "hang", "memory"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
