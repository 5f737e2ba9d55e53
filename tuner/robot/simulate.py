"""Closed-loop validation of joint designs on the full nonlinear, coupled manipulator.

Every designed joint runs its own controller ``u = C(s) e`` with ``e = F(s) r - q`` (the
two-degree-of-freedom structure the designs were made for), all joints at once, on the model of
:mod:`tuner.robot.model`: M(q) with the rotors, Coriolis and gravity torques, viscous and
Coulomb friction, back-EMF and the voltage limits. Gravity and the coupling between joints are
the disturbances the designs must reject; joints without a design are held by their brakes.

Scenarios: a step of every designed joint from rest at several seeded configurations (the brakes
release at t = 0, so the loops catch the arm's weight while they start the move), and a smooth
point-to-point move (quintic polynomial). Each is scored per joint (ISE, IAE, ITAE of e,
overshoot and 2 % settling about the target, peak commanded voltage, time in saturation) and
beside what the linear models predict: the same simulation on the identified nominal plants
``K/(s (T s + 1))`` without saturation, and for steps the exact indices of
:func:`tuner.evaluate.score` over the corners of the identified box.

Integration: ``scipy.integrate.solve_ivp`` with ``settings.SIM_METHOD`` (LSODA), relative and
absolute tolerances ``settings.SIM_RTOL``/``SIM_ATOL`` and step at most ``SIM_MAX_STEP``; indices
by the trapezoid rule on the output grid (``SIM_OUTPUT_RATE``).
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import block_diag
from scipy.signal import tf2ss

from tuner import settings
from tuner.designs import Design
from tuner.errors import SpecError
from tuner.lti.tf import TF
from tuner.robot.model import Robot
from tuner.scoring.family import score
from tuner.spec.problem import Problem

#: A reference: time -> (r, r') per designed joint.
Reference = Callable[[float], tuple[np.ndarray, np.ndarray]]
#: The indices reported per joint, in table order.
INDICES = ("ise", "iae", "itae", "overshoot", "settling_time", "peak_voltage", "saturated_time")
#: Loop names of robot joints.
_JOINT_LOOP = re.compile(r"joint([1-9][0-9]*)")


def joint_number(loop: str | None) -> int:
    """The joint number of a loop named ``jointN`` (as :mod:`tuner.robot.identify` names them)."""
    match = _JOINT_LOOP.fullmatch(loop or "")
    if match is None:
        raise SpecError(
            "a robot design must be for a loop named jointN",
            key="loop",
            expected="joint1, joint2, ...",
            got=loop,
        )
    return int(match.group(1))


# --- controllers as state space ----------------------------------------------------------------


@dataclass(frozen=True)
class Controllers:
    """Every designed joint's C(s) and F(s) as one block-diagonal state-space system.

    ``F``: ``x_F' = A_F x_F + B_F r``, ``F r = C_F x_F + D_F r``. ``C`` is split into a
    polynomial part ``D0 + D1 s`` (an ideal PID's derivative acts on ``e' = (F r)' - q'``, which
    the measured joint speed gives exactly) and a strictly proper part ``(A_C, B_C, C_C)``.
    """

    a_f: np.ndarray
    b_f: np.ndarray
    c_f: np.ndarray
    d_f: np.ndarray
    a_c: np.ndarray
    b_c: np.ndarray
    c_c: np.ndarray
    d0: np.ndarray
    d1: np.ndarray

    @classmethod
    def from_designs(cls, designs: Sequence[Design]) -> Controllers:
        """Realise each design's controller and prefilter (companion form, per joint)."""
        n = len(designs)
        prefilters = [_proper_ss(d.prefilter or TF((1.0,), (1.0,)), d) for d in designs]
        parts = [_controller_ss(d) for d in designs]
        a_c, b_c, c_c, d0 = _blocks([(a, b, c, np.array([d0])) for a, b, c, d0, _ in parts], n)
        d1 = np.array([p[4] for p in parts])
        return cls(*_blocks(prefilters, n), a_c, b_c, c_c, d0, d1)

    @property
    def states(self) -> tuple[int, int]:
        """Numbers of prefilter and controller states."""
        return self.a_f.shape[0], self.a_c.shape[0]

    def prefilter_rest(self, r: np.ndarray) -> np.ndarray:
        """Prefilter state at rest under a constant reference ``r``."""
        if self.a_f.size == 0:
            return np.zeros(0)
        return -np.linalg.solve(self.a_f, self.b_f @ r)


def _controller_ss(design: Design) -> tuple[np.ndarray, ...]:
    """``(A, B, C, D0, D1)`` of C(s) = D0 + D1 s + C (sI - A)^-1 B."""
    c = design.controller
    excess = len(c.num) - len(c.den)
    if excess > 1:
        raise SpecError(
            "the controller's numerator degree exceeds its denominator's by more than one",
            key="controller",
            expected="a proper controller or one with an ideal derivative (PID)",
            got=c.to_dict(),
        )
    quotient, remainder = np.polydiv(np.array(c.num), np.array(c.den))
    quotient = np.concatenate([np.zeros(2 - quotient.size), quotient])
    strictly = TF(tuple(remainder[-(len(c.den) - 1) :]) if len(c.den) > 1 else (0.0,), c.den)
    a, b, cc, _ = _proper_ss(strictly, design)
    return a, b, cc, float(quotient[1]), float(quotient[0])


def _proper_ss(tf: TF, design: Design) -> tuple[np.ndarray, ...]:
    """``(A, B, C, D)`` of a proper SISO transfer function (empty matrices for a constant)."""
    if not tf.proper:
        raise SpecError("the prefilter is improper", key="prefilter", got=tf.to_dict())
    if len(tf.den) == 1:
        return (
            np.zeros((0, 0)),
            np.zeros((0, 1)),
            np.zeros((1, 0)),
            np.array([tf.num[0] / tf.den[0]]),
        )
    a, b, c, d = tf2ss(np.array(tf.num), np.array(tf.den))
    if np.any(np.linalg.eigvals(a).real > 0):
        raise SpecError(
            f"loop {design.loop}: an unstable controller or prefilter cannot start at rest",
            got=tf.to_dict(),
        )
    return a, b, c, d.ravel()


def _blocks(systems: Sequence[tuple[np.ndarray, ...]], n: int) -> tuple[np.ndarray, ...]:
    """Block-diagonal ``(A, B, C, D)`` of n SISO systems (B: states x n, C: n x states)."""
    size = sum(s[0].shape[0] for s in systems)
    a = block_diag(*[s[0] for s in systems]).reshape(size, size)
    b = np.zeros((a.shape[0], n))
    c = np.zeros((n, a.shape[0]))
    row = 0
    for k, (ak, bk, ck, _) in enumerate(systems):
        size = ak.shape[0]
        b[row : row + size, k] = bk.ravel()
        c[k, row : row + size] = ck.ravel()
        row += size
    return a, b, c, np.array([float(s[3][0]) for s in systems])


# --- plants ----------------------------------------------------------------------------------


class NonlinearPlant:
    """The manipulator: the designed joints move, the others are held at ``configuration``."""

    def __init__(self, robot: Robot, free: Sequence[int], configuration: np.ndarray) -> None:
        self.robot = robot
        self.free = np.asarray(free, dtype=int)
        self.configuration = np.asarray(configuration, dtype=float)
        self.u_max = robot.u_max[self.free]

    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Accelerations of the free joints at positions ``q`` and speeds ``v`` (free joints)."""
        full_q = self.configuration.copy()
        full_v = np.zeros(self.robot.dof)
        full_q[self.free], full_v[self.free] = q, v
        return self.robot.acceleration(full_q, full_v, u, self.free)


class LinearPlant:
    """Decoupled joints ``q/u = K/(s (T s + 1))`` without voltage limits (the linear model)."""

    def __init__(self, K: Sequence[float], T: Sequence[float]) -> None:
        self.K = np.asarray(K, dtype=float)
        self.T = np.asarray(T, dtype=float)
        self.u_max = np.full(self.K.size, np.inf)

    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``q'' = (K u - q') / T``."""
        return (self.K * u - v) / self.T


# --- scenarios and runs ------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """A move of the designed joints from rest at ``configuration`` (full, rad).

    ``kind`` is ``"step"`` (the reference jumps to ``target`` at t = 0) or ``"trajectory"``
    (a quintic from the start to ``target`` over ``duration`` seconds).
    """

    name: str
    kind: str
    configuration: np.ndarray
    target: np.ndarray
    horizon: float
    duration: float = 0.0

    def start(self, free: np.ndarray) -> np.ndarray:
        """Positions of the free joints at t = 0."""
        return self.configuration[free]

    def reference(self, free: np.ndarray) -> Reference:
        """The reference of the free joints, with its time derivative."""
        start, target = self.start(free), self.target
        if self.kind == "step":
            zero = np.zeros_like(target)
            return lambda _t: (target, zero)
        move, duration = target - start, self.duration

        def quintic(t: float) -> tuple[np.ndarray, np.ndarray]:
            tau = min(max(t / duration, 0.0), 1.0)
            s = tau**3 * (10 - 15 * tau + 6 * tau**2)
            ds = 30 * tau**2 * (1 - tau) ** 2 / duration
            return start + move * s, move * ds

        return quintic


@dataclass(frozen=True)
class Run:
    """A simulated closed loop: the output grid and every signal on it (free joints)."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    reference: np.ndarray
    error: np.ndarray
    command: np.ndarray
    voltage: np.ndarray
    success: bool
    message: str
    evaluations: int


def run(
    plant: NonlinearPlant | LinearPlant,
    controllers: Controllers,
    scenario: Scenario,
    free: np.ndarray,
) -> Run:
    """Integrate one scenario (``settings.SIM_METHOD``, ``SIM_RTOL``, ``SIM_ATOL``)."""
    n = free.size
    nf, nc = controllers.states
    reference = scenario.reference(free)
    start = scenario.start(free)
    c = controllers
    u_max = plant.u_max

    def signals(x: np.ndarray, r: np.ndarray, dr: np.ndarray) -> tuple[np.ndarray, ...]:
        q, v = x[:n], x[n : 2 * n]
        xf, xc = x[2 * n : 2 * n + nf], x[2 * n + nf :]
        dxf = c.a_f @ xf + c.b_f @ r
        error = c.c_f @ xf + c.d_f * r - q
        derror = c.c_f @ dxf + c.d_f * dr - v
        command = c.d0 * error + c.d1 * derror + c.c_c @ xc
        return q, v, dxf, xc, error, command

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        r, dr = reference(t)
        q, v, dxf, xc, error, command = signals(x, r, dr)
        u = np.clip(command, -u_max, u_max)
        return np.concatenate([v, plant.acceleration(q, v, u), dxf, c.a_c @ xc + c.b_c @ error])

    # The prefilter rests on the start position (the reference before t = 0).
    x0 = np.concatenate([start, np.zeros(n), c.prefilter_rest(start), np.zeros(nc)])
    steps = max(2, round(scenario.horizon * settings.SIM_OUTPUT_RATE) + 1)
    t = np.linspace(0.0, scenario.horizon, steps)
    solution = solve_ivp(
        rhs,
        (0.0, scenario.horizon),
        x0,
        method=settings.SIM_METHOD,
        t_eval=t,
        rtol=settings.SIM_RTOL,
        atol=settings.SIM_ATOL,
        max_step=settings.SIM_MAX_STEP,
    )
    x = solution.y
    if x.shape[1] < t.size:  # the integration stopped early: pad with NaN, flagged below
        x = np.hstack([x, np.full((x.shape[0], t.size - x.shape[1]), np.nan)])
    refs = np.array([reference(tk)[0] for tk in t]).T
    drefs = np.array([reference(tk)[1] for tk in t]).T
    columns = [signals(x[:, k], refs[:, k], drefs[:, k]) for k in range(t.size)]
    error = np.array([col[4] for col in columns]).T
    command = np.array([col[5] for col in columns]).T
    voltage = np.clip(command, -u_max[:, None], u_max[:, None])
    return Run(
        t,
        x[:n],
        x[n : 2 * n],
        refs,
        error,
        command,
        voltage,
        bool(solution.success),
        str(solution.message),
        int(solution.nfev),
    )


def scores(result: Run, scenario: Scenario, free: np.ndarray, u_max: np.ndarray) -> list[dict]:
    """Per free joint: the indices of ``INDICES``, the final error and whether it settled
    (inside the settling band over the last ``settings.SIM_REST_WINDOW`` seconds)."""
    t, dt = result.t, np.diff(result.t)
    rows = []
    start = scenario.start(free)
    for k in range(free.size):
        e, q, cmd = result.error[k], result.q[k], result.command[k]
        move = scenario.target[k] - start[k]
        offset = np.sign(move) * (q - scenario.target[k])
        outside = np.abs(q - scenario.target[k]) > settings.SETTLING_BAND * abs(move)
        last = np.flatnonzero(outside)
        if last.size == 0:
            settling = 0.0
        elif last[-1] == t.size - 1:
            settling = math.inf
        else:
            settling = float(t[last[-1] + 1])
        saturated = np.abs(cmd) > u_max[k]
        finite = bool(np.isfinite(q).all())
        rows.append(
            {
                "joint": int(free[k]) + 1,
                "ise": float(np.trapezoid(e**2, t)),
                "iae": float(np.trapezoid(np.abs(e), t)),
                "itae": float(np.trapezoid(t * np.abs(e), t)),
                "overshoot": float(100 * max(0.0, np.nanmax(offset)) / abs(move)),
                "settling_time": settling,
                "peak_voltage": float(np.nanmax(np.abs(cmd))),
                "saturated_time": float(np.sum(dt * (saturated[1:] | saturated[:-1]))),
                "final_error": float(abs(q[-1] - scenario.target[k])),
                "settled": bool(
                    result.success and finite and settling <= t[-1] - settings.SIM_REST_WINDOW
                ),
            }
        )
    return rows


# --- the validation ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One scenario's runs and scores: nonlinear, linear nominal, and the family's exact range."""

    scenario: Scenario
    nonlinear: Run
    nonlinear_scores: list[dict]
    linear: Run | None
    linear_scores: list[dict] | None
    family: list[dict] | None
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data (the scores, not the signals)."""
        s = self.scenario
        return {
            "scenario": s.name,
            "kind": s.kind,
            "configuration": s.configuration.tolist(),
            "target": s.target.tolist(),
            "horizon": s.horizon,
            "duration": s.duration,
            "integration": {
                "success": self.nonlinear.success,
                "message": self.nonlinear.message,
                "evaluations": self.nonlinear.evaluations,
                "seconds": self.seconds,
            },
            "nonlinear": self.nonlinear_scores,
            "linear_nominal": self.linear_scores,
            "linear_family": self.family,
        }


@dataclass(frozen=True)
class Validation:
    """Every case of a validation run, and how it was made."""

    robot: str
    method: str
    joints: list[int]
    cases: list[Case]
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        """Whether every joint settled in every case."""
        return all(row["settled"] for case in self.cases for row in case.nonlinear_scores)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data."""
        return {
            "robot": self.robot,
            "method": self.method,
            "joints": self.joints,
            "stable": self.stable,
            "options": self.options,
            "cases": [c.to_dict() for c in self.cases],
        }


def scenarios(
    robot: Robot,
    free: np.ndarray,
    *,
    configurations: int = settings.SIM_CONFIGURATIONS,
    seed: int = settings.SIM_SEED,
    step: float = settings.SIM_STEP,
    horizon: float = settings.SIM_HORIZON,
    trajectory: bool = True,
) -> list[Scenario]:
    """Steps at ``configurations`` seeded configurations, and one quintic move from the first.

    Every designed joint moves by ``step`` (rad) towards the middle of its workspace range, so
    that the move stays inside it.
    """
    for name, value in (("step", step), ("horizon", horizon)):
        if not (math.isfinite(value) and value > 0):
            raise SpecError(f"wrong {name}", key=f"--{name}", expected="a number > 0", got=value)
    starts = robot.configurations(configurations, seed)
    middle = robot.workspace.mean(axis=1)[free]
    result = []
    for i, q0 in enumerate(starts):
        direction = np.where(q0[free] <= middle, 1.0, -1.0)
        result.append(Scenario(f"step{i + 1}", "step", q0, q0[free] + direction * step, horizon))
    if trajectory:
        q0 = starts[0]
        direction = np.where(q0[free] <= middle, 1.0, -1.0)
        amplitude = settings.SIM_TRAJECTORY_AMPLITUDE
        result.append(
            Scenario(
                "trajectory",
                "trajectory",
                q0,
                q0[free] + direction * amplitude,
                horizon,
                min(settings.SIM_TRAJECTORY_DURATION, horizon),
            )
        )
    return result


def validate(
    robot: Robot,
    designs: Sequence[Design],
    *,
    problem: Problem | None = None,
    cases: Sequence[Scenario] | None = None,
    **scenario_options: Any,
) -> Validation:
    """Run every scenario on the nonlinear robot, and on the linear models when ``problem``
    (the identified problem the designs were made on) is given.

    Raises
    ------
    SpecError
        If a design's loop is not a joint of the robot, two designs are for one joint, or a
        controller cannot be realised.
    """
    if not designs:
        raise SpecError("no designs to validate", key="--designs", expected="one or more")
    numbers = [joint_number(d.loop) for d in designs]
    free = np.array([robot.joint_index(n, key="loop") for n in numbers])
    if len(set(numbers)) != len(numbers):
        raise SpecError("two designs for one joint", key="--designs", got=numbers)
    controllers = Controllers.from_designs(designs)
    linear = _linear_plant(problem, designs) if problem is not None else None
    chosen = list(cases) if cases is not None else scenarios(robot, free, **scenario_options)
    results = []
    for scenario in chosen:
        clock = time.perf_counter()
        plant = NonlinearPlant(robot, free, scenario.configuration)
        nonlinear = run(plant, controllers, scenario, free)
        seconds = time.perf_counter() - clock
        nonlinear_scores = scores(nonlinear, scenario, free, plant.u_max)
        linear_run = linear_scores = family = None
        if linear is not None:
            linear_run = run(linear, controllers, scenario, free)
            linear_scores = scores(linear_run, scenario, free, linear.u_max)
            if scenario.kind == "step":
                family = _family(problem, designs, scenario, free)
        results.append(
            Case(scenario, nonlinear, nonlinear_scores, linear_run, linear_scores, family, seconds)
        )
    methods = sorted({d.method for d in designs})
    return Validation(
        robot.name,
        "+".join(methods),
        numbers,
        results,
        {
            "method": settings.SIM_METHOD,
            "rtol": settings.SIM_RTOL,
            "atol": settings.SIM_ATOL,
            "max_step": settings.SIM_MAX_STEP,
            "output_rate": settings.SIM_OUTPUT_RATE,
            "coulomb_smoothing": settings.ROBOT_COULOMB_SMOOTHING,
        },
    )


def _linear_plant(problem: Problem, designs: Sequence[Design]) -> LinearPlant:
    """The nominal identified plants of the designed loops."""
    k, t = [], []
    for d in designs:
        nominal = dict(problem.loop(d.loop).plant.nominal)
        if set(nominal) != {"K", "T"}:
            raise SpecError(
                f"loop {d.loop}: not an identified K/(s(Ts+1)) plant",
                source=problem.source,
                expected="parameters K and T",
                got=sorted(nominal),
            )
        k.append(nominal["K"])
        t.append(nominal["T"])
    return LinearPlant(k, t)


def _family(
    problem: Problem, designs: Sequence[Design], scenario: Scenario, free: np.ndarray
) -> list[dict]:
    """Exact step indices over the identified box's corners, scaled to the step's size."""
    rows = []
    move = np.abs(scenario.target - scenario.start(free))
    for k, design in enumerate(designs):
        loop = problem.loop(design.loop)
        corners = score(loop, design, loop.plant.corners())
        scale = {"ise": move[k] ** 2, "iae": move[k], "itae": move[k], "peak_voltage": move[k]}
        row: dict[str, Any] = {"joint": int(free[k]) + 1, "stable": bool(corners.stable.all())}
        names = {"peak_voltage": "peak_effort"}
        for index in ("ise", "iae", "itae", "overshoot", "settling_time", "peak_voltage"):
            values = getattr(corners.indices, names.get(index, index)) * scale.get(index, 1.0)
            row[index] = [float(np.nanmin(values)), float(np.nanmax(values))]
        rows.append(row)
    return rows


def summary_rows(validation: Validation) -> list[dict[str, Any]]:
    """One row per case and joint: nonlinear indices beside the linear nominal's (flat)."""
    rows = []
    for case in validation.cases:
        for k, row in enumerate(case.nonlinear_scores):
            flat: dict[str, Any] = {"case": case.scenario.name, "joint": row["joint"]}
            for index in INDICES:
                flat[index] = row[index]
                if case.linear_scores is not None and index != "saturated_time":
                    flat[f"linear {index}"] = case.linear_scores[k][index]
            flat["settled"] = row["settled"]
            rows.append(flat)
    return rows


def bench_records(
    robot: Robot,
    problem: Problem,
    designs: Mapping[str, Mapping[str, Design]],
    **options: Any,
) -> list[dict[str, Any]]:
    """Nonlinear validation records of every method, for the benchmark tables.

    ``designs`` maps loop name -> design label -> Design (``tuner.bench.Result.designs``). The
    designs of one label on every ``jointN`` loop run together on the robot
    (:func:`validate`, ``options`` as its scenario options). One record per label and joint:
    the worst of each index over the cases, beside the worst of the linear nominal model, and
    whether the joint settled in every case.
    """
    labels = list(dict.fromkeys(label for by_label in designs.values() for label in by_label))
    records = []
    for label in labels:
        chosen = [
            by_label[label]
            for loop, by_label in designs.items()
            if label in by_label and _JOINT_LOOP.fullmatch(loop)
        ]
        if not chosen:
            continue
        ordered = sorted(chosen, key=lambda d: joint_number(d.loop))
        validation = validate(robot, ordered, problem=problem, **options)
        for k, design in enumerate(ordered):
            rows = [case.nonlinear_scores[k] for case in validation.cases]
            linear = [case.linear_scores[k] for case in validation.cases]
            record: dict[str, Any] = {
                "problem": problem.name,
                "robot": robot.name,
                "loop": design.loop,
                "design": label,
                "method": design.method,
                "cases": len(rows),
                "settled": all(row["settled"] for row in rows),
            }
            for index in INDICES:
                record[f"worst_{index}"] = max(row[index] for row in rows)
                if index != "saturated_time":
                    record[f"linear_worst_{index}"] = max(row[index] for row in linear)
            records.append(record)
    return records
