"""A serial manipulator as a pinocchio model, with its motors: the seed paper's eq. (1) and (5).

A robot file (TOML, e.g. ``problems/robots/puma560.toml``) lists the joints base to tip, each
with standard Denavit-Hartenberg parameters, the link's mass, centre of mass and inertia about it
(in the link frame), joint limits, a workspace box for operating points and a motor table (see
:class:`tuner.robot.actuators.Motor`). :func:`load` validates every value and builds the
pinocchio model; a link whose rotational inertia is not positive definite raises SpecError naming
the file and the link.

The joint-space dynamics are::

    (M(q) + diag(G^2 Jm)) q'' + C(q, q') q' + g(q) = tau_motor(u, q') - tau_p

with M, C and g from pinocchio (``crba``, ``nonLinearEffects``; the rotor inertias are the
model's ``armature``, so ``rnea``/``aba`` include them), the motor torque with viscous and Coulomb
friction from :meth:`Motor.joint_torque`, and ``tau_p`` an unmodelled disturbance. Joints can be
*held* (locked by their brakes): they keep their position, and the free joints move under the
sub-block of M at the full configuration.

pinocchio is imported here and nowhere else.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from tuner import files, settings
from tuner.errors import SpecError
from tuner.robot.actuators import Motor
from tuner.toml import Table

#: Keys of a motor table, in the order of :class:`Motor`'s fields (Tc is a pair).
_MOTOR_KEYS = ("Jm", "B", "Tc", "G", "Km", "Kb", "Ra", "u_max")
#: Motor constants that must be > 0 (the rest must be >= 0).
_MOTOR_POSITIVE = ("G", "Km", "Kb", "Ra", "u_max")
#: The keys of a joint's table.
_JOINT_KEYS = ("name", "dh", "mass", "com", "inertia", "limits_deg", "workspace_deg", "motor")


@dataclass(frozen=True)
class Joint:
    """One revolute joint and the link it moves (standard DH, SI units, angles in rad)."""

    name: str
    d: float
    a: float
    alpha: float
    mass: float
    com: tuple[float, float, float]
    inertia: np.ndarray
    limits: tuple[float, float]
    workspace: tuple[float, float]
    motor: Motor


class Robot:
    """A serial manipulator: its joints and motors, and the pinocchio model built from them.

    Parameters
    ----------
    name
        The robot's name.
    joints
        The joints, base to tip.
    gravity
        Gravity vector in the base frame, m/s^2.
    source
        Where the data came from (for messages).
    """

    def __init__(
        self,
        name: str,
        joints: Sequence[Joint],
        gravity: Sequence[float],
        *,
        source: str = "<api>",
    ) -> None:
        self.name = name
        self.joints = tuple(joints)
        self.source = source
        self.gravity = np.asarray(gravity, dtype=float)
        self.model = _build(self.joints, self.gravity)
        self.data = self.model.createData()
        self.motors = tuple(j.motor for j in self.joints)
        self.gain = np.array([m.gain for m in self.motors])
        self.u_max = np.array([m.u_max for m in self.motors])

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def workspace(self) -> np.ndarray:
        """``(dof, 2)`` workspace box, rad."""
        return np.array([j.workspace for j in self.joints])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``M(q) + diag(G^2 Jm)``, symmetric (pinocchio's ``crba`` fills the upper triangle)."""
        upper = np.triu(pin.crba(self.model, self.data, np.asarray(q, dtype=float)))
        return upper + np.triu(upper, 1).T

    def bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques ``C(q, q') q' + g(q)``."""
        return pin.nonLinearEffects(self.model, self.data, _vector(q), _vector(v)).copy()

    def gravity_torque(self, q: np.ndarray) -> np.ndarray:
        """``g(q)``: the torques that hold the arm at rest at ``q``."""
        return pin.computeGeneralizedGravity(self.model, self.data, _vector(q)).copy()

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Joint torques for the motion ``(q, q', q'')`` (pinocchio's RNEA, armature included)."""
        return pin.rnea(self.model, self.data, _vector(q), _vector(v), _vector(a)).copy()

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations under torques ``tau`` (pinocchio's ABA, armature included)."""
        return pin.aba(self.model, self.data, _vector(q), _vector(v), _vector(tau)).copy()

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic (rotors included) plus potential energy, J."""
        q, v = _vector(q), _vector(v)
        return float(0.5 * v @ self.mass_matrix(q) @ v + self.potential_energy(q))

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy of the links, J (zero at the base frame's origin)."""
        return float(pin.computePotentialEnergy(self.model, self.data, _vector(q)))

    def acceleration(
        self,
        q: np.ndarray,
        v: np.ndarray,
        u: np.ndarray,
        free: np.ndarray,
        disturbance: np.ndarray | None = None,
    ) -> np.ndarray:
        """Accelerations of the ``free`` joints (indices) under applied voltages ``u``.

        Held joints have zero speed in ``v`` and keep their place in ``q``; ``u`` and
        ``disturbance`` (the unmodelled ``tau_p``, subtracted) are per free joint.
        """
        mass = self.mass_matrix(q)[np.ix_(free, free)]
        bias = self.bias(q, v)[free]
        motor = np.array([self.motors[j].joint_torque(u[k], v[j]) for k, j in enumerate(free)])
        load = bias if disturbance is None else bias + disturbance
        return np.linalg.solve(mass, motor - load)

    def joint_index(self, number: int, *, source: str | None = None, key: str | None = None) -> int:
        """The 0-based index of joint ``number`` (1-based), or SpecError naming the valid ones."""
        if isinstance(number, bool) or not isinstance(number, int) or not 1 <= number <= self.dof:
            raise SpecError(
                f"robot {self.name!r} has no joint {number!r}",
                source=source,
                key=key,
                expected=f"a joint number in 1..{self.dof}",
                got=number,
            )
        return number - 1

    def configurations(self, count: int, seed: int) -> np.ndarray:
        """``(count, dof)`` configurations spread over the workspace box (scrambled Halton)."""
        from scipy.stats import qmc

        if count < 1:
            raise SpecError("at least one configuration", expected="count >= 1", got=count)
        unit = qmc.Halton(d=self.dof, scramble=True, seed=seed).random(count)
        low, high = self.workspace.T
        return low + unit * (high - low)


def load(path: str | Path) -> Robot:
    """Read and validate a robot file (TOML) and build its model.

    Raises
    ------
    SpecError
        If the file cannot be read, is not TOML, or any value is invalid (naming the key; for a
        inertia that is not positive definite, the link).
    """
    return from_dict(files.read_toml(path, "robot file"), source=str(path))


def from_dict(data: object, *, source: str = "<api>") -> Robot:
    """Validate a robot given as nested mappings (the parsed TOML) and build it."""
    top = Table(data, source, "")
    top.expect(("name", "description", "gravity", "joints"))
    name = top.name("name", "robot name")  # an identified problem is named after it
    top.string("description")
    gravity = top.numbers("gravity", 3, required=True)
    raw = top.raw("joints", required=True)
    if not isinstance(raw, list) or not raw:
        raise top.error("joints", "wrong type", "a non-empty array of tables [[joints]]", raw)
    joints = [_joint(Table(item, source, f"joints[{i + 1}]")) for i, item in enumerate(raw)]
    top.finish()
    robot = Robot(name, joints, gravity, source=source)
    _check_mass_matrix(robot)
    return robot


def _joint(table: Table) -> Joint:
    table.expect(_JOINT_KEYS)
    name = table.string("name", required=True)
    dh = table.table("dh", required=True)
    dh.expect(("d", "a", "alpha_deg"))
    d = dh.number("d", required=True)
    a = dh.number("a", required=True)
    alpha = math.radians(dh.number("alpha_deg", required=True))
    dh.finish()
    mass = table.number("mass", required=True)
    if mass < 0:
        raise table.error("mass", f"link {name!r}: negative mass", "a mass >= 0", mass)
    com = table.numbers("com", 3, required=True)
    inertia = _inertia(table, name)
    limits = _interval(table, "limits_deg")
    workspace = _interval(table, "workspace_deg")
    if not (limits[0] <= workspace[0] and workspace[1] <= limits[1]):
        raise table.error(
            "workspace_deg",
            f"link {name!r}: workspace outside the joint limits",
            f"inside [{math.degrees(limits[0]):g}, {math.degrees(limits[1]):g}] deg",
            [math.degrees(w) for w in workspace],
        )
    motor = _motor(table.table("motor", required=True), name)
    table.finish()
    return Joint(name, d, a, alpha, mass, com, inertia, limits, workspace, motor)


def _interval(table: Table, key: str) -> tuple[float, float]:
    low, high = table.numbers(key, 2, required=True)
    if not low < high:
        raise table.error(key, "`low < high` must hold", "[low, high] in degrees", [low, high])
    return math.radians(low), math.radians(high)


def _inertia(table: Table, name: str) -> np.ndarray:
    """The rotational inertia about the centre of mass, checked positive definite."""
    ixx, iyy, izz, ixy, iyz, ixz = table.numbers("inertia", 6, required=True)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0:
        raise table.error(
            "inertia",
            f"link {name!r}: the inertia is not positive definite "
            f"(principal moments {', '.join(f'{m:.4g}' for m in moments)})",
            "[Ixx, Iyy, Izz, Ixy, Iyz, Ixz] of a positive-definite matrix",
            [ixx, iyy, izz, ixy, iyz, ixz],
        )
    return inertia


def _motor(table: Table, name: str) -> Motor:
    table.expect(_MOTOR_KEYS)
    values = {}
    for key in _MOTOR_KEYS:
        if key == "Tc":
            tc = table.numbers("Tc", 2, required=True)
            if min(tc) < 0:
                raise table.error("Tc", f"link {name!r}: negative friction", "magnitudes >= 0", tc)
            values[key] = tc
            continue
        value = table.number(key, required=True, positive=key in _MOTOR_POSITIVE)
        if value < 0:
            raise table.error(key, f"link {name!r}: negative value", "a number >= 0", value)
        values[key] = value
    table.finish()
    return Motor(**values)


def _build(joints: Sequence[Joint], gravity: np.ndarray) -> pin.Model:
    """The pinocchio model: each joint a revolute about the z axis of the previous DH frame."""
    model = pin.Model()
    model.gravity = pin.Motion(gravity, np.zeros(3))
    parent, placement = 0, pin.SE3.Identity()
    for joint in joints:
        index = model.addJoint(parent, pin.JointModelRZ(), placement, joint.name)
        # The fixed part of the DH transform, Tz(d) Tx(a) Rx(alpha): from the joint frame (frame
        # i-1 turned by q_i) to link frame i, where the link's inertia is given.
        link = pin.SE3(pin.utils.rotate("x", joint.alpha), np.array([joint.a, 0.0, joint.d]))
        body = pin.Inertia(joint.mass, np.array(joint.com), joint.inertia)
        model.appendBodyToJoint(index, body, link)
        parent, placement = index, link
    model.armature = np.array([j.motor.armature for j in joints])
    model.lowerPositionLimit = np.array([j.limits[0] for j in joints])
    model.upperPositionLimit = np.array([j.limits[1] for j in joints])
    return model


def _check_mass_matrix(robot: Robot) -> None:
    """M(q) must be positive definite: at the zero configuration and across the workspace."""
    configurations = np.vstack([np.zeros(robot.dof), robot.workspace.T])
    for q in configurations:
        smallest = float(np.linalg.eigvalsh(robot.mass_matrix(q))[0])
        if smallest <= settings.ROBOT_MIN_INERTIA_EIGENVALUE:
            raise SpecError(
                "the joint-space inertia M(q) is not positive definite",
                source=robot.source,
                key="joints",
                expected=f"smallest eigenvalue > {settings.ROBOT_MIN_INERTIA_EIGENVALUE:g}",
                got=f"{smallest:.4g} at q = {np.round(q, 4).tolist()}",
            )


def _vector(value: np.ndarray | Sequence[float]) -> np.ndarray:
    return np.ascontiguousarray(value, dtype=float)
