"""A plant family written with python-control: a DC motor and gear from physical parameters.

``python examples/custom_plant_family.py``. The plant is a function of the uncertain parameters
returning a ``control.StateSpace`` (the motor's electrical and mechanical states); tuner samples
it wherever it needs a plant, designs a QFT PID for it, certifies the design and hands the loop
back as python-control systems (closed-loop poles and a step response at the worst plant).
Everything happens in memory: no problem file is read or written.
"""

from __future__ import annotations

import argparse

import control
import numpy as np

import tuner
from tuner import api

# Motor constants (a small brushed DC motor; armature R, L, torque constant, viscous friction).
R, L, KT, B = 2.0, 0.01, 0.05, 1e-4


def motor(J: float, N: float) -> control.StateSpace:
    """Voltage -> joint angle of a motor with load inertia ``J`` (kg m^2) behind a gear ``N``.

    States: joint angle, motor speed, armature current.
    """
    A = [[0, 1 / N, 0], [0, -B / J, KT / J], [0, -KT / L, -R / L]]
    return control.ss(A, [[0], [0], [1 / L]], [[1, 0, 0]], [[0]])


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=2)
    args = parser.parse_args(argv)

    loop = tuner.loop(
        "motor",
        plant=motor,
        parameters={"J": [2e-4, 8e-4], "N": [20.0, 40.0]},
        qft={
            "stability": 1.3,
            "sensitivity": {"bound": 2.0, "up_to": 100},
            "tracking": {"lower": "1/(0.5*s + 1)^2", "upper": "1/(0.05*s + 1)", "up_to": 10},
        },
        evaluate={"horizon": 5, "samples": 20},
    )
    design = tuner.design(
        loop, "qft", controller="pid", prefilter="first-order", starts=args.starts, descend=False
    )
    certificate = api.verify(loop, design)
    print(f"{design.status}; certificate passed: {certificate.passed}")
    for spec in certificate.specs:
        if spec.passed is not None:
            print(f"  {spec.name:16s} margin {spec.margin_db:+.3g} dB at {spec.parameters}")
    worst = certificate.spec("stability").parameters
    loops = tuner.to_control(design, loop, worst)
    poles = control.poles(loops.T)
    print(f"closed-loop poles at {worst}: {np.round(np.sort_complex(poles), 2)}")
    t = np.linspace(0, 5, 501)
    reference = loops.prefilter * loops.T if loops.prefilter is not None else loops.T
    y = control.step_response(reference, t).outputs
    print(f"step response: y(5 s) = {y[-1]:.4f}, peak {y.max():.4f}")
    return {"design": design, "certificate": certificate, "poles": poles, "step": y}


if __name__ == "__main__":
    main()
