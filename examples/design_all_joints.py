"""Design every joint of the seed paper's manipulator with QFT and print a comparison table.

Run from anywhere: ``python examples/design_all_joints.py`` (about a minute; ``--starts 1
--no-descend --samples 20`` for a quick look). Each joint gets a PID and first-order prefilter of
least high-frequency gain, certified; the table sets them beside the paper's Table I designs,
scored alike (certificate, step indices over the corners and seeded random plants, margins).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import tuner
from tuner.designers.qft.options import QFTOptions

PROBLEM = Path(__file__).resolve().parent.parent / "problems" / "manipulator.toml"


def main(argv: list[str] | None = None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--starts", type=int, default=QFTOptions().starts, help="multi-start points"
    )
    parser.add_argument("--no-descend", action="store_true", help="stop at the first certified")
    parser.add_argument("--samples", type=int, help="random plants scored (default: the loop's)")
    args = parser.parse_args(argv)

    problem = tuner.load(PROBLEM)
    records = []
    for loop in problem.loops.values():
        design = tuner.design(
            loop, "qft", controller="pid", prefilter="first-order", starts=args.starts,
            descend=not args.no_descend,
        )  # fmt: skip
        print(f"{loop.name}: {design.status}, gains {design.details.get('gains')}")
        records.append(tuner.record(loop, design, "tuner", samples=args.samples))
        paper = loop.reference("paper_qft").design(loop.name)
        records.append(tuner.record(loop, paper, "paper_qft", samples=args.samples))
    text = tuner.table(records, "markdown", "summary")
    print(text)
    return text


if __name__ == "__main__":
    main()
