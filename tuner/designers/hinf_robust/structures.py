"""The controller of a :class:`~tuner.spec.specs.ControllerStructure` as ``K = X/Y``, affine in z.

The robust designer searches over a coefficient vector z with the numerator X and the monic
denominator Y affine in it (:class:`Parametrisation`). Two structures are shaped:

- ``pid-filter`` (``kp + ki/s + kd N s/(s + N)``): ``Y = s (s + N)``, X of degree 2 (proper), an
  integrator; N free, or fixed when the structure sets ``filter``;
- ``order`` (``order-N``): Y monic of degree N, X of degree N when ``proper`` (else N - 1, a
  strictly proper controller), ``Y(0) = 0`` with ``integrator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tuner.designers.hinf_robust.options import STRUCTURES
from tuner.designers.options import unknown_structure
from tuner.errors import SpecError
from tuner.lti import poly
from tuner.lti.tf import TF
from tuner.spec.specs import ControllerStructure


@dataclass(frozen=True)
class Parametrisation:
    """A controller ``K = X/Y`` affine in its free coefficients z.

    Attributes
    ----------
    structure
        The structure it parametrises.
    order
        Degree of the monic denominator Y.
    proper
        Whether X may have Y's degree (else ``deg X < deg Y``: strictly proper).
    integrator
        Whether Y(0) = 0.
    filter
        A fixed derivative-filter pole N of a PID (Y = s (s + N)); None leaves it free.
    """

    structure: ControllerStructure
    order: int
    proper: bool
    integrator: bool
    filter: float | None = None

    @classmethod
    def of(cls, structure: ControllerStructure) -> Parametrisation:
        """The parametrisation of ``structure`` (``pid-filter`` or ``order``).

        Raises
        ------
        SpecError
            For a structure of another kind.
        """
        if structure.kind == "pid-filter":
            return cls(structure, 2, True, True, structure.filter)
        if structure.kind == "order":
            return cls(structure, structure.order, structure.proper, structure.integrator)
        raise unknown_structure(structure.kind, "hinf-robust", STRUCTURES)

    @property
    def free_den(self) -> list[int]:
        """Indices (descending powers, 0 = s^order) of Y's free coefficients."""
        fixed = {0}
        if self.integrator:
            fixed.add(self.order)
        if self.filter is not None:
            fixed.add(self.order - 1)
        return [j for j in range(self.order + 1) if j not in fixed]

    @property
    def num_width(self) -> int:
        """Coefficients of X."""
        return self.order + 1 if self.proper else self.order

    @property
    def size(self) -> int:
        """Length of z: X's coefficients, then Y's free ones."""
        return self.num_width + len(self.free_den)

    def maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(Ax, ax, Ay, ay)`` with X's coefficients ``Ax z + ax`` and Y's ``Ay z + ay``."""
        nx, ny = self.num_width, self.order + 1
        Ax = np.zeros((nx, self.size))
        Ax[:, :nx] = np.eye(nx)
        Ay = np.zeros((ny, self.size))
        for k, j in enumerate(self.free_den):
            Ay[j, nx + k] = 1.0
        ay = np.zeros(ny)
        ay[0] = 1.0
        if self.filter is not None:
            ay[self.order - 1] = self.filter
        return Ax, np.zeros(nx), Ay, ay

    def split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """X's and Y's coefficients at z."""
        Ax, ax, Ay, ay = self.maps()
        return Ax @ z + ax, Ay @ z + ay

    def tf(self, z: np.ndarray) -> TF:
        """The controller at z."""
        X, Y = self.split(z)
        return TF(tuple(X.tolist()), tuple(Y.tolist()))

    def fit(self, controller: TF, a: float) -> np.ndarray:
        """The z of a controller brought into this structure (exactly where it fits).

        Too many zeros: ``a/(s + a)`` factors roll it off; too few poles: common ``(s + a)``
        factors pad it (the same controller); a PID's filter or an integrator the controller
        lacks replaces the corresponding coefficient (an approximation, judged by the caller).

        Raises
        ------
        SpecError
            For a controller of more poles than the structure's order.
        """
        num = np.array(controller.num) / controller.den[0]
        den = np.array(controller.den) / controller.den[0]
        excess = (num.size - 1) - (den.size - 1) + (0 if self.proper else 1)
        for _ in range(max(excess, 0)):
            num, den = num * a, np.convolve(den, [1.0, a])
        if den.size - 1 > self.order:
            raise SpecError(
                f"a controller of order {den.size - 1} does not fit {self.structure.describe()}",
                expected=f"order <= {self.order}",
                got=controller.to_dict(),
            )
        while den.size - 1 < self.order:
            num, den = np.convolve(num, [1.0, a]), np.convolve(den, [1.0, a])
        if self.integrator:
            den[-1] = 0.0
        if self.filter is not None:
            den[-2] = self.filter
        num = poly.pad_to(num, self.num_width)[0][-self.num_width :]
        return np.concatenate([num, den[self.free_den]])

    def gains(self, z: np.ndarray) -> dict[str, float] | None:
        """A PID's named gains (``kp + ki/s + kd N s/(s + N)``); None for other structures."""
        if self.structure.kind != "pid-filter":
            return None
        (x2, x1, x0), (_, n, _) = self.split(z)
        ki = x0 / n
        kp = (x1 - ki) / n
        return {"kp": float(kp), "ki": float(ki), "kd": float((x2 - kp) / n), "N": float(n)}
