"""The condensed QP: a QP with its equality rows eliminated through a null-space basis.

The full QP (the layout of :class:`~hybrid_qp.control.solvers.problem.QPProblem`)

    min 1/2 w' H w + c' w   s.t.   A_eq w = b,   G w <= h,   lb <= w <= ub      w (n,)

with ``A_eq`` (n_eq, n) of full row rank is the same problem as

    min 1/2 xi' (Z' H Z) xi + (Z' (H w_p + c))' xi
    s.t. lb - w_p <= Z xi <= ub - w_p,   G Z xi <= h - G w_p                     xi (n - n_eq,)

through ``w = w_p + Z xi``: ``w_p = A_eq# b`` (the minimum-norm solution of the equality rows)
and ``Z`` (n, n - n_eq) an **orthonormal** basis of ``A_eq``'s null space, so ``Z' H Z`` keeps
``H``'s conditioning and a warm start ``w0`` maps to ``xi0 = Z' (w0 - w_p)``.

Both come from one Householder QR of ``A_eq'`` = ``Q R`` written in CasADi SX
(:func:`condense_sx`, so that a compiled control step returns the condensed QP with its data):
``Q = [Q1 Q2]``, ``Z = Q2 = Q [0; I]``, ``w_p = Q1 R1^-T b = Q [R1^-T b; 0]`` (forward
substitution), ``Q`` applied as its reflections and never formed. With the QP's slack pairs
``(s+, s-)`` the common-mode directions enter ``Z`` as they are and the QR is that of a
smaller matrix (:func:`condense_sx`'s ``pairs``). The reflections are
unpivoted; each uses the stable sign ``v = x - alpha e1``, ``alpha = -sign(x_1) |x|``. The
rank check is the ratio ``min |R_kk| / max |R_kk|`` (:data:`CONDENSE_STATS`), squared to
compare with the normal-matrix pivot ratio of :data:`hybrid_qp.control.generated_step.RANK_TOL`
(``R1' R1 = A_eq A_eq'``): below it, the caller solves the full QP instead. (Unpivoted QR's
diagonal bounds the smallest singular value from above only, as the LDL pivots do.)

Infinite bounds become the finite ``+-``:data:`NO_BOUND` (DAQP's "no bound", 1e30) on the
general rows, so that ``inf - w_p`` stays a number DAQP ignores.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["CONDENSE_STATS", "NO_BOUND", "CondensedQP", "condense_sx"]

NO_BOUND = 1e30
"""A bound of this magnitude or more is no bound (DAQP's ``DAQP_INF``)."""

CONDENSE_STATS = ("rdiag_ratio",)
"""The entries of :func:`condense_sx`'s ``stats`` output."""


@dataclass
class CondensedQP:
    """One step's condensed QP (module docstring), numeric.

    Attributes:
        H: (m, m) ``Z' H Z``, m = n - n_eq.
        f: (m,) ``Z' (H w_p + c)``.
        A: (r, m) the general rows ``[Z; G Z]``, r = n + n_ineq (C-contiguous).
        upper, lower: (r,) their bounds ``[ub - w_p; h - G w_p]``, ``[lb - w_p; -NO_BOUND]``,
            clipped to ``[-NO_BOUND, NO_BOUND]``.
        w_p: (n,) the particular solution; Z: (n, m) the orthonormal null-space basis.
        rdiag_ratio: ``min |R_kk| / max |R_kk|`` of the QR of ``A_eq'`` (1 without rows).

    The arrays may be views of a compiled function's buffers: valid until its next call.
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    w_p: np.ndarray
    Z: np.ndarray
    rdiag_ratio: float

    def expand(self, xi: np.ndarray) -> np.ndarray:
        """``w = w_p + Z xi`` (n,)."""
        return self.w_p + self.Z @ xi

    def reduce(self, w: np.ndarray) -> np.ndarray:
        """``xi = Z' (w - w_p)`` (m,): the coordinates of ``w``'s projection on the set."""
        return self.Z.T @ (w - self.w_p)


def _householder(At: ca.SX) -> tuple[list[tuple[ca.SX, ca.SX]], ca.SX]:
    """The reflections ``(v_j, beta_j)`` (``v_j`` on rows ``j..n-1``) and ``R`` (k, k) upper
    triangular of ``At = Q [R; 0]``, ``Q = H_0 ... H_{k-1}``, ``H_j = I - beta_j v_j v_j'``
    (module docstring), for ``At`` (n, k), k <= n. Only the trailing columns are updated
    (the flops of one QR, ``2 k^2 (n - k/3)``); ``Q`` is never formed."""
    n, k = At.shape
    W = ca.SX(At)
    refl: list[tuple[ca.SX, ca.SX]] = []
    R = ca.SX.zeros(k, k)
    for j in range(k):
        x = W[j:, j]
        nx = ca.norm_2(x)
        alpha = ca.if_else(x[0] >= 0, -nx, nx)
        v = ca.vertcat(x[0] - alpha, x[1:])
        vv = ca.dot(v, v)
        beta = ca.if_else(vv > 0, 2.0 / ca.if_else(vv > 0, vv, 1.0), 0.0)
        R[j, j] = alpha
        if j + 1 < k:
            T = W[j:, j + 1:]
            T = T - (beta * v) @ (v.T @ T)
            R[j, j + 1:] = T[0, :]
            W[j:, j + 1:] = T
        refl.append((v, beta))
    return refl, R


def _apply_q(refl: list[tuple[ca.SX, ca.SX]], n: int, Y: ca.SX, first: int) -> ca.SX:
    """``Q E`` for ``E`` (n, c): ``first`` zero rows, then ``Y`` (``H_{k-1}`` applied first;
    each reflection touches only its rows)."""
    out = ca.vertcat(ca.SX.zeros(first, Y.shape[1]), Y)
    for j in reversed(range(len(refl))):
        v, beta = refl[j]
        B = out[j:, :]
        out[j:, :] = B - (beta * v) @ (v.T @ B)
    return out


def _null_basis(K: ca.SX, b: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``Z`` (n, n - k) orthonormal with ``K Z = 0``, ``u_p = K# b`` (n,) and the rank ratio
    ``min |R_kk| / max |R_kk|``, for ``K`` (k, n), k <= n (module docstring)."""
    k, n = K.shape
    if not k:
        return ca.SX.eye(n), ca.SX.zeros(n), ca.SX(1.0)
    refl, R = _householder(K.T)
    Z = _apply_q(refl, n, ca.SX.eye(n - k), k)
    y: list[ca.SX] = []  # R' y = b by forward substitution (R upper triangular)
    for i in range(k):
        acc = b[i]
        for j in range(i):
            acc = acc - R[j, i] * y[j]
        y.append(acc / R[i, i])
    u_p = _apply_q(refl, n, ca.vertcat(*y, ca.SX.zeros(n - k)), 0)
    absd = ca.fabs(ca.diag(R))
    return Z, u_p, ca.mmin(absd) / ca.mmax(absd)


def condense_sx(H: ca.SX, c: ca.SX, A_eq: ca.SX, b: ca.SX, G: ca.SX, h: ca.SX, lb: ca.SX,
                ub: ca.SX, pairs: int = 0) -> tuple[list[ca.SX], ca.SX]:
    """The condensed QP of the full QP's SX data (shapes as :class:`CondensedQP`'s sources:
    H (n, n), c (n,), A_eq (n_eq, n), b (n_eq,), G (n_ineq, n), h (n_ineq,), lb, ub (n,)).

    ``pairs = p > 0`` says the last ``2 p`` variables are ``(s+, s-)`` with ``A_eq``'s
    columns of ``s-`` the negated columns of ``s+`` (the QP's slack, :mod:`hybrid_qp.control.qp`):
    then the ``p`` directions ``(0, e_i, e_i) / sqrt 2`` are in the null space as they are, and
    the QR is that of the ``(n_eq, n - p)`` matrix ``[A_X, sqrt 2 A_s+]`` in the coordinates
    ``(X, (s+ - s-) / sqrt 2)`` (the map to ``w``, ``s+ = -s- = s~ / sqrt 2``, is an isometry
    orthogonal to those directions, so ``Z`` stays orthonormal).

    Returns:
        ``[H_r, f_r, A_r', upper, lower, w_p, Z]`` (``A_r'`` (m, r): column-major storage of
        it is ``A_r`` row-major) and ``stats`` (:data:`CONDENSE_STATS`).
    """
    n, n_eq = H.shape[0], A_eq.shape[0]
    if n_eq > n - pairs or not 0 <= 2 * pairs <= n:
        raise ValueError(f"{n_eq} equality rows on {n} variables ({pairs} slack pairs) "
                         "cannot be condensed")
    if pairs:
        n_x = n - 2 * pairs
        r2 = math.sqrt(2.0)
        K = ca.horzcat(A_eq[:, :n_x], r2 * A_eq[:, n_x:n_x + pairs])
        Zu, u_p, ratio = _null_basis(K, b)

        def to_w(U: ca.SX) -> ca.SX:
            return ca.vertcat(U[:n_x, :], U[n_x:, :] / r2, -U[n_x:, :] / r2)

        common = ca.DM.zeros(n, pairs)
        for i in range(pairs):
            common[n_x + i, i] = common[n_x + pairs + i, i] = 1.0 / r2
        Z = ca.horzcat(to_w(Zu), ca.SX(common))
        w_p = to_w(u_p)
    else:
        Z, w_p, ratio = _null_basis(A_eq, b)
    H_r = Z.T @ H @ Z
    f_r = Z.T @ (H @ w_p + c)
    A_r = ca.vertcat(Z, G @ Z) if G.shape[0] else Z
    upper = ca.vertcat(ub - w_p, h - G @ w_p) if G.shape[0] else ub - w_p
    lower = (ca.vertcat(lb - w_p, ca.SX.zeros(G.shape[0]) - NO_BOUND) if G.shape[0]
             else lb - w_p)
    upper = ca.fmin(ca.fmax(upper, -NO_BOUND), NO_BOUND)
    lower = ca.fmin(ca.fmax(lower, -NO_BOUND), NO_BOUND)
    return [ca.densify(x) for x in (H_r, f_r, A_r.T, upper, lower, w_p, Z)], ratio
