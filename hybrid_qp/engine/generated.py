"""The ``generated`` engine: (10) and the tip-over rates as compiled CasADi functions.

Built from the robot description alone (:mod:`hybrid_qp.robot.symbolic`, not Pinocchio),
so that the two engines check each other:

* ``kinematics(qj, R) -> (M, T_b, P, com, up)``: the matrix ``M`` of
  :class:`hybrid_qp.partition.PartitionedSystem` (6l + 6m, n_z; the arms' rows of eq. (9)
  world-aligned at the arm end, as :func:`hybrid_qp.kinematics.arm_rows`), the body rate transform
  ``T_b`` (6, 6), the leg-end origins ``P`` (l, 3) and the CoM (3,) in B, and
  ``up_B = R^T e_z`` (3,). ``qj`` is the model's joint vector (n_joints,), ``R`` the
  body attitude (3, 3). Roll and pitch for ``T_b`` are read from ``R`` as Pinocchio's
  ``matrixToRpy`` does away from ``|pitch| = pi/2`` (``roll = atan2(R21, R22)``,
  ``pitch = atan2(-R20, hypot(R21, R22))``).
* ``tip_over(qj, up) -> (lambda, D, dLambda)``, one per set of carrying legs **and** their
  counter-clockwise order (the order is piecewise constant; it is computed from ``P`` and
  ``up`` with :func:`hybrid_qp.stability.support_order`'s arithmetic, exactly as the
  Pinocchio path does, and picks the function): the edge measures of eqs. (14)-(16) (as
  ``stability._edge_terms``), ``D`` (m, 6 + n_joints) with ``d lambda / dt = D (v_B,
  qj_dot)`` and ``dLambda`` the same row of ``Lambda_to``, by symbolic differentiation
  (joint columns ``d lambda / d qj``; angular columns ``(d lambda / d up) x up``, since
  ``d up_B / dt = up_B x w_B``; linear columns zero).

Functions are compiled on first use (:mod:`hybrid_qp.engine.compiled`), tip-over functions
lazily per support. Degenerate supports (a contact at the CoM, the CoM on an edge's line)
are handed to the Pinocchio path, which raises the documented :class:`StabilityError`.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from hybrid_qp.engine.compiled import Buffered, compile_function
from hybrid_qp.partition import PartitionedSystem, PhasePartition
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.robot.symbolic import c_identifier, symbolic_com, symbolic_limb
from hybrid_qp.stability import (
    StabilityRates,
    TipOver,
    check_contact_legs,
    checked_support_order,
    stability_rates,
)

__all__ = ["GeneratedEngine"]


def _euler_rate_matrix(R: ca.SX) -> ca.SX:
    """``E_B(roll, pitch)`` of :func:`hybrid_qp.partition.euler_rate_matrix` from ``R``."""
    roll = ca.atan2(R[2, 1], R[2, 2])
    pitch = ca.atan2(-R[2, 0], ca.sqrt(R[2, 1] ** 2 + R[2, 2] ** 2))
    sr, cr, sp, cp = ca.sin(roll), ca.cos(roll), ca.sin(pitch), ca.cos(pitch)
    return ca.vertcat(ca.horzcat(1.0, 0.0, -sp), ca.horzcat(0.0, cr, sr * cp),
                      ca.horzcat(0.0, -sr, cr * cp))


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0])


class GeneratedEngine:
    """Compiled kinematics of one robot (module docstring); same interface as
    :class:`hybrid_qp.engine.PinocchioEngine`.

    Args:
        model: The kinematics model (for its layout: legs, chains, the description).
    """

    name = "generated"

    def __init__(self, model: KinematicsModel) -> None:
        self.model = model
        d = model.description
        self._tag = c_identifier(d.name)
        qj, com, _ = symbolic_com(d)
        n = model.n_joints
        R = ca.SX.sym("R", 3, 3)
        limbs = {lb.name: symbolic_limb(lb) for lb in d.limbs}
        legs = model.legs
        ell = len(legs)
        chains = [list(li.chain) for li in legs]
        n_q = sum(len(c) for c in chains)
        T_b = ca.SX.zeros(6, 6)
        T_b[:3, :3] = R.T
        T_b[3:, 3:] = _euler_rate_matrix(R)
        arms = model.arms
        arm_chains = [list(li.chain) for li in arms]
        n_qa = sum(len(c) for c in arm_chains)
        n_e = 6 * (ell + len(arms))
        M = ca.SX.zeros(n_e, 6 + n_e + n_q + n_qa)
        P = ca.SX.zeros(ell, 3)
        col = 6 + n_e
        for k, (li, chain) in enumerate(zip(legs, chains)):
            T, F, G, _, _ = limbs[li.limb.name].all(qj[chain] if chain else ca.SX(0, 1))
            rows = slice(6 * k, 6 * k + 6)
            M[rows, :6] = T_b
            M[rows, 6 + 6 * k:12 + 6 * k] = -F
            M[rows, col:col + len(chain)] = -G
            col += len(chain)
            P[k, :] = T[:3, 3].T
        for a, (li, chain) in enumerate(zip(arms, arm_chains)):
            # eq. (9) world-aligned at the arm end (hybrid_qp.kinematics.arm_rows)
            T, _, _, H, J = limbs[li.limb.name].all(qj[chain] if chain else ca.SX(0, 1))
            R_WA = R @ T[:3, :3]
            Ad = ca.SX.zeros(6, 6)
            Ad[:3, :3] = R_WA
            Ad[3:, 3:] = R_WA
            k = ell + a
            rows = slice(6 * k, 6 * k + 6)
            M[rows, :6] = Ad @ H @ T_b
            M[rows, 6 + 6 * k:12 + 6 * k] = -ca.SX.eye(6)
            M[rows, col:col + len(chain)] = Ad @ J
            col += len(chain)
        up = R[2, :].T
        self._qj, self._P, self._com, self._up_sym = qj, P, com, ca.SX.sym("up", 3)
        fn = ca.Function(f"hq_kinematics_{self._tag}", [qj, R],
                         [ca.densify(x) for x in (M, T_b, P, com, up)])
        self.kinematics_sx = fn
        self._kin = Buffered(compile_function(fn, f"kinematics of {d.name}"))
        all_chains = chains + arm_chains
        self.joints = np.concatenate([np.asarray(c, dtype=int) for c in all_chains]) \
            if all_chains else np.zeros(0, dtype=int)
        self.legs = tuple(li.limb.name for li in legs)
        self.arms = tuple(li.limb.name for li in arms)
        self._n = n
        self._tip: dict[tuple[tuple[int, ...], tuple[int, ...]], Buffered] = {}
        self._tip_sx: dict[tuple[tuple[int, ...], tuple[int, ...]], ca.Function] = {}
        self._key: tuple[bytes, bytes] | None = None
        self._vals: list[np.ndarray] = []

    # ------------------------------------------------------------------ kinematics
    def _evaluate(self, qj: np.ndarray, R: np.ndarray) -> list[np.ndarray]:
        """``(M, T_b, P, com, up)`` at ``(qj, R)``, evaluated once per state."""
        qj = np.asarray(qj, dtype=float)
        R = np.asarray(R, dtype=float)
        key = (qj.tobytes(), R.tobytes())
        if key != self._key:
            self._vals = [v.copy() for v in self._kin(qj, R)]
            self._key = key
        return self._vals

    def matrix(self, qj: np.ndarray, R_world_B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(M (6l, n_z), T_b (6, 6))`` at ``(qj, R_world_B)`` (copies)."""
        M, T_b = self._evaluate(qj, R_world_B)[:2]
        return M.copy(), T_b.copy()

    def system(self, part: PhasePartition, qj: np.ndarray,
               R_world_B: np.ndarray) -> PartitionedSystem:
        """Eq. (10) at ``(qj, R_world_B)`` (as :meth:`PartitionedSystem.build`), evaluated
        when first read (a compiled control step computes its own kinematics and reads it
        only on the fallback path)."""
        qj = np.array(qj, dtype=float)  # copies: the caller may reuse its arrays
        R = np.array(R_world_B, dtype=float)

        def evaluate() -> tuple[np.ndarray, np.ndarray]:
            M, T_b = self._evaluate(qj, R)[:2]
            return M, T_b

        return PartitionedSystem.deferred(part, evaluate, self.joints, self.legs, arms=self.arms)

    def support_points(self, qj: np.ndarray, R_world_B: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(P (l, 3) leg-end origins, com (3,), up (3,))`` in B."""
        _, _, P, c, up = self._evaluate(qj, R_world_B)
        return P, c[:, 0], up[:, 0]

    # ------------------------------------------------------------------ tip-over
    def tip_sx(self, legs: tuple[int, ...], order: tuple[int, ...]) -> ca.Function:
        """The SX function ``(qj, up) -> (lambda (m,), D (m, 6 + n), dLambda (1, 6 + n))``
        of the carrying ``legs`` (model leg indices) in counter-clockwise ``order`` (indices
        into ``legs``), uncompiled (the generated control step inlines it)."""
        key = (legs, order)
        sx = self._tip_sx.get(key)
        if sx is None:
            u_raw = self._up_sym
            u = u_raw / ca.norm_2(u_raw)
            c = self._com
            Q = [self._P[legs[i], :].T for i in order]
            v = [(q - c) / ca.norm_2(q - c) for q in Q]
            m = len(Q)
            lam = []
            for i in range(m):
                s = _cross(v[i], v[(i + 1) % m])
                lam.append(ca.dot(u, s / ca.norm_2(s)))
            lam_v = ca.vertcat(*lam)
            Lam = 1.0 - _prod(lam)  # Lambda_to
            n = self._n
            D = ca.SX.zeros(m, 6 + n)
            J_up = ca.jacobian(lam_v, u_raw)
            for i in range(m):
                D[i, 3:6] = _cross(J_up[i, :].T, u_raw).T
            D[:, 6:] = ca.jacobian(lam_v, self._qj)
            dL = ca.SX.zeros(1, 6 + n)
            dL[0, 3:6] = _cross(ca.jacobian(Lam, u_raw).T, u_raw).T
            dL[0, 6:] = ca.jacobian(Lam, self._qj)
            name = (f"hq_tip_over_{self._tag}_" + "".join(map(str, legs)) + "_"
                    + "".join(map(str, order)))
            sx = ca.Function(name, [self._qj, u_raw], [ca.densify(lam_v), ca.densify(D),
                                                      ca.densify(dL)])
            self._tip_sx[key] = sx
        return sx

    def _tip_function(self, legs: tuple[int, ...], order: tuple[int, ...]) -> Buffered:
        key = (legs, order)
        fn = self._tip.get(key)
        if fn is None:
            sx = self.tip_sx(legs, order)
            fn = Buffered(compile_function(sx, f"tip-over rates of {self.model.description.name}"
                                               f" on legs {list(legs)}"))
            self._tip[key] = fn
        return fn

    def support_order(self, qj: np.ndarray, R_world_B: np.ndarray, legs: Sequence[int]
                      ) -> np.ndarray | None:
        """Counter-clockwise order (:func:`hybrid_qp.stability.support_order`'s arithmetic)
        of the leg-end origins of ``legs`` (checked model leg indices, three or more) about
        the world vertical; None when the points or ``up`` are not finite or ``up`` is 0
        (the Pinocchio path then raises the documented error)."""
        P, _, up = self.support_points(qj, R_world_B)
        P_c = P[list(legs)]
        n_up = float(np.linalg.norm(up))
        if not (np.all(np.isfinite(P_c)) and np.isfinite(n_up) and n_up > 1e-12):
            return None
        return checked_support_order(P_c, up / n_up)

    def stability_rates(self, qj: np.ndarray, R_world_B: np.ndarray,
                        contact_legs: Sequence[int]) -> StabilityRates:
        """As :func:`hybrid_qp.stability.stability_rates` (same validation and errors)."""
        legs = tuple(check_contact_legs(self.model, contact_legs))
        order = self.support_order(qj, R_world_B, legs)
        if order is None:
            return stability_rates(self.model, qj, R_world_B, contact_legs)  # raises
        up = self.support_points(qj, R_world_B)[2]
        lam, D, dL = self._tip_function(legs, tuple(int(i) for i in order))(qj, up)
        lam = lam[:, 0].copy()
        if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(D))):
            return stability_rates(self.model, qj, R_world_B, contact_legs)  # raises
        edges = np.stack([order, np.concatenate((order[1:], order[:1]))], axis=1)
        tip = TipOver(lambdas=lam, order=order, Lambda_to=float(1.0 - np.prod(lam)),
                      margin=float(np.min(lam)), edge_legs=edges)
        leg_arr = np.array(legs, dtype=int)
        return StabilityRates(tip=tip, legs=leg_arr, edge_legs=leg_arr[edges], D=D.copy(),
                              dLambda=dL[0].copy())


def _prod(xs: list[ca.SX]) -> ca.SX:
    out = ca.SX(1.0)
    for x in xs:
        out = out * x
    return out
