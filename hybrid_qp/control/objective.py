"""The performance index (17) and the null-space step it gives.

With fewer than three legs in contact there is no support polygon: the tip-over term (and
the QP's tip-over rows) are dropped and ``Lambda_to`` / ``margin`` are NaN.

``f(X) = k_to Lambda_to + dX_act' K_act dX_act``, ``dX_act = X_act - X_act_ref``, where
``X_act`` are the actuated joint **positions** (the reading note on eq. 17: the cost is on
positions; its gradient gives the rate direction) and ``X_act_ref`` their posture reference
(:func:`posture_reference`, the formulation's ``[objective] posture``): the mid-range values
from the description (``"mid_range"``, the paper's joint-limit term and the default), or
the robot's ``q0`` (``"q0"``: for a robot whose mid-range is a singular pose, e.g.
Centauro's knees, limits [-2.41, 2.40] rad, whose mid-range 0 is the straight leg).
``Lambda_to = 1 - prod(lambda_i)`` over the legs in contact
(:mod:`hybrid_qp.stability`). The free vector of eq. (13) is ``Gamma = (df/dX_act, 0)`` and,
since ``f`` is minimised, the null-space step is ``X0 = -k Gamma`` (the printed ``+c`` would
ascend ``f``; reading note on eq. 12).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_qp.control.base import ControlProblem
from hybrid_qp.engine import KinematicsEngine, make_engine
from hybrid_qp.robot.model import KinematicsModel

__all__ = ["POSTURES", "ObjectiveValue", "evaluate_objective", "actuated_joint_indices",
           "posture_reference", "z_to_velocity"]

POSTURES = ("mid_range", "q0")
"""The values of ``[objective] posture`` (module docstring)."""


def posture_reference(model: KinematicsModel, posture: str) -> np.ndarray:
    """``X_ref`` (n_joints,) [rad or m] of every joint for ``posture`` (one of
    :data:`POSTURES`): ``model.mid`` or ``model.q0``."""
    if posture == "mid_range":
        return model.mid
    if posture == "q0":
        return np.asarray(model.q0, dtype=float)
    raise ValueError(f"unknown posture {posture!r}; one of {POSTURES}")


def actuated_joint_indices(problem: ControlProblem) -> np.ndarray:
    """Indices into ``qj`` of the actuated quantities, in X_act order."""
    sys = problem.system
    return sys.joints_of(sys.part.act)


def z_to_velocity(problem: ControlProblem, n_joints: int) -> np.ndarray:
    """Linear map from ``z`` to the model velocity ``(v_B, qj_dot)`` (wheel spins excluded).

    Returns:
        V (6 + n_joints, n_z) with ``(v_B, qj_dot) = V z``.
    """
    sys = problem.system
    zs = sys.z_slices
    n_z = sys.M.shape[1]
    V = np.zeros((6 + n_joints, n_z))
    V[:6, zs.body] = sys.T_b
    V[6 + sys.joints, np.arange(n_z)[zs.joints]] = 1.0  # one entry per joint column
    return V


@dataclass(frozen=True)
class ObjectiveValue:
    """``f`` (17) at the measured state and its pieces.

    Attributes:
        f: Value of (17).
        Lambda_to: The tip-over measure ``1 - prod(lambda_i)``.
        lambdas: (m,) per-edge measures in support order.
        margin: ``min lambda_i``.
        grad_act: (n_a,) ``df/dX_act``.
        D_z: (m, n_z) ``d lambda / dt = D_z z`` (for the QP's tip-over rows).
        grad_posture: (n_a,) the ``K_act`` part of ``grad_act``, ``2 K_act dX_act``.
    """

    f: float
    Lambda_to: float
    lambdas: np.ndarray
    margin: float
    grad_act: np.ndarray
    D_z: np.ndarray
    grad_posture: np.ndarray


def evaluate_objective(model: KinematicsModel, problem: ControlProblem, k_to: float,
                       K_act: np.ndarray, engine: KinematicsEngine | None = None,
                       posture: str = "mid_range") -> ObjectiveValue:
    """Evaluate (17), its gradient w.r.t. X_act and the tip-over rate rows (the tip-over
    rates from ``engine``, :mod:`hybrid_qp.engine`; Pinocchio when None; the posture
    reference of ``posture``, :func:`posture_reference`)."""
    act_j = actuated_joint_indices(problem)
    q_act = problem.qj[act_j]
    dq = q_act - posture_reference(model, posture)[act_j]
    grad = 2.0 * (K_act @ dq)
    f = float(dq @ K_act @ dq)
    if len(problem.contact_legs) < 3:  # no support polygon: no tip-over term or rows
        n_z = problem.system.M.shape[1]
        return ObjectiveValue(f=f, Lambda_to=float("nan"), lambdas=np.zeros(0),
                              margin=float("nan"), grad_act=grad, D_z=np.zeros((0, n_z)),
                              grad_posture=grad)
    engine = engine if engine is not None else make_engine(model)
    rates = engine.stability_rates(problem.qj, problem.R_world_B, problem.contact_legs)
    V = z_to_velocity(problem, model.n_joints)
    D_z = rates.D @ V
    dLam = np.asarray(rates.dLambda)
    posture = grad
    grad = grad + k_to * dLam[6 + act_j]
    f += k_to * float(rates.Lambda_to)
    lam = np.asarray(rates.lambdas)
    return ObjectiveValue(f=f, Lambda_to=float(rates.Lambda_to), lambdas=lam,
                          margin=float(np.min(lam)) if lam.size else float("-inf"),
                          grad_act=grad, D_z=D_z, grad_posture=posture)
