"""Exact sampling of step responses: companion realisations and Van Loan exponentials.

See :mod:`tuner.scoring.step` for the method; these are its realisation (steps 1-2), the Van Loan
block exponential on a halved step (steps 3-4) and the block propagation that samples every grid
point (step 5).
"""

from __future__ import annotations

import math

import numpy as np

from tuner import settings


def realise(den: np.ndarray, nums: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frequency-scaled companion realisations of ``nums[:, j] / den``.

    Parameters
    ----------
    den
        ``(N, n+1)`` denominators.
    nums
        ``(N, q, n+1)`` numerators padded to the denominator's width.

    Returns
    -------
    w0
        ``(N,)`` frequency scale: ``s = w0 s'`` and ``t' = w0 t``.
    a_tilde
        ``(N, n+1, n+1)`` state matrix of ``x~ = [x, r]`` in scaled time: companion block
        (controllable canonical form, input on the first state) plus the constant input r.
    c_tilde
        ``(N, q, n+1)`` output rows ``[C, D]`` so that ``response_j = c_tilde[:, j] @ x~``.
    """
    n = den.shape[1] - 1
    w0 = _frequency_scale(den)
    # Coefficient k multiplies s^(n-k) = w0^(n-k) s'^(n-k); dividing by a_0 w0^n makes the scaled
    # denominator monic, which leaves coefficient k divided by a_0 w0^k.
    scale = den[:, :1] * w0[:, None] ** np.arange(n + 1)
    alpha = den / scale
    beta = nums / scale[:, None, :]
    a_tilde = np.zeros((den.shape[0], n + 1, n + 1))
    a_tilde[:, 0, :n] = -alpha[:, 1:]
    a_tilde[:, 0, n] = 1.0
    a_tilde[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    direct = beta[:, :, :1]
    c_tilde = np.concatenate([beta[:, :, 1:] - direct * alpha[:, None, 1:], direct], axis=2)
    return w0, a_tilde, c_tilde


def _frequency_scale(den: np.ndarray) -> np.ndarray:
    """Geometric mean root magnitude ``|a_n / a_0|^(1/n)`` of each row (descending coefficients).

    A zero constant term (roots at the origin) would give 0: the lowest nonzero coefficient
    ``a_k`` is used instead, ``|a_k / a_0|^(1/k)``, the geometric mean of the nonzero roots'
    magnitudes. A row ``a_0 s^n`` gets 1.
    """
    nonzero = den != 0
    nonzero[:, 0] = False
    k = np.where(nonzero.any(axis=1), den.shape[1] - 1 - np.argmax(nonzero[:, ::-1], axis=1), 0)
    rows = np.arange(den.shape[0])
    ratio = np.abs(den[rows, k] / den[:, 0])
    return np.where(k > 0, ratio ** (1.0 / np.maximum(k, 1)), 1.0)


def van_loan_step(
    a_tilde: np.ndarray, c_error: np.ndarray, dt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact one-step matrices of the error integrals (Van Loan, 1978).

    With ``k = n+1`` and the augmented state ``[x~, I1, I2]`` (``I1' = e``, ``I2' = I1``), the
    block-triangular matrix ``[[-A~^T, c^T c, 0], [0, A_aug]] * dt`` has the exponential
    ``[[exp(-A~^T dt), G], [0, Phi_aug]]`` and ``W = Phi~^T G[:, :k]`` is the Gramian
    ``int_0^dt exp(A~^T s) c^T c exp(A~ s) ds``.

    The error row is normalised to unit length inside the matrix (and the results rescaled), so
    a large error gain does not inflate the norm below. The step is then halved p times so the
    matrix has 1-norm at most ``settings.STEP_EXPM_NORM`` (short, exact Taylor series); the
    halvings are undone on the pair (Phi_aug, W) by the doubling
    ``W(2a) = W(a) + Phi(a)^T W(a) Phi(a)``, which stays bounded for a stable loop where squaring
    the full matrix would overflow its ``exp(-A~^T t)`` block on stiff loops.

    Returns
    -------
    phi_aug
        ``(N, k+2, k+2)`` transition matrix of ``[x~, I1, I2]`` over dt.
    gramian
        ``(N, k, k)`` ISE Gramian over dt.
    """
    rows, k, _ = a_tilde.shape
    gain = np.linalg.norm(c_error, axis=1)
    gain[gain == 0] = 1.0  # e = 0: any scale will do
    unit = c_error / gain[:, None]
    m = np.zeros((rows, 2 * k + 2, 2 * k + 2))
    m[:, :k, :k] = -transpose(a_tilde)
    m[:, :k, k : 2 * k] = unit[:, :, None] * unit[:, None, :]
    m[:, k : 2 * k, k : 2 * k] = a_tilde
    m[:, 2 * k, k : 2 * k] = unit  # I1' = e / gain
    m[:, 2 * k + 1, 2 * k] = 1.0  # I2' = I1
    halvings = _halvings(_norm1(m) * dt)
    f = _expm_taylor(m * (dt * 0.5**halvings)[:, None, None])
    phi_aug = f[:, k:, k:]
    gramian = transpose(phi_aug[:, :k, :k]) @ f[:, :k, k : 2 * k]
    for level in range(int(halvings.max(initial=0))):
        idx = np.nonzero(halvings > level)[0]
        phi, w = phi_aug[idx], gramian[idx]
        gramian[idx] = w + transpose(phi[:, :k, :k]) @ w @ phi[:, :k, :k]
        phi_aug[idx] = phi @ phi
    phi_aug[:, k:, :k] *= gain[:, None, None]  # back to I1 = int e
    return phi_aug, gramian * (gain**2)[:, None, None]


def expm(x: np.ndarray) -> np.ndarray:
    """Exponentials of stacked square matrices by scaling, Taylor series and squaring.

    Each matrix gets its own number of halvings, so a stiff one does not cost the others.
    """
    halvings = _halvings(_norm1(x))
    f = _expm_taylor(x * (0.5**halvings)[:, None, None])
    for level in range(int(halvings.max(initial=0))):
        idx = np.nonzero(halvings > level)[0]
        f[idx] = f[idx] @ f[idx]
    return f


def _expm_taylor(x: np.ndarray) -> np.ndarray:
    """Exponentials of stacked matrices of 1-norm at most ``settings.STEP_EXPM_NORM``.

    Taylor series evaluated by Paterson-Stockmeyer (about ``2 sqrt(m)`` matrix products for
    degree m). The degree is the smallest whose remainder bound is below rounding at the norm
    bound; one degree for all matrices keeps each result independent of the batch it is in.
    """
    degree = _taylor_degree(settings.STEP_EXPM_NORM)
    stride = max(1, math.isqrt(degree))
    powers = [np.broadcast_to(np.eye(x.shape[-1]), x.shape), x]  # powers[j] = x^j, j <= stride
    while len(powers) <= stride:
        powers.append(powers[-1] @ x)
    coeff = [1 / math.factorial(j) for j in range(degree + 1)]

    def block(i: int) -> np.ndarray:
        # sum_j coeff[i*stride + j] x^j over j < stride: the i-th coefficient of the Horner
        # scheme in the variable x^stride.
        terms = range(i * stride, min((i + 1) * stride, degree + 1))
        return sum(coeff[j] * powers[j - i * stride] for j in terms)

    result = block(degree // stride)
    for i in range(degree // stride - 1, -1, -1):
        result = result @ powers[stride] + block(i)
    return result


def _taylor_degree(norm: float) -> int:
    """Smallest Taylor degree m with remainder ``norm^(m+1)/(m+1)! e^norm`` below
    ``eps/2 * e^-norm`` (the least possible ``||exp(X)||``), i.e. exact to rounding."""
    target = np.finfo(float).eps / 2 * math.exp(-2 * norm)
    degree, term = 0, norm
    while term > target:
        degree += 1
        term *= norm / (degree + 1)
    return degree


def _halvings(norm: np.ndarray) -> np.ndarray:
    """Halvings that bring each 1-norm to at most ``settings.STEP_EXPM_NORM`` (0 if non-finite)."""
    ratio = np.where(np.isfinite(norm), norm / settings.STEP_EXPM_NORM, 0.0)
    return np.ceil(np.log2(np.maximum(ratio, 1.0))).astype(int)


def _norm1(x: np.ndarray) -> np.ndarray:
    """Matrix 1-norm (largest absolute column sum) of stacked matrices."""
    return np.abs(x).sum(axis=-2).max(axis=-1)


def transpose(x: np.ndarray) -> np.ndarray:
    return np.swapaxes(x, -1, -2)


def _grid_blocks(points: int) -> tuple[int, int]:
    """Block length ``B`` (about ``sqrt(points)``) and number of blocks covering the grid."""
    block = math.isqrt(points - 1) + 1
    return block, -(-points // block)


def grid_length(points: int) -> int:
    """Samples the block sampler computes (the grid rounded up to whole blocks)."""
    block, blocks = _grid_blocks(points)
    return block * blocks


def grid_samples(phi: np.ndarray, rows: np.ndarray, points: int, out: np.ndarray) -> np.ndarray:
    """Outputs ``rows @ x~_k`` at ``x~_k = phi^k e_n`` for ``k < points`` (block propagation).

    Rows ``rows @ phi^j`` for ``j < B`` and block starts ``phi^(mB) e_n`` cost about
    ``2 sqrt(points)`` small products; one batched product of the two gives all samples,
    ``x~_(mB+j) = phi^j phi^(mB) e_n``.

    Parameters
    ----------
    phi
        ``(c, k, k)`` one-step transition matrices.
    rows
        ``(c, q, k)`` output rows.
    points
        Grid points.
    out
        Contiguous ``(c, q, grid_length(points))`` array that receives the samples.

    Returns
    -------
    numpy.ndarray
        ``(c, q, points)`` view of ``out``.
    """
    c, q, k = rows.shape
    block, blocks = _grid_blocks(points)
    row_powers = np.empty((c, q, k, block))
    row_powers[..., 0] = rows
    for j in range(1, block):
        row_powers[..., j] = row_powers[..., j - 1] @ phi
    jump = np.linalg.matrix_power(phi, block)
    starts = np.empty((c, blocks, k))
    starts[:, 0] = 0.0
    starts[:, 0, -1] = 1.0
    for m in range(1, blocks):
        starts[:, m] = np.einsum("nij,nj->ni", jump, starts[:, m - 1])
    np.matmul(starts[:, None], row_powers, out=out.reshape(c, q, blocks, block))
    return out[:, :, :points]
