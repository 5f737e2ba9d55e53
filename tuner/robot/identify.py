"""Identification of the uncertain joint plants, as in the seed paper's Section II.B.

For every chosen joint and every operating point (a configuration in the robot's workspace, the
other joints held by their brakes) a voltage step is applied on top of the voltage that holds the
joint at rest against gravity, the joint angle is recorded (with seeded encoder noise), and
``q/u = K/(s (T s + 1))`` is fitted to the response by least squares. The parameter box that
covers every fit (widened by ``settings.IDENTIFY_PAD``) becomes the loop's plant family in a
problem file that :func:`tuner.spec.problem.load` reads; specs come from a template problem.

The fitted model class is checked per response: the normalised RMS error of the fit, and the
ratio of the residual to the noise (about 1 when the model explains all but the noise).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from tuner import files, names, settings, toml
from tuner.errors import SpecError
from tuner.robot.model import Robot
from tuner.spec import problem as problem_mod

#: The identified problem's name is the robot's name and this.
IDENTIFIED = "-identified"
#: Tables of a template loop copied into the identified loops (the plant and references are not).
_SPEC_TABLES = ("qft", "hinf", "evaluate")


@dataclass(frozen=True)
class Fit:
    """A fitted ``K/(s (T s + 1))`` step response.

    Attributes
    ----------
    K, T
        Gain (rad/(V s)) and time constant (s).
    residual_rms
        RMS of fit minus data, rad.
    nrmse
        ``residual_rms`` over the RMS of the response.
    r2
        Coefficient of determination.
    """

    K: float
    T: float
    residual_rms: float
    nrmse: float
    r2: float


@dataclass(frozen=True)
class Experiment:
    """One step experiment on one joint at one operating point, and its fit.

    ``physical_K``/``physical_T`` are the linearised motor-and-link values at the operating point
    (:meth:`tuner.robot.actuators.Motor.linear_plant` with the link's M_jj), the values a fit
    would find without Coulomb friction, gravity change and inertia change along the motion.
    """

    joint: int
    configuration: tuple[float, ...]
    step: float
    holding_voltage: float
    fit: Fit
    noise: float
    physical_K: float
    physical_T: float

    @property
    def noise_ratio(self) -> float:
        """Residual RMS over the noise level (nan without noise)."""
        return self.fit.residual_rms / self.noise if self.noise > 0 else math.nan

    @property
    def explained(self) -> bool:
        """Whether the fitted model explains the response (``settings.IDENTIFY_NRMSE_GOOD``)."""
        return self.fit.nrmse <= settings.IDENTIFY_NRMSE_GOOD

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data."""
        return {
            "joint": self.joint,
            "configuration": list(self.configuration),
            "step_volts": self.step,
            "holding_voltage": self.holding_voltage,
            "K": self.fit.K,
            "T": self.fit.T,
            "residual_rms": self.fit.residual_rms,
            "nrmse": self.fit.nrmse,
            "r2": self.fit.r2,
            "noise_ratio": self.noise_ratio,
            "explained": self.explained,
            "physical_K": self.physical_K,
            "physical_T": self.physical_T,
        }


@dataclass(frozen=True)
class Identification:
    """Every experiment of an identification run, grouped by joint (1-based numbers)."""

    robot: str
    source: str
    experiments: tuple[Experiment, ...]
    seed: int
    noise: float
    pad: float

    @property
    def joints(self) -> list[int]:
        """The identified joints, in the order asked."""
        return list(dict.fromkeys(e.joint for e in self.experiments))

    def of(self, joint: int) -> list[Experiment]:
        """The experiments on ``joint``."""
        return [e for e in self.experiments if e.joint == joint]

    def interval(self, joint: int, name: str) -> tuple[float, float]:
        """The padded interval of parameter ``name`` (``"K"`` or ``"T"``) over the joint's fits."""
        values = [getattr(e.fit, name) for e in self.of(joint)]
        return min(values) * (1 - self.pad), max(values) * (1 + self.pad)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON data: the settings of the run, the intervals and every experiment."""
        return {
            "robot": self.robot,
            "source": self.source,
            "seed": self.seed,
            "noise": self.noise,
            "pad": self.pad,
            "model": "K/(s*(T*s + 1))",
            "intervals": {
                f"joint{j}": {p: list(self.interval(j, p)) for p in ("K", "T")} for j in self.joints
            },
            "experiments": [e.to_dict() for e in self.experiments],
        }


def step_response(t: np.ndarray, K: float, T: float, step: float) -> np.ndarray:
    """Response of ``K/(s (T s + 1))`` from rest to a step of ``step`` volts at t = 0."""
    return K * step * (t + T * np.expm1(-t / T))


def fit_first_order(t: np.ndarray, y: np.ndarray, step: float) -> Fit:
    """Least-squares fit of ``K/(s (T s + 1))`` to a step response ``y(t)`` from rest.

    The start comes from the response's asymptote ``K step (t - T)`` over the second half of the
    record; K and T are then fitted as logarithms (both stay positive) by
    ``scipy.optimize.least_squares`` with ``settings.IDENTIFY_LSQ``.

    Raises
    ------
    SpecError
        If the data are not a usable step response (too short, non-finite, or not moving in the
        step's direction).
    """
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 4:
        raise SpecError("a step response needs matching 1-D t and y of 4 or more samples")
    if not (np.isfinite(t).all() and np.isfinite(y).all()) or step == 0:
        raise SpecError("the step response must be finite, with a nonzero step", got=step)
    late = t >= 0.5 * t[-1]
    slope, intercept = np.polyfit(t[late], y[late], 1)
    if slope * step <= 0:
        raise SpecError(
            "the response does not move in the step's direction; no K/(s(Ts+1)) fits it",
            got=f"slope {slope:.3g} rad/s for a {step:g} V step",
        )
    k0 = slope / step
    t0 = min(max(-intercept / slope, t[1] - t[0]), t[-1])

    def residual(x: np.ndarray) -> np.ndarray:
        return step_response(t, math.exp(x[0]), math.exp(x[1]), step) - y

    result = least_squares(residual, np.log([k0, t0]), **settings.IDENTIFY_LSQ)
    r = result.fun
    rms = float(np.sqrt(np.mean(r**2)))
    scale = float(np.sqrt(np.mean(y**2)))
    r2 = 1.0 - float(np.sum(r**2) / np.sum((y - y.mean()) ** 2))
    K, T = (float(v) for v in np.exp(result.x))
    return Fit(K, T, rms, rms / scale, r2)


def identify(
    robot: Robot,
    joints: Sequence[int],
    points: int,
    *,
    seed: int = settings.IDENTIFY_SEED,
    noise: float = settings.IDENTIFY_NOISE,
    pad: float = settings.IDENTIFY_PAD,
) -> Identification:
    """Step experiments on ``joints`` (1-based) at ``points`` operating points each, fitted.

    The operating points are the first ``points`` of a scrambled Halton sequence over the
    workspace box (seeded), the same for every joint. Noise is Gaussian, ``noise`` rad standard
    deviation, from a generator seeded with ``seed``.

    Raises
    ------
    SpecError
        On an unknown joint, a repeated joint, ``points < 1``, negative noise or pad, or a robot
        name too long to name the identified problem (:data:`IDENTIFIED` appended).
    """
    indices = [robot.joint_index(j, key="--joints") for j in joints]
    if len(set(indices)) != len(indices) or not indices:
        raise SpecError("joints must be distinct and at least one", key="--joints", got=joints)
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise SpecError("too few operating points", key="--points", expected=">= 1", got=points)
    if not (math.isfinite(noise) and noise >= 0):
        raise SpecError("wrong noise level", key="--noise", expected="a number >= 0", got=noise)
    if not (math.isfinite(pad) and 0 <= pad < 1):
        raise SpecError("wrong interval pad", expected="a fraction in [0, 1)", got=pad)
    # The identified problem is named after the robot: its name must be a name too (short enough).
    names.check_name(robot.name + IDENTIFIED, f"robot name (+ {IDENTIFIED!r}, the identified "
                     "problem's name)", source=robot.source, key="name")  # fmt: skip
    configurations = robot.configurations(points, seed)
    rng = np.random.default_rng(seed)
    experiments = []
    for index in indices:
        for q0 in configurations:
            experiments.append(_experiment(robot, index, q0, noise, rng))
    return Identification(robot.name, robot.source, tuple(experiments), seed, noise, pad)


def _experiment(
    robot: Robot, index: int, q0: np.ndarray, noise: float, rng: np.random.Generator
) -> Experiment:
    """Step joint ``index`` from rest at ``q0``, the others held; fit the recorded angle."""
    motor = robot.motors[index]
    hold = motor.holding_voltage(float(robot.gravity_torque(q0)[index]))
    # Step towards the middle of the workspace, so the joint stays inside it.
    low, high = robot.joints[index].workspace
    direction = 1.0 if q0[index] <= 0.5 * (low + high) else -1.0
    step = direction * settings.IDENTIFY_STEP_FRACTION * motor.u_max
    free = np.array([index])
    u = np.array([float(motor.voltage(hold + step))])

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        q, v = q0.copy(), np.zeros(robot.dof)
        q[index], v[index] = x
        return np.array([x[1], robot.acceleration(q, v, u, free)[0]])

    t = np.arange(0.0, settings.IDENTIFY_HORIZON, 1.0 / settings.IDENTIFY_SAMPLE_RATE)
    solution = solve_ivp(
        rhs,
        (0.0, t[-1]),
        [q0[index], 0.0],
        method=settings.SIM_METHOD,
        t_eval=t,
        rtol=settings.SIM_RTOL,
        atol=settings.SIM_ATOL,
        max_step=settings.SIM_MAX_STEP,
    )
    y = solution.y[0] - q0[index] + rng.normal(0.0, noise, t.size)
    fit = fit_first_order(t, y, step)
    link = robot.mass_matrix(q0)[index, index] - motor.armature
    physical_k, physical_t = motor.linear_plant(link)
    return Experiment(
        index + 1,
        tuple(float(v) for v in q0),
        step,
        hold,
        fit,
        noise,
        physical_k,
        physical_t,
    )


# --- problem file ------------------------------------------------------------------------------


def problem_text(
    identification: Identification,
    *,
    specs: str | Path | None = None,
    command: str | None = None,
) -> str:
    """The identified problem as TOML text: one loop ``jointN`` per identified joint.

    Each loop's ``[qft]``, ``[hinf]`` and ``[evaluate]`` tables come from the template problem
    ``specs`` (its loop of the same name, else its first loop); without a template the loops
    carry no specs. The nominal plant is the low corner (K_min, T_min), as in the seed paper's
    eqs. (9)-(11). Every fit is listed in a comment above its loop.

    Raises
    ------
    SpecError
        If the template cannot be read, or the text written would not load as a problem.
    """
    template = _template_loops(specs) if specs is not None else {}
    lines = [
        f"# Identified from {identification.source} by tuner.robot.identify: a "
        "K/(s*(T*s + 1)) fit per joint and operating point,",
        f"# intervals widened by {100 * identification.pad:g} % (seed "
        f"{identification.seed}, encoder noise {identification.noise:g} rad).",
    ]
    if command:
        lines.append(f"# Regenerate with: {command}")
    if specs is not None:
        lines.append(f"# Specs copied from {specs}.")
    lines += [
        f"name = {toml.dumps_value(identification.robot + IDENTIFIED)}",
        "description = "
        + toml.dumps_value(
            f"Joint plants of {identification.robot} identified from step responses"
        ),
    ]
    for joint in identification.joints:
        lines += ["", *_loop_lines(identification, joint, template)]
    text = "\n".join(lines) + "\n"
    try:
        problem_mod.from_dict(tomllib.loads(text), source="<identified problem>")
    except SpecError as exc:  # a template value the loader refuses in the new setting
        raise SpecError(f"the identified problem would not load: {exc}") from None
    return text


def write_problem(
    identification: Identification,
    path: str | Path,
    *,
    specs: str | Path | None = None,
    command: str | None = None,
) -> Path:
    """Write :func:`problem_text` to ``path`` atomically."""
    return files.write_text(path, problem_text(identification, specs=specs, command=command))


def _loop_lines(identification: Identification, joint: int, template: Mapping) -> list[str]:
    name = f"joint{joint}"
    k, t = identification.interval(joint, "K"), identification.interval(joint, "T")
    lines = [f"# --- joint {joint}: {len(identification.of(joint))} fit(s) ---"]
    for e in identification.of(joint):
        q = ", ".join(f"{v:.4f}" for v in e.configuration)
        lines.append(
            f"#   q = [{q}]  step {e.step:+.3g} V  K = {e.fit.K:.5g}  T = {e.fit.T:.5g}  "
            f"nrmse = {e.fit.nrmse:.2e}  residual/noise = {e.noise_ratio:.3g}"
        )
    lines += [
        f"[loops.{name}]",
        'plant = "K/(s*(T*s + 1))"',
        f"parameters = {{ K = [{toml.dumps_value(float(k[0]))}, {toml.dumps_value(float(k[1]))}], "
        f"T = [{toml.dumps_value(float(t[0]))}, {toml.dumps_value(float(t[1]))}] }}",
        f"nominal = {{ K = {toml.dumps_value(float(k[0]))}, T = {toml.dumps_value(float(t[0]))} }}",
    ]
    tables = template.get(name) or next(iter(template.values()), {})
    for key in _SPEC_TABLES:
        if key in tables:
            lines += ["", f"[loops.{name}.{key}]"]
            lines += [
                f"{toml.dumps_key(k)} = {toml.dumps_value(v)}" for k, v in tables[key].items()
            ]
    return lines


def _template_loops(specs: str | Path) -> dict[str, Any]:
    """The raw loop tables of a template problem (validated by loading it first)."""
    problem_mod.load(specs)
    with open(specs, "rb") as stream:
        return tomllib.load(stream)["loops"]
