"""The paper's kinematic equations (5), (6), (8), (9) from the one :class:`KinematicsModel`.

Derivation (resolves the reading notes on eq. 5). With the free-flyer model, the LOCAL
Jacobian of leg-end frame ``E_i`` splits as ``J = [J_b | J_q]``:

    u_ei' = J_b u_b' + J_q q_i'          (twist of E_i w.r.t. the world, in E_i)

where ``u_b'`` is the body twist in B (ICC body motion) and ``J_b = Ad(T_B_Ei)^-1`` is an
adjoint, always invertible. Solving for the body motion gives the fundamental equation

    u_b' = F_i u_ei' + G_i q_i',   F_i = J_b^-1 = Ad(T_B_Ei),   G_i = -F_i J_q      (5)

and, inverting, the limb-end form

    u_ei' = H_i u_b' + J_i q_i',   H_i = F_i^-1 = J_b,           J_i = J_q = -H_i G_i  (8)

so that ``F_i H_i = I_6`` and ``J_i = -H_i G_i``. Stacking the legs gives (6):
``I u_b' = F u_e' + G q'`` with ``I = (I_6 ... I_6)^t`` (6l x 6), ``F = blockdiag(F_i)``
(6l x 6l) and ``G`` (6l x n_q) holding ``G_i`` in the columns of leg i's joints. The arm-end
form (9) is (8) applied to an arm: ``u_ak' = H_k u_b' + J_k q_k'``; ``H_k = I_6`` only when
the arm-end frame coincides with B, as the paper notes.

Arm rows of the partitioned system (10). An arm-end twist is a quantity expressed
**world-aligned at the arm end** (Pinocchio ``LOCAL_WORLD_ALIGNED``: the velocity of the
arm-end origin and the angular velocity, both in world axes), the natural coordinates for
"hold a pose in the world": ``u_ak^W = Ad_R u_ak'`` with ``Ad_R = blockdiag(R_W_Ak, R_W_Ak)``.
Eq. (9) in those coordinates is ``u_ak^W = H_k^W u_b' + J_k^W q_k'`` with ``H_k^W = Ad_R H_k``,
``J_k^W = Ad_R J_k`` (:func:`arm_rows`).

Here ``q_i`` are the **chain** joints of limb i (every joint but the wheel spin, which does
not move the leg-end frame; its effect is the rolling component ``u_ei'[0] = r theta_i'``).
``q`` stacks the legs' chain joints in leg order; :class:`Composite` says which entries of
the model's joint vector they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_qp.robot.model import KinematicsModel, LimbIndex

__all__ = [
    "Composite",
    "LegEquation",
    "adjoint",
    "leg_equation",
    "composite",
    "limb_end_form",
    "arm_end_form",
    "ArmRows",
    "arm_rows",
]


def adjoint(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Adjoint ``Ad(T)`` (6x6) of ``T = (R, p)`` acting on twists ordered ``(v, w)``."""
    px = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[:3, 3:] = px @ R
    A[3:, 3:] = R
    return A


@dataclass(frozen=True)
class LegEquation:
    """Eq. (5) for one leg: ``u_b' = F u_e' + G q_i'``.

    Attributes:
        F: (6, 6) maps the leg-end twist (in E_i) to the body twist (in B).
        G: (6, n_i) maps the leg's chain joint rates to the body twist.
        H: (6, 6) ``F^-1`` of eq. (8).
        J: (6, n_i) ``-H G`` of eq. (8).
        joints: Indices of the chain joints in the model's joint vector.
    """

    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    J: np.ndarray
    joints: tuple[int, ...]


def _limb(model: KinematicsModel, limb: int | str | LimbIndex) -> LimbIndex:
    if isinstance(limb, LimbIndex):
        return limb
    return model.limbs[limb] if isinstance(limb, int) else model.limb_index(limb)


def leg_equation(model: KinematicsModel, limb: int | str | LimbIndex,
                 qj: np.ndarray) -> LegEquation:
    """``F_i``, ``G_i`` (eq. 5) and ``H_i``, ``J_i`` (eq. 8) of one limb at ``qj``."""
    li = _limb(model, limb)
    k = model.limbs.index(li)
    Jfull = model.end_jacobian(k, qj)
    Jb = Jfull[:, :6]
    Jq = Jfull[:, 6 + np.asarray(li.chain)]
    T = model.T_B_E(k, qj)
    F = adjoint(T.rotation, T.translation)  # = Jb^-1 exactly
    G = -F @ Jq
    return LegEquation(F=F, G=G, H=Jb.copy(), J=Jq.copy(), joints=li.chain)


@dataclass(frozen=True)
class Composite:
    """Eq. (6) for all legs: ``I u_b' = F u_e' + G q'``.

    Attributes:
        I: (6l, 6) stacked identities.
        F: (6l, 6l) ``blockdiag(F_i)``.
        G: (6l, n_q) ``blockdiag(G_i)`` over the legs' chain joints.
        H: (6l, 6l) ``blockdiag(H_i)`` of eq. (8).
        J: (6l, n_q) ``blockdiag(J_i)`` of eq. (8).
        joints: (n_q,) indices into the model's joint vector of the columns of G.
        legs: The leg names, in block order.
    """

    I: np.ndarray  # noqa: E741
    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    J: np.ndarray
    joints: np.ndarray
    legs: tuple[str, ...]


def composite(model: KinematicsModel, qj: np.ndarray,
              legs: list[LimbIndex] | None = None) -> Composite:
    """Stack eq. (5) over ``legs`` (default: all legs) into eq. (6)."""
    legs = model.legs if legs is None else legs
    eqs = [leg_equation(model, li, qj) for li in legs]
    ell = len(eqs)
    nq = sum(len(e.joints) for e in eqs)
    F = np.zeros((6 * ell, 6 * ell))
    H = np.zeros((6 * ell, 6 * ell))
    G = np.zeros((6 * ell, nq))
    J = np.zeros((6 * ell, nq))
    c = 0
    for k, e in enumerate(eqs):
        n = len(e.joints)
        F[6 * k:6 * k + 6, 6 * k:6 * k + 6] = e.F
        H[6 * k:6 * k + 6, 6 * k:6 * k + 6] = e.H
        G[6 * k:6 * k + 6, c:c + n] = e.G
        J[6 * k:6 * k + 6, c:c + n] = e.J
        c += n
    I6 = np.tile(np.eye(6), (ell, 1))
    joints = np.concatenate([np.asarray(e.joints, dtype=int) for e in eqs]) if eqs \
        else np.zeros(0, dtype=int)
    return Composite(I=I6, F=F, G=G, H=H, J=J, joints=joints,
                     legs=tuple(li.limb.name for li in legs))


def limb_end_form(model: KinematicsModel, qj: np.ndarray,
                  legs: list[LimbIndex] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (8): ``u_e' = H I u_b' + J q'``; returns ``(H, J)``."""
    c = composite(model, qj, legs)
    return c.H, c.J


def arm_end_form(model: KinematicsModel, arm: int | str | LimbIndex,
                 qj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (9) for one arm: ``u_ak' = H_k u_b' + J_k q_k'``; returns ``(H_k, J_k)``."""
    e = leg_equation(model, arm, qj)
    return e.H, e.J


@dataclass(frozen=True)
class ArmRows:
    """Eq. (9) of every arm, world-aligned at the arm end: ``u_a^W = H u_b' + J q_a'``.

    Attributes:
        H: (6m, 6) ``H_k^W = Ad_R H_k`` stacked over the arms (body twist in B -> arm-end
            twist in world axes).
        J: (6m, n_qa) ``blockdiag(J_k^W)`` over the arms' chain joints.
        joints: (n_qa,) indices into the model's joint vector of the columns of J.
        arms: The arm names, in block order.
    """

    H: np.ndarray
    J: np.ndarray
    joints: np.ndarray
    arms: tuple[str, ...]


def arm_rows(model: KinematicsModel, qj: np.ndarray, R_world_B: np.ndarray) -> ArmRows:
    """Eq. (9) of every arm of ``model`` at ``qj`` and body attitude ``R_world_B`` (3, 3),
    arm-end twists world-aligned at the arm end (module docstring)."""
    arms = model.arms
    nq = sum(len(li.chain) for li in arms)
    H = np.zeros((6 * len(arms), 6))
    J = np.zeros((6 * len(arms), nq))
    c = 0
    for k, li in enumerate(arms):
        H_k, J_k = arm_end_form(model, li, qj)
        R = np.asarray(R_world_B, dtype=float) @ model.T_B_E(model.limbs.index(li), qj).rotation
        Ad = np.zeros((6, 6))
        Ad[:3, :3] = R
        Ad[3:, 3:] = R
        n = len(li.chain)
        H[6 * k:6 * k + 6] = Ad @ H_k
        J[6 * k:6 * k + 6, c:c + n] = Ad @ J_k
        c += n
    joints = np.array([j for li in arms for j in li.chain], dtype=int)
    return ArmRows(H=H, J=J, joints=joints, arms=tuple(li.limb.name for li in arms))
