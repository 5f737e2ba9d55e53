"""The SQP's derivatives of a QFT NLP, assembled from those of one template point.

casadi derives a constraint Jacobian and a Lagrangian Hessian from the mapped graph of the NLP
itself, but those functions cost about three times as much to evaluate as the ones assembled
here, and a solve is mostly their evaluations.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def derivatives(
    point: ca.Function, others: ca.Function, index: np.ndarray, data: ca.DM, n: int
) -> dict[str, ca.Function]:
    """The SQP's constraint Jacobian and Lagrangian Hessian (casadi's ``jac_fg`` and
    ``hess_lag`` options), assembled from the derivatives of one point: the point function's
    Jacobian and multiplier-weighted Hessian, mapped over all points (the Hessian summed by the
    map), and those of the other constraints and the objective.

    Parameters
    ----------
    point
        The point function (``tuner.designers.qft.nlp.point_function``) of ``n`` variables.
    others
        The other constraints and the objective, one function of the variables.
    index
        The spec rows: indices into the column-major ``(4, points)`` output of the mapped point
        function.
    data
        ``(Re P, Im P, w)`` of every point, one column each.
    n
        Number of optimisation variables.
    """
    x, d, weights = ca.SX.sym("x", n), ca.SX.sym("d", 3), ca.SX.sym("m", 4)
    q = point(x, d)
    point_jacobian = ca.Function("point_jac", [x, d], [q, ca.densify(ca.jacobian(q, x)).T])
    point_hessian = ca.Function(
        "point_hess", [x, d, weights], [ca.densify(ca.hessian(ca.dot(weights, q), x)[0])]
    )
    c, f = others(x)
    lam_c, lam_f = ca.SX.sym("lam_c", c.numel()), ca.SX.sym("lam_f")
    others_jacobian = ca.Function(
        "others_jac", [x], [f, ca.gradient(f, x), c, ca.densify(ca.jacobian(c, x))]
    )
    others_hessian = ca.Function(
        "others_hess", [x, lam_f, lam_c],
        [ca.densify(ca.hessian(lam_f * f + ca.dot(lam_c, c), x)[0])],
    )  # fmt: skip

    points, rows = data.shape[1], index.tolist()
    X, p = ca.MX.sym("x", n), ca.MX.sym("p", 0)
    LF, LG = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", index.size + c.numel())
    values, jacobian_t = point_jacobian.map("points_jac", "serial", points, [0], [])(X, data)
    f_value, f_gradient, c_value, c_jacobian = others_jacobian(X)
    jac_fg = ca.Function(
        "nlp_jac_fg", [X, p],
        [f_value, f_gradient, ca.vertcat(ca.vec(values)[rows], c_value),
         ca.vertcat(jacobian_t.T[rows, :], c_jacobian)],
        ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"],
    )  # fmt: skip
    # The multipliers of the spec rows, scattered back to (quantity, point).
    scatter = ca.DM(ca.Sparsity.triplet(4 * points, index.size, rows, list(range(index.size))), 1.0)
    point_weights = ca.reshape(ca.mtimes(scatter, LG[: index.size]), 4, points)
    summed = point_hessian.map("points_hess", "serial", points, [0], [0])
    hessian = summed(X, data, point_weights) + others_hessian(X, LF, LG[index.size :])
    hess_lag = ca.Function(
        "nlp_hess_l", [X, p, LF, LG], [hessian], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]
    )
    return {"jac_fg": jac_fg, "hess_lag": hess_lag}
