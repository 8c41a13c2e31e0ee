"""The free vector ``X0`` of eq. (12): the paper's gradient step, or a step with a scale.

Both formulations use it: the pinv law adds its null-space projection ``(I - A# A) X0``
(12), the QP minimises ``|X - X0|`` on its rows (the same thing while no row is active).
``k`` is ``[gains] null_space`` [1/s]; the step kind is ``[objective] step``.

``"gradient"`` (the paper's, eq. 13): ``X0 = -k Gamma``, ``Gamma = (df/dX_act, 0)`` with
``f = k_to Lambda_to + dX_act' K_act dX_act`` (17). The posture part ``-k 2 K_act dX_act``
relaxes the actuated joints to mid-range at the rate ``k``; the tip-over part
``-k k_to dLambda_to/dX_act`` has the units of ``Lambda_to`` per radian, no physical scale:
how fast the margin recovers depends on the robot's size and pose.

``"margin_rate"``: the same posture part, and a tip-over part with a scale. With ``lambda_c``
the critical (smallest) edge measure of the support, ``D_c`` (n_X,) its rate row
(``d lambda_c / dt = D_c . X + ...``, :mod:`hybrid_qp.control.objective`), ``N = I - A# A``
and the deficit ``delta = max(0, margin_target - lambda_c)``::

    d = N D_c,     X_to = k_to k delta d / |d|^2     (|X_to|_inf capped at max_rate)

so that to first order the null-space motion raises the critical edge at
``d lambda_c / dt = k_to k delta``: with ``k_to = 1`` and ``k = 1/s`` the margin deficit
recovers at the rate 1/s (63 % in one second) as long as the null space has room
(``|d| > 0``) and the cap is not reached. ``D_c`` covers every column of ``X`` (the body's
unknown rates too), unlike ``Gamma``, which differentiates at a fixed body.

The step's size in the null space, ``|N X0|`` (2-norm over X, mixed units rad/s and m/s), is
reported by both formulations as ``null_space_norm``, the tip-over part's ``|X_to|`` as
``null_space_tip_norm``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_qp.control.objective import ObjectiveValue

__all__ = ["NULL_SPACE_STEPS", "NullSpaceStep", "null_space_step", "project_null_space"]

NULL_SPACE_STEPS = ("gradient", "margin_rate")
"""The ``[objective] step`` kinds (module docstring)."""

_TINY = 1e-12


@dataclass(frozen=True)
class NullSpaceStep:
    """``X0`` of one step and its projection.

    Attributes:
        X0: (n_X,) the free vector.
        N_X0: (n_X,) ``(I - A# A) X0``.
        tip_rate: Predicted ``d lambda_c / dt`` [1/s] of the tip-over part (0 for
            ``"gradient"`` or without a deficit).
        tip_norm: ``|X_to|`` (2-norm) of the tip-over part (``"margin_rate"``; 0 without a
            deficit; NaN for ``"gradient"``, whose tip-over part is not separate).
    """

    X0: np.ndarray
    N_X0: np.ndarray
    tip_rate: float = 0.0
    tip_norm: float = float("nan")

    @property
    def norm(self) -> float:
        """``|N X0|`` (2-norm)."""
        return float(np.linalg.norm(self.N_X0))

    def extras(self) -> dict[str, float]:
        """What a formulation reports of the step (``StepResult.extras``; the runner logs the
        two norms)."""
        return {"null_space_norm": self.norm, "null_space_tip_norm": self.tip_norm,
                "tip_rate": self.tip_rate}


def project_null_space(A: np.ndarray, A_pinv: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``(I - A# A) v``."""
    return v - A_pinv @ (A @ v)


def null_space_step(obj: ObjectiveValue, A: np.ndarray, A_pinv: np.ndarray, n_a: int,
                    X_cols: np.ndarray, *, kind: str, gain: float, k_to: float,
                    margin_target: float, max_rate: float) -> NullSpaceStep:
    """The free vector of this step (module docstring).

    Args:
        obj: (17) at the measured state.
        A, A_pinv: (m, n_X) the matrix of (10) and its pseudo-inverse (n_X, m).
        n_a: Number of actuated quantities (the first ``n_a`` entries of ``X``).
        X_cols: (n_X,) indices into ``z`` of ``X`` (``part.X``), to read ``D_z``.
        kind: One of :data:`NULL_SPACE_STEPS`.
        gain: ``k`` [1/s]; k_to, margin_target, max_rate: the ``[objective]`` values.
    """
    n_X = A.shape[1]
    X0 = np.zeros(n_X)
    if kind == "gradient":
        X0[:n_a] = -gain * obj.grad_act
        return NullSpaceStep(X0, project_null_space(A, A_pinv, X0))
    if kind != "margin_rate":
        raise ValueError(f"unknown null-space step {kind!r}; one of {NULL_SPACE_STEPS}")
    X0[:n_a] = -gain * obj.grad_posture
    rate, tip_norm = 0.0, 0.0
    deficit = margin_target - obj.margin if obj.lambdas.size >= 3 else 0.0
    if deficit > 0.0 and k_to > 0.0 and gain > 0.0:
        D_c = obj.D_z[int(np.argmin(obj.lambdas)), X_cols]
        d = project_null_space(A, A_pinv, D_c)
        dd = float(d @ d)
        if dd > _TINY:
            X_to = (k_to * gain * deficit / dd) * d
            peak = float(np.max(np.abs(X_to)))
            if peak > max_rate:
                X_to *= max_rate / peak
            X0 += X_to
            rate, tip_norm = float(D_c @ X_to), float(np.linalg.norm(X_to))
    return NullSpaceStep(X0, project_null_space(A, A_pinv, X0), rate, tip_norm)
