"""Tests of tuner.robot.model and tuner.robot.actuators: the PUMA 560 in pinocchio, its motors,
and the validation of robot files."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tuner.errors import SpecError
from tuner.robot import model

ROOT = Path(__file__).resolve().parents[2]
PUMA = ROOT / "problems" / "robots" / "puma560.toml"

#: Corke's "nominal" configuration qn of the PUMA 560.
QN = np.array([0.0, math.pi / 4, math.pi, 0.0, math.pi / 4, 0.0])


def _raw() -> dict:
    return tomllib.loads(PUMA.read_text(encoding="utf-8"))


def test_inertia_and_gravity_match_the_robotics_toolbox(puma):
    # Reference: P. Corke, "Robotics, Vision and Control" (2011), sec. 9.2, the Robotics
    # Toolbox's p560.inertia(qn) and p560.gravload(qn) for the same parameters (armature
    # inertias G^2 Jm included), printed to 4 decimals.
    expected = np.array(
        [
            [3.6594, -0.4044, 0.1006, -0.0025, 0.0000, -0.0000],
            [-0.4044, 4.4137, 0.3509, 0.0000, 0.0024, 0.0000],
            [0.1006, 0.3509, 0.9378, 0.0000, 0.0015, 0.0000],
            [-0.0025, 0.0000, 0.0000, 0.1925, 0.0000, 0.0000],
            [0.0000, 0.0024, 0.0015, 0.0000, 0.1713, 0.0000],
            [-0.0000, 0.0000, 0.0000, 0.0000, 0.0000, 0.1941],
        ]
    )
    np.testing.assert_allclose(puma.mass_matrix(QN), expected, atol=6e-5)
    gravload = np.array([0.0, 31.6399, 6.0351, 0.0, 0.0283, 0.0])
    np.testing.assert_allclose(puma.gravity_torque(QN), gravload, atol=6e-5)


def test_mass_matrix_is_symmetric_positive_definite_and_consistent_with_rnea_aba(puma):
    rng = np.random.default_rng(3)
    for q in puma.configurations(16, seed=4):
        v, a = rng.normal(size=(2, puma.dof))
        mass = puma.mass_matrix(q)
        np.testing.assert_array_equal(mass, mass.T)
        assert np.linalg.eigvalsh(mass)[0] > 0
        tau = puma.inverse_dynamics(q, v, a)
        # Eq. (1) without friction: M(q) q'' + C(q, q') q' + g(q) = tau.
        np.testing.assert_allclose(mass @ a + puma.bias(q, v), tau, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(puma.forward_dynamics(q, v, tau), a, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(puma.bias(q, np.zeros(6)), puma.gravity_torque(q), atol=1e-12)


def test_energy_is_conserved_without_friction_and_inputs(puma):
    # With no motor torque at all (friction, back-EMF and voltage off) the arm is a conservative
    # system: over 2 s of swinging under gravity E = T + V drifts by less than 1e-9 of the
    # energy exchanged (the range of V), at solver tolerance 1e-11.
    q0 = np.array([0.3, 0.5, -1.0, 0.4, 0.8, 0.2])
    v0 = np.array([1.0, -0.5, 0.8, 2.0, -1.5, 3.0])

    def rhs(_t, x):
        return np.concatenate([x[6:], puma.forward_dynamics(x[:6], x[6:], np.zeros(6))])

    solution = solve_ivp(
        rhs, (0.0, 2.0), np.concatenate([q0, v0]), method="DOP853", rtol=1e-11, atol=1e-11
    )
    assert solution.success
    energy = np.array([puma.energy(x[:6], x[6:]) for x in solution.y.T])
    potential = np.array([puma.potential_energy(x[:6]) for x in solution.y.T])
    exchanged = potential.max() - potential.min()
    assert exchanged > 1.0  # the arm really swings (joules)
    assert np.abs(energy - energy[0]).max() < 1e-9 * exchanged


def test_motor_constants_follow_eqs_2_to_5(puma):
    motor = puma.motors[0]
    # Joint 1 from the data file: G = 62.6111, Km = Kb = 0.2611, Ra = 2.1, B = 1.48e-3, Jm = 2e-4.
    assert motor.armature == pytest.approx(62.6111**2 * 200e-6)
    assert motor.gain == pytest.approx(62.6111 * 0.2611 / 2.1)
    assert motor.damping == pytest.approx(62.6111**2 * (1.48e-3 + 0.2611**2 / 2.1))
    k, t = motor.linear_plant(2.0)
    assert k == pytest.approx(0.2611 / (62.6111 * (2.1 * 1.48e-3 + 0.2611**2)))
    assert t == pytest.approx((2.0 + motor.armature) / motor.damping)
    # Coulomb friction opposes the motion, with its own magnitude per direction.
    assert motor.joint_torque(0.0, 1.0) < -motor.G * 0.395 * 0.99
    assert motor.joint_torque(0.0, -1.0) > motor.G * 0.435 * 0.99
    assert motor.voltage(100.0) == 40.0


def test_non_positive_definite_inertia_names_file_and_link(tmp_path):
    raw = PUMA.read_text(encoding="utf-8").replace(
        "inertia = [0.13, 0.524, 0.539, 0.0, 0.0, 0.0]",
        "inertia = [0.13, 0.524, 0.539, 0.6, 0.0, 0.0]",
    )
    path = tmp_path / "bad.toml"
    path.write_text(raw, encoding="utf-8")
    with pytest.raises(
        SpecError, match=r"joints\[2\]\.inertia: link 'shoulder'.*not positive"
    ) as err:
        model.load(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["joints"][0]["motor"].pop("Ra"), "joints\\[1\\].motor.Ra: missing key"),
        (lambda d: d["joints"][1]["motor"].update(G=-1.0), "motor.G: wrong value"),
        (lambda d: d["joints"][2].update(mass=-4.8), "link 'elbow': negative mass"),
        (lambda d: d["joints"][0].update(colour="red"), "joints\\[1\\].colour: unknown key"),
        (
            lambda d: d["joints"][0]["dh"].update(alpha=d["joints"][0]["dh"].pop("alpha_deg")),
            "joints\\[1\\].dh.alpha: unknown key 'alpha'; did you mean 'alpha_deg'",
        ),
        (lambda d: d["joints"][0].update(workspace_deg=[-170.0, 0.0]), "outside the joint"),
        (lambda d: d.update(joints=[]), "joints: wrong type"),
        (lambda d: d.update(gravity=[0.0, -9.81]), "gravity: wrong type"),
    ],
)
def test_bad_robot_data_is_located(edit, message):
    data = _raw()
    edit(data)
    with pytest.raises(SpecError, match=message):
        model.from_dict(data, source="robot.toml")


def test_unknown_joint_and_unreadable_file(puma, tmp_path):
    with pytest.raises(SpecError, match=r"no joint 7; expected a joint number in 1\.\.6"):
        puma.joint_index(7)
    with pytest.raises(SpecError, match="cannot read robot file"):
        model.load(tmp_path / "missing.toml")
    (tmp_path / "broken.toml").write_text("name = ", encoding="utf-8")
    with pytest.raises(SpecError, match="not valid TOML"):
        model.load(tmp_path / "broken.toml")
