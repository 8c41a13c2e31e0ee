"""Formulation ``pinv``: the paper's pseudo-inverse + null-space law, eqs. (12), (13), (19), (20).

With ``A = (A1 A2)``, ``B = (B1 B2)`` from (10) and ``Y_cmd = Y' + kappa E`` (see
:mod:`hybrid_qp.control.base` for the feedback sign):

    X* = A# B Y_cmd + (I - A# A) X0,     X0 = -k (df/dX_act, 0)            (12), (13)

``I`` has the size of ``X`` (``n_a + n_u``), not ``6l`` (reading note on eq. 12). When (11) is
inconsistent (``rank [A B] > rank A``) ``A#`` gives the least-squares solution; when ``A``
has full column rank the null-space term vanishes. Then, as in (19)-(20), the unknown
estimate of the previous step drives the actuated rates:

    X_act = A1# (B Y_cmd - A2 X_unk(t-1))                                   (19), (20)

``unknown_estimate = "current"`` uses this step's ``X*_unk`` instead (``delta = 0`` in (21));
with ``A1`` of full column rank and (11) consistent both give ``X_act = X*_act``. A damped
pseudo-inverse ``A' (A A' + mu^2 I)^-1`` is used when ``damping = mu > 0``.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from hybrid_qp.control.base import (
    ControlProblem,
    SolverFaultHook,
    StepResult,
    register_formulation,
)
from hybrid_qp.control.command import assemble_command
from hybrid_qp.control.formulation import FormulationConfig
from hybrid_qp.control.generated_step import GeneratedStep, PseudoInverse, StepSymbolics
from hybrid_qp.control.null_space import NullSpaceStep, null_space_step
from hybrid_qp.control.objective import ObjectiveValue, evaluate_objective
from hybrid_qp.engine import make_engine
from hybrid_qp.engine.generated import GeneratedEngine
from hybrid_qp.partition import PhasePartition
from hybrid_qp.robot.model import KinematicsModel

__all__ = ["PinvController", "pinv", "free_vector", "ILL_CONDITIONED"]

ILL_CONDITIONED = 1e8


def pinv(A: np.ndarray, damping: float = 0.0) -> tuple[np.ndarray, float]:
    """Pseudo-inverse of ``A`` (damped when ``damping > 0``) and ``cond(A)``.

    Returns:
        ``(A# (n, m), cond)`` with cond the ratio of extreme non-zero singular values.
    """
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    if s.size == 0:
        return np.zeros((A.shape[1], A.shape[0])), 1.0
    tol = max(A.shape) * np.finfo(float).eps * s[0]
    nz = s > tol
    cond = float(s[0] / s[nz][-1]) if np.any(nz) else float("inf")
    if damping > 0.0:
        inv = s / (s * s + damping * damping)
    else:
        inv = np.where(nz, 1.0 / np.where(nz, s, 1.0), 0.0)
    return (Vt.T * inv) @ U.T, cond


def free_vector(cfg: FormulationConfig, problem: ControlProblem, obj: ObjectiveValue,
                A_pinv: np.ndarray) -> NullSpaceStep:
    """The free vector ``X0`` of (12) the formulation asks for
    (:mod:`hybrid_qp.control.null_space`), at this step's ``A`` and its pseudo-inverse."""
    sys = problem.system
    return null_space_step(obj, sys.A, A_pinv, sys.part.n_a, np.asarray(sys.part.X),
                           kind=cfg.null_space_step, gain=cfg.null_space_gain, k_to=cfg.k_to,
                           margin_target=cfg.margin_target, max_rate=cfg.null_space_max_rate)


class PinvController:
    """The paper's law. ``step`` never raises on numerical trouble: it reports a status."""

    name = "pinv"

    def __init__(self, model: KinematicsModel, cfg: FormulationConfig) -> None:
        self.model = model
        self.cfg = cfg
        self.engine = make_engine(model, cfg.engine)
        self.fault: SolverFaultHook | None = None
        self._K: dict[int, np.ndarray] = {}
        self._prev_unk: dict[tuple[str, str], np.ndarray] = {}
        self._last_key: tuple[str, str] | None = None
        # engine = "generated": the whole law from one compiled function per mode/phase and
        # support (hybrid_qp.control.generated_step)
        self._generate = cfg.engine == "generated"
        self._gen: dict[tuple[object, ...], GeneratedStep] = {}

    def reset(self) -> None:
        self._prev_unk.clear()
        self._last_key = None
        for g in self._gen.values():
            g.order = None

    def set_fault(self, hook: SolverFaultHook | None) -> None:
        """Install the solver fault hook, called once per :meth:`solve`: ``nan`` makes the
        solution NaN, ``fail`` and ``max_iter`` raise ``LinAlgError("injected:<kind>")``."""
        self.fault = hook

    def K(self, n_a: int) -> np.ndarray:
        if n_a not in self._K:
            self._K[n_a] = self.cfg.K_matrix(n_a)
        return self._K[n_a]

    def solve(self, problem: ControlProblem
              ) -> tuple[np.ndarray, np.ndarray, ObjectiveValue, float, float, NullSpaceStep]:
        """Eq. (12): ``(X*, Y_cmd, objective, cond(A), eq. residual, free vector)`` without
        (19)-(20).

        Raises:
            numpy.linalg.LinAlgError: the SVD failed, or an injected ``fail``/``max_iter``.
        """
        fault = self.fault() if self.fault is not None else None
        if fault is not None and fault != "nan":
            raise np.linalg.LinAlgError(f"injected:{fault}")
        sys = problem.system
        part = sys.part
        obj = evaluate_objective(self.model, problem, self.cfg.k_to, self.K(part.n_a),
                                 self.engine, self.cfg.posture)
        Y_cmd = problem.Y_rate + self.cfg.kappa * problem.E
        A, b = sys.A, sys.B @ Y_cmd
        A_pinv, cond = pinv(A, self.cfg.damping)
        ns = free_vector(self.cfg, problem, obj, A_pinv)
        X = A_pinv @ b + ns.X0 - A_pinv @ (A @ ns.X0)  # = A# b + N X0, as (12) is written
        res = float(np.max(np.abs(A @ X - b))) if b.size else 0.0
        if fault == "nan":
            X = np.full_like(X, np.nan)
        return X, Y_cmd, obj, cond, res, ns

    def step(self, problem: ControlProblem) -> StepResult:
        """One control step. A failed or non-finite solve is reported, never raised: the
        documented safe command is then ``stop`` (zero actuated and wheel rates)."""
        if self._generate:
            compiled = self._step_generated(problem)
            if compiled is not None:
                return compiled
        t0 = time.perf_counter()
        sys = problem.system
        part = sys.part
        n_a = part.n_a
        key = (part.mode, part.phase)
        status, fallback = "solved", ""
        extras: dict[str, float] = {}
        Y_cmd = problem.Y_rate + self.cfg.kappa * problem.E
        try:
            X, _, obj, cond, _, ns = self.solve(problem)
            extras = {"cond_A": cond, "objective": obj.f, "margin": obj.margin,
                      "Lambda_to": obj.Lambda_to, **ns.extras()}
            x_unk_now = X[n_a:]
            prev = self._prev_unk.get(key) if self._last_key == key else None
            if self.cfg.unknown_estimate == "previous" and prev is not None \
                    and prev.shape == x_unk_now.shape:  # _keep stores finite estimates only
                A1_pinv, _ = pinv(sys.A1, self.cfg.damping)
                x_act = A1_pinv @ (sys.B @ Y_cmd - sys.A2 @ prev)
            else:
                x_act = X[:n_a]
            Xc = np.concatenate([x_act, x_unk_now])
            if not np.isfinite(Xc).all():
                status, fallback = "failed:nan_in_solution", "stop"
            elif cond > ILL_CONDITIONED and self.cfg.damping == 0.0:
                status = "solved:ill_conditioned"
        except np.linalg.LinAlgError as exc:
            status, fallback = f"failed:{exc}", "stop"
        Xc, Y_cmd = self._keep(key, part, Xc if fallback != "stop" else None, Y_cmd)
        z, qj_dot = assemble_command(self.model, problem, Xc, Y_cmd)
        res = sys.residual(Xc, Y_cmd)
        return StepResult(x_act=Xc[:n_a], x_unk=Xc[n_a:], z=z, qj_dot=qj_dot,
                          body_twist=sys.T_b @ z[sys.z_slices.body], status=status,
                          solver="pinv", fallback=fallback,
                          solve_time=time.perf_counter() - t0, eq_residual=res, extras=extras)


    def _keep(self, key: tuple[str, str], part: PhasePartition, Xc: np.ndarray | None,
              Y_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(X, Y_cmd)`` of the command: zero for the ``stop`` fallback (``Xc`` None; the
        unknown estimate of (19)-(20) is then forgotten), else ``Xc`` (finite: a non-finite
        solution is a ``stop``) with its ``X_unk`` kept for the next step; non-finite
        commanded rates zeroed."""
        if Xc is None:
            Xc = np.zeros(part.n_a + part.n_u)
            Y_cmd = np.zeros_like(Y_cmd)
            self._prev_unk.pop(key, None)
        else:
            self._prev_unk[key] = Xc[part.n_a:].copy()
        self._last_key = key
        return Xc, np.where(np.isfinite(Y_cmd), Y_cmd, 0.0)

    # ------------------------------------------------------------------ generated step
    def _pinv_function(self, step: GeneratedStep, sym: StepSymbolics,
                       order: tuple[int, ...] | None) -> tuple[ca.Function, str]:
        """(12) and (19)-(20) of one support order as a function of the step's inputs."""
        part = step.problem.system.part
        mu2 = self.cfg.damping ** 2
        pA = PseudoInverse(sym.A, mu2) if mu2 > 0.0 else sym.pinv_A
        pA1 = PseudoInverse(sym.A1, mu2)
        prev = ca.SX.sym("X_unk_prev", part.n_u)
        X = pA.apply(sym.b) + sym.X0 - pA.apply(sym.A @ sym.X0)  # = A# b + N X0, as (12)
        x_act_prev = pA1.apply(sym.b - sym.A2 @ prev)  # (19)-(20)
        X_prev = ca.vertcat(x_act_prev, X[part.n_a:])
        stats = ca.vertcat(sym.stats[:7], ca.fmin(pA.S.pivot_ratio(), pA1.S.pivot_ratio()))
        res = [ca.mmax(ca.fabs(sym.A @ x - sym.b)) if sym.b.numel() else ca.SX(0.0)
               for x in (X, X_prev)]
        fn = ca.Function(step.tag("pinv", order), [sym.qj, sym.R, sym.Y_cmd, sym.dt, prev],
                         [ca.densify(x) for x in (stats, X, X_prev, ca.vertcat(*res), sym.T_b)])
        return fn, (f"pinv step of {self.model.description.name} {part.mode}/{part.phase} "
                    f"on legs {list(step.legs)}")

    def _step_generated(self, problem: ControlProblem) -> StepResult | None:
        """The law through its compiled function; None hands the step to the SVD path
        (module :mod:`~hybrid_qp.control.generated_step`: rank, order, degenerate support).
        Same statuses, fallbacks and extras as :meth:`step`, except ``cond_A``: the compiled
        step reports ``pivot_ratio`` (``min d / max d`` of the normal matrices) instead."""
        t0 = time.perf_counter()
        sys = problem.system
        part = sys.part
        n_a = part.n_a
        key = (part.mode, part.phase)
        gkey = (part.mode, part.phase, tuple(problem.contact_legs))
        g = self._gen.get(gkey)
        if g is None:
            assert isinstance(self.engine, GeneratedEngine)
            g = GeneratedStep(self.model, self.cfg, self.engine, problem, self._pinv_function,
                              "pinv")
            self._gen[gkey] = g
        Y_cmd = problem.Y_rate + self.cfg.kappa * problem.E
        prev = self._prev_unk.get(key) if self._last_key == key else None
        use_prev = (self.cfg.unknown_estimate == "previous" and prev is not None
                    and prev.shape == (part.n_u,))  # _keep stores finite estimates only
        out = g(problem.qj, problem.R_world_B, Y_cmd, g.dt_input(problem.dt),
                prev if use_prev else g.zeros_u)
        if out is None:  # before the fault hook: the reference path calls it once
            return None
        stats, X, X_prev, res, T_b = out
        st = stats[:, 0].tolist()
        fault = self.fault() if self.fault is not None else None
        extras: dict[str, float] = {}
        if fault is not None and fault != "nan":
            status, fallback = f"failed:injected:{fault}", "stop"
            Xc = np.zeros(n_a + part.n_u)
        else:
            extras = {"pivot_ratio": st[7], "objective": st[0], "margin": st[2],
                      "Lambda_to": st[1], "null_space_norm": st[3],
                      "null_space_tip_norm": st[5], "tip_rate": st[4]}
            Xc = (X_prev if use_prev else X)[:, 0].copy()
            status, fallback = "solved", ""
            if fault == "nan":
                Xc[:] = np.nan
            if not np.isfinite(Xc).all():
                status, fallback = "failed:nan_in_solution", "stop"
        Xc, Y_cmd = self._keep(key, part, Xc if fallback != "stop" else None, Y_cmd)
        z, qj_dot = g.command(Xc, Y_cmd)
        if fallback:
            res_v = sys.residual(Xc, Y_cmd)
        else:
            res_v = float(res[1 if use_prev else 0, 0])
        return StepResult(x_act=Xc[:n_a], x_unk=Xc[n_a:], z=z, qj_dot=qj_dot,
                          body_twist=T_b @ z[g.command.body], status=status,
                          solver="pinv", fallback=fallback,
                          solve_time=time.perf_counter() - t0, eq_residual=res_v, extras=extras)


register_formulation("pinv", PinvController)
