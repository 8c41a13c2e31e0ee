"""The contact closure: a Gauss-Newton solve of the body pose (and passive joints) that puts
a chosen set of contacts on the terrain while the others follow their soft targets.

Unknowns: the body pose increment ``xi`` (6, LOCAL twist: ``T <- T exp6(xi)``), then the
passive joints compliant in the mode (the description's ``compliant``, ``Stance.passive``):
in walking those of the carrying feet (the soft contacts; 3 each for SILO4's spherical
wrist), in rolling those of every stance wheel (a rover's suspension swing). Passive joints
of swing and lifted feet, and those not compliant in the mode, are held. Rows (contacts in
stance order, see :mod:`hybrid_qp.sim.plant.contact` for the contact model):

* **hard** (to ``hard_tol``): the gap of each contact of the hard set is 0 (a disc contact,
  in rolling and for a walking leg with a wheel: its lowest disc point; a point foot: its
  leg-end origin);
* **soft** (least squares), per soft contact: two tangential rows (rolling: rolling and
  lateral advance of the carrier-fixed point at the previous contact, minus the commanded
  advance; walking: the tangential displacement ``B (x - x_old)`` of the frame-fixed point
  at the previous contact, i.e. of the carrier-fixed rim point of a locked wheel or of a
  point foot's origin from its foothold), then, in walking, three orientation rows
  ``w_rot * log3(R_F^T R)`` of the contact frame ([m/rad] x [rad]: the rim displacement of
  a rotated foot of size ``w_rot``); then, per compliant wheel in rolling, one **spring**
  row per compliant joint, ``w_spring (q - q0)`` ([m/rad] x [rad]): independent compliant
  legs leave the body height, roll and pitch free, and the spring rows pick, of the poses
  that keep the wheels on the ground and rolling without slip, the one nearest the neutral
  pose (a weak centring spring; it stands for the rocker differential of a real rover); in
  ``Plant.settle`` three rows holding the body ``(x, y, yaw)`` follow.

Without passive unknowns the contact frames are rigid in B during the solve, so an
iteration needs no kinematics call; the body-twist columns are analytic. A passive column of
a wheel row is the motion of the carrier-fixed point (the contact, or the material point of
the no-slip row) ``J_x = R (J_v - [x_C]x J_w)`` (LOCAL frame Jacobian ``(J_v, J_w)`` of the
carrier, ``x_C`` the point in carrier coordinates).

Solve
-----
Each step solves the KKT system of ``min |A dx + r|^2 + mu^2 |dx|^2  s.t.  C dx = -g``
(soft residuals ``r``, gaps ``g`` of the hard contacts; the Levenberg-Marquardt damping
``mu`` makes the step minimum-norm where the problem is redundant), so the hard constraints
converge quadratically to ``hard_tol`` while the soft ones are minimised. It stops when a
step is below ``step_tol``, or after a step below :data:`LIGHT_STEP` when a residual-only
evaluation confirms the hard constraints and matches the linear prediction of the soft
residuals to ``step_tol`` (the next step would be negligible). Passive joints stay in their
limits: a joint that a step would push out is clamped and frozen for the rest of the solve
(active set); the foot then slips. A solve that moves the body by more than
:data:`DIVERGED` in total has failed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv as _dgesv

from hybrid_qp.geometry import cross3
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.plant.contact import Contacts, Stance
from hybrid_qp.sim.plant.kinematics import PlantKinematics
from hybrid_qp.sim.plant.options import PlantOptions
from hybrid_qp.sim.terrain import Terrain, surface_normal

__all__ = ["DIVERGED", "LIGHT_STEP", "Closure", "ClosureSetup", "ClosureSolution",
           "Residuals"]

DIVERGED = 1.0  # [m or rad]: a closure that moves the body more than this in one step failed
LIGHT_STEP = 3e-5  # [m or rad]: after a smaller Gauss-Newton step, check without Jacobians


@dataclass
class ClosureSetup:
    """What one closure solve keeps fixed: soft rows, their targets, the unknowns.

    Soft rows: two tangential rows per soft contact (rank ``s`` among the soft contacts ->
    rows ``2s, 2s+1``), then, for feet, three orientation rows each (``2 ns + 3 s``), then
    the spring rows of the free wheels, then the three anchor rows (settle).
    Unknowns: the body increment (6), then the passive joints of the free contacts.
    """

    soft_idx: np.ndarray            # (ns,) positions of the soft contacts (none in settle)
    ms: int                         # number of soft rows
    M: np.ndarray                   # (ns, 3) as in Stance, restricted to the soft contacts
    P: np.ndarray                   # (ns, 3)   (unused arrays are zeros)
    Dirs: np.ndarray                # (ns, 2, 3)
    adv: np.ndarray                 # (ns, 2)
    RF: np.ndarray                  # (ns, 3, 3)
    free: tuple[bool, ...]          # per contact: its passive joints are unknowns
    blocks: list[FootGroup]         # the free feet, grouped by their number of unknowns
    wheel_blocks: list[tuple[int, int, np.ndarray, np.ndarray]]  # free wheel: (j, s or -1
    #                                  when not soft, cols, spring rows)
    n: int                          # number of unknowns
    free_idx: np.ndarray            # qj indices of the passive unknowns (column order)
    rigid: tuple[np.ndarray, np.ndarray] | None  # contact frames in B (no passive unknowns)
    anchor: tuple[float, float, float] | None    # body (x, y, yaw) target: last 3 soft rows
    disc: bool                      # every contact is a disc (Stance.rim all true)


@dataclass
class FootGroup:
    """Free feet with the same number ``m`` of passive unknowns (``g`` of them), laid out
    for one stacked evaluation of their Jacobian columns."""

    js: np.ndarray                  # (g,) positions of the feet among the contacts
    js_list: list[int]              # the same, as ints
    ss: np.ndarray                  # (g,) their ranks among the soft contacts
    iv: list[np.ndarray]            # per foot (m,) velocity indices of its unknowns
    cols: np.ndarray                # (g, m) their columns
    c_rows: np.ndarray              # (g, 1) their gap rows (= js)
    t_rows: np.ndarray              # (g, 2, 1) their tangential rows
    r_rows: np.ndarray              # (g, 3, 1) their orientation rows


def _foot_groups(feet: list[tuple[int, int, np.ndarray]], st: Stance, ns: int
                 ) -> list[FootGroup]:
    """Group the free feet ``(j, s, cols)`` by their number of unknowns (``ns`` soft
    contacts: the orientation rows start at ``2 ns``)."""
    by_m: dict[int, list[tuple[int, int, np.ndarray]]] = {}
    for f in feet:
        by_m.setdefault(f[2].size, []).append(f)
    out = []
    for group in by_m.values():
        js = [j for j, _s, _c in group]
        ss = np.array([s for _j, s, _c in group], dtype=int)
        out.append(FootGroup(js=np.array(js, dtype=int), js_list=js, ss=ss,
                             iv=[st.iv[j] for j in js],
                             cols=np.array([c for _j, _s, c in group]),
                             c_rows=np.array(js, dtype=int)[:, None],
                             t_rows=(2 * ss[:, None] + np.arange(2))[:, :, None],
                             r_rows=(2 * ns + 3 * ss[:, None] + np.arange(3))[:, :, None]))
    return out


@dataclass
class Residuals:
    """Residuals at one iterate (contacts in stance order; soft rows as in ClosureSetup)."""

    gap: np.ndarray                 # (k,) contact height above the terrain [m]
    point: np.ndarray               # (k, 3) contact points in W
    R: np.ndarray                   # (k, 3, 3) contact frame rotations (carrier for a
    #                                 disc contact, leg-end for a point foot)
    p: np.ndarray                   # (k, 3) their origins
    res: np.ndarray                 # (ms,) soft residuals
    normal: np.ndarray | None = None  # (k, 3) terrain normals at the contacts (always when
    #                                   every contact is a disc, else after a Jacobian pass)
    C: np.ndarray | None = None     # (k, n) d gap / d unknowns
    A: np.ndarray | None = None     # (ms, n) d res / d unknowns


@dataclass
class ClosureSolution:
    """One closure solve: the configuration reached and how (support fields filled by
    :func:`hybrid_qp.sim.plant.support.select_support`)."""

    T: pin.SE3
    qj: np.ndarray
    converged: bool
    finite: bool
    iterations: int
    hard_max: float
    ev: Residuals
    soft: tuple[bool, ...]
    carrying: tuple[int, ...] = ()
    penetration: float = 0.0
    margin: float = math.inf


def _abs_max(a: np.ndarray) -> float:
    """``max |a|`` of a non-empty array on floats: ``np.max(np.abs(a))`` where ``a`` is
    finite; NaN when ``a`` has a NaN (or both infinities), non-finite as numpy's then."""
    v = a.tolist()
    total = sum(v)
    return max(map(abs, v)) if total == total else math.nan


def _skew(v: np.ndarray) -> np.ndarray:
    """(3, 3) ``[v]x``: ``[v]x w = v x w``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class Closure:
    """Residuals, Jacobians and the Gauss-Newton solve of the contact closure.

    Args:
        model: The kinematics model (joint limits).
        terrain: The true terrain.
        kinematics: The plant's forward kinematics.
        contacts: The wheel and foot contact model.
        options: Tolerances.
    """

    def __init__(self, model: KinematicsModel, terrain: Terrain, kinematics: PlantKinematics,
                 contacts: Contacts, options: PlantOptions) -> None:
        self.model = model
        self.terrain = terrain
        self.kin = kinematics
        self.contacts = contacts
        self.options = options
        self._mu2I: dict[int, np.ndarray] = {}

    def _damping(self, n: int) -> np.ndarray:
        """(n, n) ``mu^2 I`` (made once per size; never written to)."""
        m = self._mu2I.get(n)
        if m is None:
            m = self._mu2I[n] = self.options.damping ** 2 * np.eye(n)
        return m

    def prepare(self, qj: np.ndarray, st: Stance, soft: tuple[bool, ...]) -> ClosureSetup:
        """Restrict the targets to the soft contacts and lay out the unknowns."""
        si = np.array([j for j, f in enumerate(soft) if f] if soft and st.target else [],
                      dtype=int)
        ns = si.size
        foot = st.kind == "foot"
        # feet: the passive joints of the carrying (soft) feet; wheels: of every stance wheel
        free = tuple(bool((soft[j] or not foot) and st.passive[j].size) for j in range(st.k))
        feet: list[tuple[int, int, np.ndarray]] = []  # free foot: (j, s, its columns)
        wheel_blocks: list[tuple[int, int, np.ndarray, np.ndarray]] = []
        n = 6
        ms = (5 if foot else 2) * ns if st.target else 0
        if foot:
            for s, j in enumerate(si):
                if free[j]:
                    m = st.passive[j].size
                    feet.append((int(j), s, np.arange(n, n + m)))
                    n += m
        else:
            rank = {j: s for s, j in enumerate(si.tolist())}
            for j in range(st.k):
                if free[j]:
                    m = st.passive[j].size
                    wheel_blocks.append((j, rank.get(j, -1), np.arange(n, n + m),
                                         np.arange(ms, ms + m)))
                    n += m
                    ms += m
        free_idx = np.concatenate([st.passive[b[0]] for b in feet + wheel_blocks]) \
            if feet or wheel_blocks else np.zeros(0, dtype=int)
        blocks = _foot_groups(feet, st, ns)
        rigid = None
        if not blocks and not wheel_blocks:
            self.kin.forward(pin.SE3.Identity(), qj)
            rigid = self.kin.frames(st.fids)

        def sub(a: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
            return np.zeros((ns,) + shape) if a is None else a[si]

        return ClosureSetup(soft_idx=si, ms=ms + (3 if st.anchor is not None else 0),
                            M=sub(st.M, (3,)), P=sub(st.P, (3,)), Dirs=sub(st.Dirs, (2, 3)),
                            adv=sub(st.adv, (2,)), RF=sub(st.RF, (3, 3)), free=free,
                            blocks=blocks, wheel_blocks=wheel_blocks, n=n, free_idx=free_idx,
                            rigid=rigid, anchor=st.anchor, disc=bool(st.rim.all()))

    def evaluate(self, T: pin.SE3, qj: np.ndarray, st: Stance, pr: ClosureSetup,
                 jac: bool) -> Residuals:
        """Gaps, soft residuals and (``jac``) their Jacobians at ``(T, qj)``.

        Without passive unknowns the contact frames are rigid in B during the solve
        (``pr.rigid``): no kinematics call per iteration. Body-twist columns are analytic:
        a world point ``x`` moving with the body has ``d(d.x)/dxi = [d_B, x_B x d_B]`` with
        ``d_B = R_B^T d`` and ``x_B = R_B^T (x - p_B)``.
        """
        M, D = self.kin.model, self.kin.data
        R_B, t_B = T.rotation, T.translation
        if pr.rigid is not None:
            Rs = np.matmul(R_B, pr.rigid[0])
            ps = pr.rigid[1] @ R_B.T + t_B
        else:
            q = self.kin.full_q(qj, T)
            if jac:
                pin.computeJointJacobians(M, D, q)
                pin.updateFramePlacements(M, D)
            else:
                pin.framesForwardKinematics(M, D, q)
            Rs, ps = self.kin.frames(st.fids)
        si = pr.soft_idx
        ns = si.size
        wheel = st.kind == "wheel"
        rim = st.rim
        disc = pr.disc
        if disc:
            point, n, h = self.contacts.disc_contacts(ps, Rs[:, :, 2], st.radii, st.legs)
        else:  # point feet, and the discs of walking legs with a wheel
            point = ps.copy()
            h = np.asarray(self.terrain.height(ps[:, 0], ps[:, 1]), dtype=float)
            if rim.any():
                point[rim], n_rim, h[rim] = self.contacts.disc_contacts(
                    ps[rim], Rs[rim, :, 2], st.radii[rim], st.legs[rim])
        gap = point[:, 2] - h
        # the frame-fixed points at the previous contacts (M = 0: a point foot's origin)
        Rsi = Rs[si]
        X = np.einsum("kij,kj->ki", Rsi, pr.M) + ps[si] if ns else ps[si]
        res = np.empty(pr.ms)
        Re_all = np.zeros((0, 3, 3))  # feet: R_F^T R per soft contact
        if ns:
            r2 = np.einsum("kij,kj->ki", pr.Dirs, X - pr.P)
            if wheel:
                r2 -= pr.adv
            res[:2 * ns] = r2.ravel()
            if not wheel:
                Re_all = np.matmul(pr.RF.transpose(0, 2, 1), Rsi)
                logs = np.array([pin.log3(Re) for Re in Re_all])
                res[2 * ns:5 * ns] = (self.options.w_rot * logs).ravel()
        w_sp = self.options.w_spring
        for j, _s, _cols, rows in pr.wheel_blocks:
            idx = st.passive[j]
            res[rows] = w_sp * (qj[idx] - self.model.q0[idx])
        if pr.anchor is not None:
            rpy = pin.rpy.matrixToRpy(R_B)
            dyaw = math.remainder(float(rpy[2]) - pr.anchor[2], 2.0 * math.pi)
            res[-3:] = (t_B[0] - pr.anchor[0], t_B[1] - pr.anchor[1], dyaw)
        normal = n if disc else None
        if not jac:
            return Residuals(gap, point, Rs, ps, res, normal)
        if disc:
            nh = n / n[:, 2:3]
        else:
            gx, gy = self.terrain.gradient(ps[:, 0], ps[:, 1])
            nh = np.empty((st.k, 3))
            nh[:, 0] = -np.asarray(gx, dtype=float)
            nh[:, 1] = -np.asarray(gy, dtype=float)
            nh[:, 2] = 1.0
            normal = surface_normal(gx, gy)
            if rim.any():
                normal[rim] = n_rim
                nh[rim] = n_rim / n_rim[:, 2:3]
        # body columns of the k gap rows and the 2 ns tangential rows, in one batch
        k = st.k
        if ns:
            dirs = np.concatenate([nh, pr.Dirs.reshape(-1, 3)]) @ R_B
            at = np.empty((k + 2 * ns, 3))  # the contact points, then each X twice
            at[:k] = point
            at[k::2] = X
            at[k + 1::2] = X
            pts = (at - t_B) @ R_B
        else:
            dirs = nh @ R_B
            pts = (point - t_B) @ R_B
        turn = cross3(pts, dirs)
        C = np.zeros((k, pr.n))
        A = np.zeros((pr.ms, pr.n))
        C[:, :3] = dirs[:k]
        C[:, 3:6] = turn[:k]
        if ns:
            A[:2 * ns, :3] = dirs[k:]
            A[:2 * ns, 3:6] = turn[k:]
        Jl_all = np.zeros((0, 3, 3))  # feet: d(w e)/d(omega_W) per soft contact
        if len(Re_all):
            J3 = np.array([pin.Jlog3(Re) for Re in Re_all])
            Jl_all = self.options.w_rot * np.matmul(J3, Rsi.transpose(0, 2, 1))
            A[2 * ns:5 * ns, 3:6] = np.matmul(Jl_all, R_B).reshape(3 * ns, 3)
        if pr.anchor is not None:
            A[-3:-1, :3] = R_B[:2]
            A[-1, 3:6] = pin.rpy.computeRpyJacobianInverse(rpy, pin.LOCAL)[2]
        for g in pr.blocks:
            # the frame-fixed point x moves by Jp + w x (x - o) (a point foot: x = o); the
            # feet of a group at once (a stacked matmul rounds as each foot's own)
            js, ss = g.js, g.ss
            J6 = np.array([pin.getFrameJacobian(M, D, st.fids[j], pin.LOCAL)[:, iv]
                           for j, iv in zip(g.js_list, g.iv)])
            Rj = Rs[js]
            Jp = np.matmul(Rj, J6[:, :3])
            Jw = np.matmul(Rj, J6[:, 3:])
            nj = nh[js]
            C[g.c_rows, g.cols] = (np.matmul(nj[:, None], Jp) + np.matmul(
                cross3(point[js] - ps[js], nj)[:, None], Jw))[:, 0]
            Dj = pr.Dirs[ss]
            A[g.t_rows, g.cols[:, None]] = np.matmul(Dj, Jp) + np.matmul(
                cross3((X[ss] - ps[js])[:, None], Dj), Jw)
            A[g.r_rows, g.cols[:, None]] = np.matmul(Jl_all[ss], Jw)
        for j, s, cols, rows in pr.wheel_blocks:
            J6 = pin.getFrameJacobian(M, D, st.fids[j], pin.LOCAL)[:, st.iv[j]]
            Jv, Jw = Rs[j] @ J6[:3], Rs[j] @ J6[3:]
            C[j, cols] = nh[j] @ (Jv - _skew(point[j] - ps[j]) @ Jw)
            if s >= 0:
                A[2 * s:2 * s + 2, cols] = pr.Dirs[s] @ (Jv - _skew(X[s] - ps[j]) @ Jw)
            A[rows, cols] = w_sp * np.eye(cols.size)
        return Residuals(gap, point, Rs, ps, res, normal, C, A)

    def geometry(self, T: pin.SE3, qj: np.ndarray, st: Stance) -> Residuals:
        """Contact points, gaps and frames at a configuration (no residuals)."""
        return self.evaluate(T, qj, st, self.prepare(qj, st, (False,) * st.k), jac=False)

    def solve(self, T0: pin.SE3, qj0: np.ndarray, st: Stance, hard: tuple[int, ...],
              soft: tuple[bool, ...]) -> ClosureSolution:
        """Solve the closure: contact ``j`` hard for ``j in hard``, soft where ``soft[j]``.

        Starts at ``(T0, qj0)``, the passive unknowns moved by ``st.dq_guess`` (module
        docstring, *Solve*).
        """
        o = self.options
        T = pin.SE3(T0)
        qj = qj0.copy()
        pr = self.prepare(qj, st, soft)
        n = pr.n
        fi = pr.free_idx
        lo, hi = self.model.lower[fi], self.model.upper[fi]
        if fi.size:
            if st.dq_guess is not None:
                qj[fi] += st.dq_guess[fi]
            qj[fi] = np.minimum(np.maximum(qj[fi], lo), hi)  # np.clip's values, faster
        frozen = np.zeros(n, dtype=bool)
        hr = np.array(hard, dtype=int)
        nc = hr.size
        K = np.zeros((n + nc, n + nc))
        rhs = np.zeros(n + nc)
        mu2I = self._damping(n)
        any_frozen = False
        last_step = math.inf
        moved = 0.0
        it = 0
        while True:
            ev = self.evaluate(T, qj, st, pr, jac=True)
            g = ev.gap[hr]
            hard_max = _abs_max(g) if nc else 0.0
            if not (math.isfinite(hard_max) and math.isfinite(float(ev.res @ ev.res))
                    and np.isfinite(ev.point).all()):
                return ClosureSolution(T, qj, False, False, it, math.inf, ev, soft)
            if hard_max <= o.hard_tol and last_step <= o.step_tol:
                return ClosureSolution(T, qj, True, True, it, hard_max, ev, soft)
            if it >= o.max_iter:
                return ClosureSolution(T, qj, False, True, it, hard_max, ev, soft)
            A = cast(np.ndarray, ev.A)  # a Jacobian evaluation
            C = cast(np.ndarray, ev.C)[hr]
            if any_frozen:
                A[:, frozen] = 0.0
                C[:, frozen] = 0.0
            K[:n, :n] = A.T @ A + mu2I
            if any_frozen:
                fz = np.flatnonzero(frozen)
                K[fz, fz] = 1.0
            K[:n, n:] = C.T
            K[n:, :n] = C
            rhs[:n] = A.T @ ev.res
            rhs[n:] = g
            _lu, _piv, x, info = _dgesv(K, rhs)
            if info != 0:  # singular KKT matrix (degenerate support): least squares
                x = np.linalg.lstsq(K, rhs, rcond=None)[0]
            dx = -x[:n]
            step = _abs_max(dx)
            if not math.isfinite(step):
                return ClosureSolution(T, qj, False, False, it, math.inf, ev, soft)
            if step <= o.step_tol and hard_max <= o.hard_tol:
                return ClosureSolution(T, qj, True, True, it + 1, hard_max, ev, soft)
            if step > o.max_step:
                dx *= o.max_step / step
                step = o.max_step
            T = T * pin.exp6(dx[:6])
            clamped = False
            if fi.size:
                qn = qj[fi] + dx[6:]
                ql = np.minimum(np.maximum(qn, lo), hi)
                qj[fi] = ql
                hit = ql != qn
                clamped = bool(hit.any())
                frozen[6:] |= hit
                any_frozen = any_frozen or clamped
            moved += step
            last_step = step
            it += 1
            if moved > DIVERGED:
                ev = self.evaluate(T, qj, st, pr, jac=False)
                return ClosureSolution(T, qj, False, False, it, math.inf, ev, soft)
            if step <= LIGHT_STEP and not clamped:
                # small step: if the residuals are what the linear model predicted, the step
                # reached the optimum (GN's next step would be below step_tol)
                pred = ev.res + A @ dx
                ev_l = self.evaluate(T, qj, st, pr, jac=False)
                hm = _abs_max(ev_l.gap[hr]) if nc else 0.0
                if hm <= o.hard_tol and (not pred.size
                                         or _abs_max(ev_l.res - pred) <= o.step_tol):
                    if ev_l.normal is None:  # feet: normals of the last full evaluation
                        ev_l.normal = ev.normal
                    return ClosureSolution(T, qj, True, True, it, hm, ev_l, soft)
