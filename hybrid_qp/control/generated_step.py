"""The generated control step: a whole step's numbers from one compiled function.

With ``engine = "generated"`` (:mod:`hybrid_qp.engine`) a formulation evaluates each step
through one CasADi function per **mode/phase, carrying legs, their counter-clockwise order
and row layout**, built from the robot's symbolic twin on first use and compiled to C
(:mod:`hybrid_qp.engine.compiled`: cache, one stderr line per build, the SX virtual machine
without a compiler). Its inputs are the step's measured state and command:

    qj (n_joints,) [rad or m], R_world_B (3, 3), Y_cmd = Y' + kappa E (n_d + n_k,), dt (1,) [s]
    (pinv only) X_unk of the previous step (n_u,)

and it inlines, symbolically, everything the Python path computes with numpy at that state:
eq. (10) (``M``, ``A``, ``B``, ``T_b``), the performance index (17) with the tip-over
measure (14)-(16) and its rates, the free vector ``X0`` of (12)-(13) (both
:data:`~hybrid_qp.control.null_space.NULL_SPACE_STEPS`) and its null-space projection, then

* ``qp``: the QP data ``(H, c, C, h, lb, ub)`` through the **same** stacked structure the
  Python path fills (:class:`~hybrid_qp.control.qp.CasadiQPStructure`), the rows'
  parameters given by the rows' symbolic parameter paths
  (:meth:`~hybrid_qp.control.rows.ConstraintRow.parameters`), and ``b = B Y_cmd``;
* ``pinv``: ``X* = A# B Y_cmd + (I - A# A) X0`` (12) and ``X_act = A1# (B Y_cmd - A2
  X_unk(t-1))`` (19)-(20).

Pseudo-inverses. ``A`` (n_eq, n_X) enters through the normal equations of its short side:
``A# v = A' S^-1 v``, ``S = A A'`` when ``n_eq <= n_X``, else ``A# v = S^-1 A' v``, ``S = A' A``
(likewise ``A1``), with ``S^-1`` applied by CasADi's ``L D L'`` factorisation
(``casadi.ldl``). That is the Moore-Penrose inverse exactly when ``A`` has full rank on its
short side. The
factorisation's pivots lie between the extreme eigenvalues of ``S``; the step reports the
smallest pivot ratio ``min d / max d`` and hands the step to the reference (SVD) path of
the formulation when it is below :data:`RANK_TOL` (``cond(A) >~ 1e4``): a rank-deficient or
nearly rank-deficient ``A`` or ``A1`` is solved, and its ill-conditioning reported, exactly
as with ``engine = "pinocchio"``. (Unpivoted pivots bound ``cond(S)`` from below only;
adversarial matrices of the Kahan type can hide a small singular value behind moderate
pivots. Kinematic matrices of this project sit at ``cond(A)`` 10-20.)

Support order. The tip-over measure depends on the counter-clockwise order of the carrying
contacts (piecewise constant in the state). The function of one order also evaluates
whether that order still holds (the contacts' angles about their centroid, as
:func:`hybrid_qp.stability.support_order` sorts them, ascend cyclically from the first with
exactly one wrap); when it does not, the order is computed anew and that order's function
is used. A step whose outputs are not finite (a degenerate support) is handed to the
reference path, which raises or reports as documented there.

Rows without a symbolic parameter path keep the formulation on its Python path (the
generated engine still evaluates (10) and the tip-over rates); :func:`rows_generate` says
which.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from hybrid_qp.control.base import ControlProblem
from hybrid_qp.control.formulation import FormulationConfig
from hybrid_qp.control.null_space import NULL_SPACE_STEPS
from hybrid_qp.control.objective import actuated_joint_indices, posture_reference
from hybrid_qp.control.rows import ConstraintRow, RowContext, RowStep, RowSymbols
from hybrid_qp.engine.compiled import Buffered, cache_dir, compile_function, compiler
from hybrid_qp.engine.generated import GeneratedEngine
from hybrid_qp.exceptions import HybridQPError
from hybrid_qp.partition import PhasePartition
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.robot.symbolic import c_identifier
from hybrid_qp.stability import check_contact_legs

__all__ = ["RANK_TOL", "STAT_NAMES", "CommandMap", "GeneratedStep", "PseudoInverse",
           "StepSymbolics", "rows_generate", "qp_parameters", "build_symbolics"]

RANK_TOL = 1e-8
"""Smallest accepted pivot ratio ``min d / max d`` of the normal matrices (module docstring)."""

STAT_NAMES = ("f", "Lambda_to", "margin", "null_space_norm", "tip_rate", "tip_norm",
              "order_ok", "pivot_ratio")
"""The entries of every generated step's ``stats`` output, in order."""

_TINY = 1e-12  # as hybrid_qp.control.null_space

#: Per process: the step functions already built (loaded or compiled) and the formulation's
#: metadata of each, keyed by what their expression depends on (GeneratedStep): a second
#: controller of the same robot and formulation (the next run of a bench worker, a profile
#: after its warm-up) skips the ~0.1 s of rebuilding an expression to find its cache key.
_BUILT: dict[tuple[object, ...], tuple[ca.Function, Any]] = {}


def compile_cache_marker() -> tuple[str | None, str]:
    """Whether functions compile (and with what) and where they are cached: part of the
    memo key, so that switching ``HYBRID_QP_NO_COMPILE`` or the cache in a process builds
    anew."""
    return compiler(), str(cache_dir())


def rows_generate(rows: Sequence[ConstraintRow]) -> bool:
    """Whether every row has a symbolic parameter path (the QP step can be generated)."""
    return all(type(r).parameters is not ConstraintRow.parameters for r in rows)


# ---------------------------------------------------------------------------- linear algebra
class _NormalSolve:
    """``S^-1`` by CasADi's ``L D L'`` (:func:`casadi.ldl`, its permutation from the
    sparsity pattern only, so no value pivoting) of a symmetric positive definite SX matrix."""

    def __init__(self, S: ca.SX) -> None:
        self.n = S.shape[0]
        if self.n:
            self.D, self.LT, self.p = ca.ldl(S)

    def solve(self, b: ca.SX) -> ca.SX:
        return ca.ldl_solve(b, self.D, self.LT, self.p) if self.n else ca.SX(0, 1)

    def pivot_ratio(self) -> ca.SX:
        if not self.n:
            return ca.SX(1.0)
        return ca.mmin(self.D) / ca.mmax(self.D)


class PseudoInverse:
    """``A#`` applied to vectors, by the normal equations of ``A``'s short side; with
    ``mu2 = mu^2 > 0`` the damped ``A' (A A' + mu^2 I)^-1 = (A' A + mu^2 I)^-1 A'``."""

    def __init__(self, A: ca.SX, mu2: float = 0.0) -> None:
        self.A = A
        self.wide = A.shape[0] <= A.shape[1]
        S = A @ A.T if self.wide else A.T @ A
        if mu2 > 0.0:
            S = S + mu2 * ca.SX.eye(S.shape[0])
        self.S = _NormalSolve(S)

    def apply(self, v: ca.SX) -> ca.SX:
        """``A# v`` (v of A's row count)."""
        if self.wide:
            return self.A.T @ self.S.solve(v)
        return self.S.solve(self.A.T @ v)

    def project(self, v: ca.SX) -> ca.SX:
        """``(I - A# A) v``."""
        return v - self.apply(self.A @ v)


def _cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0])


def _order_holds(P: ca.SX, legs: tuple[int, ...], order: tuple[int, ...], up: ca.SX) -> ca.SX:
    """1 where ``order`` is :func:`~hybrid_qp.stability.checked_support_order` of the
    contacts ``P[legs]`` at ``up``, else 0 (module docstring)."""
    u = up / ca.norm_2(up)
    ref = ca.if_else(ca.fabs(u[2]) < 0.9, ca.DM([0.0, 0.0, 1.0]), ca.DM([1.0, 0.0, 0.0]))
    e1 = _cross(u, ref)
    e1 = e1 / ca.norm_2(e1)
    e2 = _cross(u, e1)
    Q = [P[i, :].T for i in legs]
    mean = sum(Q[1:], Q[0]) / len(Q)
    ang = [ca.atan2(ca.dot(q - mean, e2), ca.dot(q - mean, e1)) for q in Q]
    wraps = ca.SX(0.0)
    m = len(order)
    for k in range(m):
        a, b = order[k], order[(k + 1) % m]
        # b sorts before a: a smaller angle, or the same angle and a smaller index (lexsort)
        before = ang[b] < ang[a]
        if b < a:
            before = ca.logic_or(before, ang[b] == ang[a])
        wraps = wraps + ca.if_else(before, 1.0, 0.0)
    return ca.if_else(wraps == 1.0, 1.0, 0.0)


# ---------------------------------------------------------------------------- symbolic step
@dataclass
class StepSymbolics:
    """One step's quantities as SX expressions of the inputs (shapes as the numeric path)."""

    qj: ca.SX
    R: ca.SX
    Y_cmd: ca.SX
    dt: ca.SX
    A: ca.SX          # (n_eq, n_X)
    A1: ca.SX         # (n_eq, n_a)
    A2: ca.SX         # (n_eq, n_u)
    B1: ca.SX         # (n_eq, n_d)
    b: ca.SX          # (n_eq,) B Y_cmd
    T_b: ca.SX        # (6, 6)
    X0: ca.SX         # (n_X,)
    pinv_A: PseudoInverse
    lambdas: ca.SX | None   # (m,) or None without a support polygon
    D_z: ca.SX | None       # (m, n_z)
    stats: ca.SX            # STAT_NAMES


def build_symbolics(model: KinematicsModel, cfg: FormulationConfig, engine: GeneratedEngine,
                    problem: ControlProblem, legs: tuple[int, ...],
                    order: tuple[int, ...] | None) -> StepSymbolics:
    """The symbolic step of ``problem``'s mode/phase on carrying ``legs`` in ``order``."""
    sys = problem.system
    part = sys.part
    n = model.n_joints
    qj = ca.SX.sym("qj", n)
    R = ca.SX.sym("R", 3, 3)
    Y_cmd = ca.SX.sym("Y_cmd", part.n_d + part.n_k)
    dt = ca.SX.sym("dt", 1)
    M, T_b, P, com, up = engine.kinematics_sx(qj, R)
    X_idx, Y_idx = [int(i) for i in part.X], [int(i) for i in part.Y]
    A = M[:, X_idx]
    A1 = M[:, [int(i) for i in part.act]]
    A2 = M[:, [int(i) for i in part.unk]]
    B1 = -M[:, [int(i) for i in part.des]]
    b = -M[:, Y_idx] @ Y_cmd
    # (17): posture part, then the tip-over part on three or more carrying legs
    act_j = [int(j) for j in actuated_joint_indices(problem)]
    K = ca.DM(cfg.K_matrix(part.n_a))
    dq = qj[act_j] - ca.DM(posture_reference(model, cfg.posture)[act_j])
    grad_posture = 2.0 * (K @ dq)
    f = ca.dot(dq, K @ dq)
    n_a, n_X, n_z = part.n_a, part.n_a + part.n_u, M.shape[1]
    lambdas = D_z = None
    Lambda_to = margin = ca.SX(math.nan)
    grad = grad_posture
    order_ok = ca.SX(1.0)
    if len(legs) >= 3:
        assert order is not None
        lam, D, dL = engine.tip_sx(legs, order)(qj, up)
        zs = sys.z_slices
        V = ca.SX.zeros(6 + n, n_z)
        V[:6, zs.body.start:zs.body.stop] = T_b
        for k, j in enumerate(sys.joints):
            V[6 + int(j), zs.joints.start + k] = 1.0
        D_z = D @ V
        lambdas = lam
        Lambda_to = 1.0 - _prod([lam[i] for i in range(lam.shape[0])])
        margin = ca.mmin(lam)
        grad = grad + cfg.k_to * dL[0, [6 + j for j in act_j]].T
        f = f + cfg.k_to * Lambda_to
        order_ok = _order_holds(P, legs, order, up)
    pA = PseudoInverse(A)
    # the free vector X0 (hybrid_qp.control.null_space)
    X0 = ca.SX.zeros(n_X)
    tip_rate, tip_norm = ca.SX(0.0), ca.SX(math.nan)
    kind = cfg.null_space_step
    if kind not in NULL_SPACE_STEPS:
        raise ValueError(f"unknown null-space step {kind!r}; one of {NULL_SPACE_STEPS}")
    if kind == "gradient":
        X0[:n_a] = -cfg.null_space_gain * grad
    else:
        X0[:n_a] = -cfg.null_space_gain * grad_posture
        tip_norm = ca.SX(0.0)
        if lambdas is not None and cfg.k_to > 0.0 and cfg.null_space_gain > 0.0:
            assert D_z is not None
            m = lambdas.shape[0]
            D_c, low = D_z[0, X_idx].T, lambdas[0]
            for i in range(1, m):  # the first smallest edge, as numpy.argmin
                smaller = lambdas[i] < low
                D_c = ca.if_else(smaller, D_z[i, X_idx].T, D_c)
                low = ca.fmin(low, lambdas[i])
            deficit = cfg.margin_target - margin
            d = pA.project(D_c)
            dd = ca.dot(d, d)
            on = ca.logic_and(deficit > 0.0, dd > _TINY)
            X_to = (cfg.k_to * cfg.null_space_gain * deficit / ca.if_else(on, dd, 1.0)) * d
            peak = ca.mmax(ca.fabs(X_to))
            X_to = ca.if_else(peak > cfg.null_space_max_rate,
                              X_to * (cfg.null_space_max_rate / peak), X_to)
            X_to = ca.if_else(on, X_to, ca.SX.zeros(n_X))
            X0 = X0 + X_to
            tip_rate = ca.if_else(on, ca.dot(D_c, X_to), 0.0)
            tip_norm = ca.if_else(on, ca.norm_2(X_to), 0.0)
    N_X0 = pA.project(X0)
    stats = ca.vertcat(f, Lambda_to, margin, ca.norm_2(N_X0), tip_rate, tip_norm, order_ok,
                       pA.S.pivot_ratio())
    return StepSymbolics(qj=qj, R=R, Y_cmd=Y_cmd, dt=dt, A=A, A1=A1, A2=A2, B1=B1, b=b,
                         T_b=T_b, X0=X0, pinv_A=pA, lambdas=lambdas, D_z=D_z, stats=stats)


def _prod(xs: list[ca.SX]) -> ca.SX:
    out = ca.SX(1.0)
    for x in xs:
        out = out * x
    return out


def row_symbols(sym: StepSymbolics, part: PhasePartition) -> RowSymbols:
    """What a row's symbolic parameter path may read (:class:`RowSymbols`)."""
    return RowSymbols(qj=sym.qj, dt=sym.dt, Y_cmd=sym.Y_cmd, lambdas=sym.lambdas,
                      D_z=sym.D_z, X=np.asarray(part.X), Y=np.asarray(part.Y))


# ---------------------------------------------------------------------------- command
class CommandMap:
    """``X, Y_cmd -> (z, qj_dot)`` of one mode/phase, as
    :func:`hybrid_qp.control.command.assemble_command` computes it (same operations)."""

    def __init__(self, model: KinematicsModel, problem: ControlProblem) -> None:
        sys = problem.system
        part = sys.part
        self.n_z = sys.M.shape[1]
        self.n_j = model.n_joints
        self.X = np.asarray(part.X)
        self.Y = np.asarray(part.Y)
        self.n_a = part.n_a
        self.act = actuated_joint_indices(problem)
        wheels = [(int(li.wheel), sys.z_slices.end_component(k, "vx"), li.limb.end.radius)
                  for k, li in enumerate(model.legs)
                  if li.wheel is not None and li.limb.end.radius > 0]
        self.wheel_j = np.array([w[0] for w in wheels], dtype=int)
        self.wheel_z = np.array([w[1] for w in wheels], dtype=int)
        self.wheel_r = np.array([w[2] for w in wheels], dtype=float)
        self.body = sys.z_slices.body

    def __call__(self, X: np.ndarray, Y_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = np.zeros(self.n_z)
        z[self.X] = X
        z[self.Y] = Y_cmd
        qj_dot = np.zeros(self.n_j)
        qj_dot[self.act] = X[:self.n_a]
        qj_dot[self.wheel_j] = z[self.wheel_z] / self.wheel_r
        return z, qj_dot


# ---------------------------------------------------------------------------- the functions
class GeneratedStep:
    """The compiled step functions of one mode/phase and set of carrying legs, per order.

    Args:
        model, cfg, engine: The robot, the formulation and the generated engine.
        problem: A problem of this mode/phase (its structure: partition, joints, legs).
        build: ``(step, symbolics, order) -> (ca.Function, what)``: the formulation's
            function of a symbolic step (first output ``stats``), named by :meth:`tag`; it may
            set ``step.meta`` (what the formulation keeps of the structure).
        kind: What ``build`` makes (``"qp"``, ``"pinv"``): part of the key of this process's
            memo of built functions, so that a QP formulation's pinv fallback of the same
            robot, formulation and phase never receives the QP's function.
    """

    def __init__(self, model: KinematicsModel, cfg: FormulationConfig,
                 engine: GeneratedEngine, problem: ControlProblem,
                 build: Callable[[GeneratedStep, StepSymbolics, tuple[int, ...] | None],
                                 tuple[ca.Function, str]], kind: str) -> None:
        self.model, self.cfg, self.engine = model, cfg, engine
        self.legs = tuple(check_contact_legs(model, problem.contact_legs))
        self.problem = problem
        self._build = build
        self.meta: Any = None
        part = problem.system.part
        # what the expression depends on: the robot, the formulation (every field), the
        # partition's index sets, the carrying legs (and, per function, the order); the
        # compile cache's own key (a hash of the expression) stays the authority on disk
        self._memo_key = (kind, compile_cache_marker(), repr(model.description), repr(cfg),
                          part.mode, part.phase, part.act.tobytes(), part.unk.tobytes(),
                          part.des.tobytes(), part.kno.tobytes(), self.legs)
        self._fns: dict[tuple[int, ...] | None, Buffered] = {}
        self.order: tuple[int, ...] | None = None
        self.command = CommandMap(model, problem)
        self.joints = problem.system.joints
        self.zeros_u = np.zeros(part.n_u)  # the pinv law's X_unk(t-1) input when it has none
        self._dt = (math.nan, np.zeros(1))

    def dt_input(self, dt: float) -> np.ndarray:
        """``dt`` as the (1,) input array (the same array while ``dt`` stays)."""
        if self._dt[0] != dt:
            self._dt = (dt, np.array([dt], dtype=float))
        return self._dt[1]

    def function(self, order: tuple[int, ...] | None) -> Buffered:
        """The function of one support order: built (or taken from this process's memo of
        built functions, :data:`_BUILT`), then loaded from the compile cache or compiled."""
        fn = self._fns.get(order)
        if fn is None:
            key = (self._memo_key, order)
            built = _BUILT.get(key)
            if built is None:
                sym = build_symbolics(self.model, self.cfg, self.engine, self.problem,
                                      self.legs, order)
                sx, what = self._build(self, sym, order)
                built = (compile_function(sx, what), self.meta)
                _BUILT[key] = built
            fn = Buffered(built[0])  # its own buffers: steps of two controllers never share
            self.meta = built[1]
            self._fns[order] = fn
        return fn

    def _order_now(self, qj: np.ndarray, R: np.ndarray) -> tuple[int, ...] | None:
        if len(self.legs) < 3:
            return None
        order = self.engine.support_order(qj, R, self.legs)
        return None if order is None else tuple(int(i) for i in order)

    def __call__(self, *inputs: np.ndarray) -> list[np.ndarray] | None:
        """Evaluate at ``inputs`` (``qj, R, ...`` as the function takes them). Returns the
        outputs (views of the buffers) or None when the step must take the reference path
        (non-finite outputs, a degenerate support, a pivot ratio below RANK_TOL)."""
        if self.order is None and len(self.legs) >= 3:
            self.order = self._order_now(inputs[0], inputs[1])
            if self.order is None:
                return None
        out = self.function(self.order)(*inputs)
        stats = out[0]
        if stats[6, 0] != 1.0:  # the support order changed
            order = self._order_now(inputs[0], inputs[1])
            if order is None:
                return None
            self.order = order
            out = self.function(order)(*inputs)
            stats = out[0]
            if stats[6, 0] != 1.0:
                return None
        f, lam, margin, ns, _, _, _, pivot = stats[:, 0].tolist()
        # a NaN Lambda_to / margin is expected without a support polygon
        finite = (math.isfinite(f) and math.isfinite(ns) and math.isfinite(pivot)
                  and (len(self.legs) < 3 or (math.isfinite(lam) and math.isfinite(margin))))
        if not finite or pivot < RANK_TOL:
            return None
        return out

    def tag(self, kind: str, order: tuple[int, ...] | None) -> str:
        """A C identifier naming this function (robot, formulation kind, phase, legs, order)."""
        part = self.problem.system.part
        return c_identifier(f"hq_{kind}_{self.model.description.name}_{part.mode}_{part.phase}_"
                            + "".join(map(str, self.legs)) + "_"
                            + ("".join(map(str, order)) if order else "x"))


def qp_parameters(structure_slack: bool, sym: StepSymbolics, steps: Sequence[RowStep],
                  rows: Sequence[ConstraintRow], ctx_rows: RowContext, part: PhasePartition
                  ) -> ca.SX:
    """The packed parameter vector of :class:`~hybrid_qp.control.qp.CasadiQPStructure` as
    SX expressions of the step's inputs (same order as its ``pack``).

    Raises:
        HybridQPError: A row's symbolic parameter has another shape than its layout says.
    """
    parts = [ca.vec(sym.A)]
    if structure_slack:
        parts.append(ca.vec(sym.B1))
    parts.append(sym.X0)
    rs = row_symbols(sym, part)
    for row, step in zip(rows, steps):
        if step.layout.inactive:
            continue
        p = row.parameters(ctx_rows, rs, step)
        for name, shape in step.layout.params:
            v = ca.SX(p[name])
            if v.shape != shape:
                raise HybridQPError(f"row {type(row).__name__}: symbolic parameter {name!r} "
                                    f"is {v.shape[0]}x{v.shape[1]}, its layout says "
                                    f"{shape[0]}x{shape[1]}")
            parts.append(ca.vec(v))
    return ca.vertcat(*parts)
