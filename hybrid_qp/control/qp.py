"""Formulation ``qp``: the paper's law as a QP, plus the constraint rows a formulation lists.

Decision ``w = (X, s+, s-)`` with ``X = (X_act, X_unk)`` and an optional slack ``s = s+ - s-``
on the **desired** quantities only (the kinematic closure (10) and the known quantities
stay exact, so a relaxed step is still one the robot can execute):

    min  1/2 weight |X - X0|^2 + rho 1'(s+ + s-) + 1/2 (rho / s_ref) (|s+|^2 + |s-|^2)
    s.t. A X = B1 (Y_des_cmd + s) + B2 Y_kno                (10) with the feedback of (20)
         the rows of the formulation (:mod:`hybrid_qp.control.rows`), e.g.
         lb <= X_act <= ub                                  position (over dt), velocity limits
         lb <= X_unk[passive] <= ub                         (optional) passive joint limits
         lambda_i + dt (D_X X + D_Y Y_cmd) >= lambda_min    linearised tip-over, legs in contact
         0 <= s+, s- <= free_bound

``X0 = -k Gamma`` is the null-space step of (12)-(13). Equivalence with the pinv law: the
minimiser of ``|X - X0|`` on ``A X = b`` is ``X0 + A# (b - A X0) = A# b + (I - A# A) X0``,
exactly (12) when ``A X = b`` is consistent. The slack is an *exact* (L1) penalty: while the
inequality rows are inactive and ``rho`` exceeds the multipliers of the equality rows, the
optimum has ``s = 0`` exactly, so the QP equals the pinv law with or without the slack; when
the rows conflict, the desired motion gives way (by the least penalised amount: L1 with the
small quadratic term of "Scaling") instead of the solve failing, and the step result reports
the largest slack.

Scaling (so that every backend's residuals sit at its own tolerance, not at the rounding of
large numbers; issue 15):

* **Slack**: the quadratic slack weight is ``rho / s_ref`` (``s_ref = qp.slack_scale``,
  default 1 rad/s or m/s), so each slack's cost ``rho s + rho s^2 / (2 s_ref)`` has its
  unconstrained minimum at ``s = -s_ref``, of the order of the variables (a fixed
  ``eps = 1e-4`` put it at ``-rho / eps = -1e7``, where active-set solvers start and whose
  rounding left daqp equality residuals ~5e-9). The quadratic term has zero slope at
  ``s = 0``, so the penalty stays exact under the same condition (``rho`` above the equality
  multipliers); an active slack costs ``rho (1 + s / s_ref)`` at the margin, within 1 % of
  the L1 cost while ``s < 0.01 s_ref``.
* **Inequality rows**: every row ``g_i' w <= h_i`` is divided by ``|g_i|`` (its Euclidean
  norm, in the built function, so the Python and the compiled step share it); a row of norm
  below :data:`ROW_NORM_FLOOR` is left as it is. ``G`` has unit rows, ``G w - h`` is a
  distance in ``w``'s units and the active-row test's :data:`ACTIVE_TOL` applies to it
  (tip-over rows have norm ~3e-3 unscaled, and multipliers of ~1e4 to match). The
  equality rows (10) and the bounds are not rescaled: (10)'s rows are those of the pinv law,
  the step result's ``eq_residual`` is measured on them.

Variable bounds: the actuated rates are bounded by the bound rows only (unbounded without
one); every other variable no bound row names gets the finite, never active
``|w_i| <= free_bound`` (HiGHS' QP solver fails on a few percent of these problems when
variables are free: measured 4 of 200).

The QP is built symbolically in CasADi **once per mode/phase and row layout** (fixed
structure, numeric data as one packed parameter vector: the equality blocks, ``X0`` and every
row's parameters); each step fills the parameters through the rows' numeric paths, evaluates
the built function and hands the numeric problem to the configured backend
(:mod:`hybrid_qp.control.solvers`). A failed solve is reported in the step result and the
fallback (``pinv`` law, or ``stop``: zero actuated rates) is used and named.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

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
from hybrid_qp.control.generated_step import (
    RANK_TOL,
    CommandMap,
    GeneratedStep,
    StepSymbolics,
    qp_parameters,
    rows_generate,
)
from hybrid_qp.control.null_space import NullSpaceStep
from hybrid_qp.control.objective import (
    ObjectiveValue,
    actuated_joint_indices,
    evaluate_objective,
)
from hybrid_qp.control.pinv import PinvController, free_vector, pinv
from hybrid_qp.control.rows import (
    Bounds,
    ConstraintRow,
    Inequality,
    RowContext,
    RowLayout,
    RowStep,
)
from hybrid_qp.control.solvers import QPProblem, QPSolution, make_solver
from hybrid_qp.control.solvers.condensed import CondensedQP, condense_sx
from hybrid_qp.control.solvers.direct_interface import DirectSolver
from hybrid_qp.control.solvers.stacked import STACKED_INF, StackedQP, refreshed, stacked_of
from hybrid_qp.engine.compiled import Buffered
from hybrid_qp.engine.generated import GeneratedEngine
from hybrid_qp.exceptions import HybridQPError
from hybrid_qp.partition import PartitionedSystem
from hybrid_qp.robot.model import KinematicsModel

__all__ = ["ACTIVE_TOL", "ROW_NORM_FLOOR", "QPController", "CasadiQPStructure", "BuiltQP",
           "GeneratedQP", "injected_solution"]

ACTIVE_TOL = 1e-7
"""Tolerance of the active-row test (relative for bounds, absolute for the unit rows)."""

ROW_NORM_FLOOR = 1e-12
"""An inequality row of smaller norm is not normalised (module docstring, "Scaling")."""


@dataclass
class CasadiQPStructure:
    """The symbolic QP of one mode/phase and row layout: ``data(p) -> (H, c, C, h, lb, ub)``.

    Attributes:
        n_X, n_eq, n_ineq: Sizes of X, of the equality rows and of the inequality rows.
        n_s: Number of slacked desired quantities (``s+`` and ``s-`` each).
        slack: Whether ``s`` is a decision variable.
        is_bounds: Per active row (in the formulation's order): whether it is a bound row.
        fn: CasADi Function of the packed parameter vector
            ``p = (vec A, vec B1, X0, row parameters...)``.
        build_time: [s] to build it.
    """

    n_X: int
    n_eq: int
    n_ineq: int
    n_s: int
    slack: bool
    is_bounds: tuple[bool, ...]
    fn: ca.Function
    build_time: float

    def __post_init__(self) -> None:
        # a keyword call with numpy <-> DM conversions costs ~110 us, the buffered one ~1 us
        self._call = Buffered(self.fn)

    @classmethod
    def build(cls, n_X: int, n_eq: int, n_des: int, n_a: int, slack: bool, weight: float,
              rho: float, slack_scale: float, free_bound: float,
              rows: Sequence[tuple[ConstraintRow, RowLayout]]) -> CasadiQPStructure:
        """Stack the cost, the equality rows (10) and ``rows`` (each with its layout).

        Args:
            n_X, n_eq, n_des, n_a: Sizes of X, of (10), of Y_des and of X_act.
            slack: Slack the desired quantities (``n_des`` of ``s+`` and ``s-``).
            weight, rho, slack_scale, free_bound: The QP options ``weight``,
                ``slack_weight``, ``slack_scale`` (``s_ref``), ``free_bound`` (module
                docstring).
            rows: The formulation's rows with their layouts at this step, in listed order.

        Raises:
            HybridQPError: A row's expressions are not of its form (an inequality not linear
                in X, a bound or right-hand side that depends on X, sizes that disagree).
        """
        t0 = time.perf_counter()
        n_s = n_des if slack else 0
        n_w = n_X + 2 * n_s
        w = ca.SX.sym("w", n_w)
        A = ca.SX.sym("A", n_eq, n_X)
        B1 = ca.SX.sym("B1", n_eq, n_s)
        X0 = ca.SX.sym("X0", n_X)
        X = w[:n_X]
        f = 0.5 * weight * ca.sumsqr(X - X0)
        g_eq = A @ X
        if slack:
            sp, sm = w[n_X:n_X + n_s], w[n_X + n_s:]
            eps = rho / slack_scale  # unconstrained minimum of each slack's cost: -s_ref
            f = f + rho * (ca.sum1(sp) + ca.sum1(sm)) + 0.5 * eps * (ca.sumsqr(sp) + ca.sumsqr(sm))
            g_eq = g_eq - B1 @ (sp - sm)
        params = [ca.vec(A), ca.vec(B1), X0]
        forms: list[Inequality | Bounds] = []
        for k, (row, layout) in enumerate(rows):
            if layout.inactive:
                continue
            p = {name: ca.SX.sym(f"row{k}_{name}", *shape) for name, shape in layout.params}
            params += [ca.vec(x) for x in p.values()]
            forms.append(_checked(row, layout, row.symbolic(X, p, layout), w))
        g, h = [g_eq], []
        lo: list[ca.SX] = [ca.SX(-free_bound)] * n_X + [ca.SX(0.0)] * (2 * n_s)
        hi: list[ca.SX] = [ca.SX(free_bound)] * n_w
        lo[:n_a] = [ca.SX(-np.inf)] * n_a
        hi[:n_a] = [ca.SX(np.inf)] * n_a
        for form in forms:  # a column a bound row names starts unbounded
            if isinstance(form, Bounds):
                for col in form.columns:
                    lo[col], hi[col] = ca.SX(-np.inf), ca.SX(np.inf)
        for form in forms:
            if isinstance(form, Bounds):  # clipped into the interval of the rows before
                for k, col in enumerate(form.columns):
                    lo[col], hi[col] = (ca.fmin(ca.fmax(form.lower[k], lo[col]), hi[col]),
                                        ca.fmin(ca.fmax(form.upper[k], lo[col]), hi[col]))
            else:  # unit rows (module docstring, "Scaling")
                norm = ca.sqrt(ca.sum2(ca.jacobian(form.expr, w) ** 2))
                scale = ca.if_else(norm > ROW_NORM_FLOOR, norm, 1.0)
                g.append(form.expr / scale)
                h.append(form.upper / scale)
        is_bounds = tuple(isinstance(form, Bounds) for form in forms)
        H = ca.hessian(f, w)[0]
        c = ca.substitute(ca.gradient(f, w), w, ca.DM.zeros(n_w))
        C = ca.jacobian(ca.vertcat(*g), w)
        fn = ca.Function("hybrid_qp_data", [ca.vertcat(*params)],
                         [ca.densify(H), ca.densify(c), ca.densify(C),
                          ca.densify(ca.vertcat(ca.SX(0, 1), *h)),
                          ca.densify(ca.vertcat(*lo)), ca.densify(ca.vertcat(*hi))])
        n_ineq = sum(int(x.shape[0]) for x in h)
        return cls(n_X, n_eq, n_ineq, n_s, slack, is_bounds, fn, time.perf_counter() - t0)

    def pack(self, A: np.ndarray, B1: np.ndarray, X0: np.ndarray,
             steps: Sequence[RowStep]) -> np.ndarray:
        """The packed parameter vector (column-major, as ``casadi.vec``)."""
        parts = [A.ravel(order="F")]
        if self.slack:
            parts.append(B1.ravel(order="F"))
        return np.concatenate(parts + [X0] + [s.packed() for s in steps
                                              if not s.layout.inactive])

    def data(self, A: np.ndarray, B1: np.ndarray, X0: np.ndarray, steps: Sequence[RowStep]
             ) -> tuple[np.ndarray, ...]:
        """``(H (n_w, n_w), c (n_w,), C (n_eq + n_ineq, n_w), h (n_ineq,), lb, ub (n_w,))``."""
        H, c, C, h, lb, ub = self._call(self.pack(A, B1, X0, steps))
        return (H.copy(), c[:, 0].copy(), C.copy(), h[:, 0].copy(), lb[:, 0].copy(),
                ub[:, 0].copy())


def _checked(row: ConstraintRow, layout: RowLayout, form: Inequality | Bounds, w: ca.SX
             ) -> Inequality | Bounds:
    """``form`` after checking it is what its type says (see CasadiQPStructure.build)."""
    name = type(row).__name__
    if isinstance(form, Bounds):
        sizes = {len(form.columns), form.lower.numel(), form.upper.numel()}
        if sizes != {layout.size} or ca.depends_on(ca.vertcat(form.lower, form.upper), w):
            raise HybridQPError(f"row {name}: bounds must be {layout.size} values of the "
                                "parameters only, one per column")
    elif (form.expr.numel() != layout.size or form.upper.numel() != layout.size
          or not ca.is_linear(form.expr, w) or ca.depends_on(form.upper, w)):
        raise HybridQPError(f"row {name}: an inequality is {layout.size} expressions linear "
                            "in X with a right-hand side of the parameters only")
    return form


@dataclass
class BuiltQP:
    """One step's numeric QP, with names of its inequality rows and bounds (inspectable)."""

    problem: QPProblem
    n_X: int
    n_s: int
    row_names: list[str]
    bound_names: list[str]
    build_time: float
    null_space: NullSpaceStep


def injected_solution(kind: str, n: int, solver: str) -> QPSolution:
    """What a backend returns under an injected fault of ``kind`` (``FAULT_KINDS``), status
    ``injected:<kind>``: for ``nan`` "found" with a NaN solution, otherwise not found."""
    return QPSolution(x=np.full(n, np.nan), found=kind == "nan", status=f"injected:{kind}",
                      solver=solver, iterations=None, solve_time=0.0, build_time=0.0,
                      primal_residual=float("nan"))


_max = np.maximum.reduce  # NaN-propagating, without ndarray.max's Python-level wrapper
_count = np.count_nonzero


class QPController:
    """The QP formulation. Never raises on a failed solve: the result says what happened."""

    name = "qp"

    def __init__(self, model: KinematicsModel, cfg: FormulationConfig) -> None:
        self.model = model
        self.cfg = cfg
        self.rows = cfg.qp.constraint_rows()
        self.solver = make_solver(cfg.solver, cfg.solver_options, primal_tol=cfg.primal_tol)
        self.fault: SolverFaultHook | None = None
        self._pinv = PinvController(model, cfg)
        self._structures: dict[tuple[object, ...], CasadiQPStructure] = {}
        self._warm: dict[tuple[str, str], np.ndarray] = {}
        # engine = "generated" with rows that all have symbolic parameter paths: the whole
        # step's data from one compiled function (hybrid_qp.control.generated_step)
        self._generate = cfg.engine == "generated" and rows_generate(self.rows)
        # [solver] condense: the compiled step also returns the equality-eliminated QP,
        # solved by the direct daqp adapter (hybrid_qp.control.solvers.condensed)
        self._condense = self._generate and cfg.condense
        if cfg.condense and not isinstance(self.solver, DirectSolver):
            raise HybridQPError(f"solver.condense = true needs the direct daqp adapter, "
                                f"not {cfg.solver!r}")
        self._gen: dict[tuple[object, ...], GeneratedStep] = {}
        # id of a compiled function's output list -> (the list, the QP of views of it)
        self._views: dict[int, tuple[list[np.ndarray], QPProblem]] = {}

    def reset(self) -> None:
        self._warm.clear()
        self._pinv.reset()
        for g in self._gen.values():
            g.order = None

    def set_fault(self, hook: SolverFaultHook | None) -> None:
        """Install the solver fault hook, called once per backend solve (its fallback pinv
        law is not faulted)."""
        self.fault = hook

    def structure(self, mode: str, phase: str, n_X: int, n_eq: int, n_des: int, n_act: int,
                  steps: Sequence[RowStep]) -> CasadiQPStructure:
        """The structure for this mode/phase, sizes and row layouts; built on first use."""
        key = (mode, phase, n_X, n_eq, n_des, n_act, tuple(s.layout for s in steps))
        if key not in self._structures:
            q = self.cfg.qp
            self._structures[key] = CasadiQPStructure.build(
                n_X, n_eq, n_des, n_act, q.desired_slack, q.weight, q.slack_weight,
                q.slack_scale, q.free_bound,
                [(row, s.layout) for row, s in zip(self.rows, steps)])
        return self._structures[key]

    def build(self, problem: ControlProblem) -> tuple[BuiltQP, np.ndarray, ObjectiveValue]:
        """Build the numeric QP of this step (no solve). Returns ``(qp, Y_cmd, objective)``."""
        t0 = time.perf_counter()
        cfg = self.cfg
        model = self.model
        sys = problem.system
        part = sys.part
        obj = evaluate_objective(model, problem, cfg.k_to, self._pinv.K(part.n_a),
                                 self._pinv.engine, cfg.posture)
        Y_cmd = problem.Y_rate + cfg.kappa * problem.E
        ns = free_vector(cfg, problem, obj, pinv(sys.A)[0])
        X0 = ns.X0
        n_X, n_eq = sys.A.shape[1], sys.A.shape[0]
        ctx = RowContext(model, problem, obj, Y_cmd)
        steps = [row.numeric(ctx) for row in self.rows]
        st = self.structure(part.mode, part.phase, n_X, n_eq, part.n_d, part.n_a, steps)
        H, c, C, h, lb, ub = st.data(sys.A, sys.B1, X0, steps)
        bound_names, row_names = _names(model, sys, steps, st)
        ineq = st.n_ineq > 0
        # the data function's outputs have the built shapes and lb <= ub (clipped there)
        prob = QPProblem.trusted(P=H, q=c, A=C[:n_eq], b=sys.B @ Y_cmd,
                                 G=C[n_eq:] if ineq else None, h=h if ineq else None,
                                 lb=lb, ub=ub)
        return (BuiltQP(prob, n_X, st.n_s, row_names, bound_names, time.perf_counter() - t0,
                        ns), Y_cmd, obj)

    def _solve(self, prob: QPProblem, warm: np.ndarray | None,
               condensed: CondensedQP | None = None) -> QPSolution:
        """The backend's solve (through ``condensed``, the step's condensed QP, when given),
        or the injected fault the hook asks for."""
        kind = self.fault() if self.fault is not None else None
        if kind is None:
            if condensed is not None:
                assert isinstance(self.solver, DirectSolver)
                return self.solver.solve_condensed(prob, condensed, warm)
            return self.solver.solve(prob, warm_start=warm)
        return injected_solution(kind, prob.P.shape[0], self.solver.name)

    def step(self, problem: ControlProblem) -> StepResult:
        if self._generate:
            compiled = self._step_generated(problem)
            if compiled is not None:
                return compiled
        built, Y_cmd, obj = self.build(problem)
        sys = problem.system
        meta = _RowNames.of(built)
        return self._complete(problem, built.problem, built.n_X, built.n_s, meta, Y_cmd,
                              built.build_time, sys.A, sys.T_b,
                              lambda X: assemble_command(self.model, problem, X, Y_cmd),
                              {"objective": obj.f, "margin": obj.margin,
                               "Lambda_to": obj.Lambda_to, **built.null_space.extras()})

    # ------------------------------------------------------------------ generated step
    def _generated_step(self, problem: ControlProblem) -> GeneratedStep:
        """The compiled step of this mode/phase and support (built on first use)."""
        part = problem.system.part
        key = (part.mode, part.phase, tuple(problem.contact_legs))
        g = self._gen.get(key)
        if g is None:
            engine = self._pinv.engine
            assert isinstance(engine, GeneratedEngine)
            g = GeneratedStep(self.model, self.cfg, engine, problem,
                              lambda step, sym, order: self._qp_function(problem, step, sym,
                                                                         order), "qp")
            self._gen[key] = g
        return g

    def _qp_function(self, problem: ControlProblem, g: GeneratedStep, sym: StepSymbolics,
                     order: tuple[int, ...] | None) -> tuple[ca.Function, str]:
        """The QP data of one support order as a function of the step's inputs."""
        cfg = self.cfg
        sys = problem.system
        part = sys.part
        obj = evaluate_objective(self.model, problem, cfg.k_to, self._pinv.K(part.n_a),
                                 self._pinv.engine, cfg.posture)
        Y_cmd = problem.Y_rate + cfg.kappa * problem.E
        ctx = RowContext(self.model, problem, obj, Y_cmd)
        steps = [row.numeric(ctx) for row in self.rows]
        n_X, n_eq = part.n_a + part.n_u, sys.A.shape[0]
        st = self.structure(part.mode, part.phase, n_X, n_eq, part.n_d, part.n_a, steps)
        H, c, C, h, lb, ub = st.fn(qp_parameters(st.slack, sym, steps, self.rows, ctx, part))
        g.meta = _RowNames.build(self.model, sys, steps, st)
        # the active-bound test's thresholds of the named bounds, computed in the function
        idx = [int(i) for i in g.meta.bound_idx]
        bands = active_bands(lb[idx], ub[idx], ca)
        # the constraints stacked as DAQP takes them (module hybrid_qp.control.solvers.stacked):
        # C' (its transpose, so that the column-major output is C row-major), and the
        # bounds of (w, C w) with the equality rows first: views of these are the QP's data
        m_in = C.shape[0] - n_eq
        upper = ca.vertcat(ub, sym.b, h)
        lower = ca.vertcat(lb, ca.DM.ones(n_eq + m_in) * -STACKED_INF)
        lower_res = ca.vertcat(lb, sym.b, ca.DM.ones(m_in) * -ca.inf)
        outs = [ca.densify(x) for x in (sym.stats, H, c, C.T, upper, lower, lower_res, sym.A,
                                        sym.T_b, bands)]
        if self._condense:  # the condensed QP and its rank check (after the full QP's data)
            cond, ratio = condense_sx(H, c, C[:n_eq, :], sym.b, C[n_eq:, :], h, lb, ub,
                                      st.n_s if st.slack else 0)
            outs += cond + [ratio]
        fn = ca.Function(g.tag("qpc" if self._condense else "qp", order),
                         [sym.qj, sym.R, sym.Y_cmd, sym.dt], outs)
        return fn, (f"QP step of {self.model.description.name} {part.mode}/{part.phase} "
                    f"on legs {list(g.legs)}")

    def generated_qp(self, problem: ControlProblem, copy: bool = True) -> GeneratedQP | None:
        """This step's QP from the compiled step (``engine = "generated"``), or None when
        the step takes the Python path (rows without a symbolic parameter path, a rank
        or support the compiled step hands back: :mod:`~hybrid_qp.control.generated_step`).
        ``copy = False``: the QP's arrays are views of the compiled function's buffers,
        valid until its next call (the control step's own use).
        """
        if not self._generate:
            return None
        t0 = time.perf_counter()
        g = self._generated_step(problem)
        Y_cmd = problem.Y_rate + self.cfg.kappa * problem.E
        out = g(problem.qj, problem.R_world_B, Y_cmd, g.dt_input(problem.dt))
        if out is None:
            return None
        stats, H, c, CT, upper, lower, lower_res, A, T_b, bands = out[:10]
        condensed = None
        if self._condense:
            Hr, fr, Art, up_c, lo_c, w_p, Z, ratio = out[10:]
            r = float(ratio[0, 0])
            if r * r >= RANK_TOL:  # else the full QP (module hybrid_qp.control.solvers.condensed)
                condensed = CondensedQP(Hr, fr[:, 0], Art.T, up_c[:, 0], lo_c[:, 0],
                                        w_p[:, 0], Z, r)
        meta: _RowNames = g.meta
        n_eq = A.shape[0]
        ineq = meta.n_ineq > 0
        if copy:
            H, c, CT, upper, lower, lower_res, A, T_b, bands = (
                x.copy(order="F") for x in (H, c, CT, upper, lower, lower_res, A, T_b, bands))
        held = None if copy else self._views.get(id(out))
        if held is None or held[0] is not out:
            held = (out, StackedQP(H.T, c[:, 0], CT.T, upper[:, 0], lower[:, 0],
                                   lower_res[:, 0], n_eq).problem(ineq))
            if not copy:  # views of the same buffers every call: made once per function
                self._views[id(out)] = held
        prob = refreshed(held[1])
        s = stats[:, 0].tolist()
        extras = {"objective": s[0], "margin": s[2], "Lambda_to": s[1],
                  "null_space_norm": s[3], "null_space_tip_norm": s[5], "tip_rate": s[4]}
        return GeneratedQP(prob, A.shape[1], meta, Y_cmd, A, T_b, extras,
                           g.command, time.perf_counter() - t0, bands, condensed)

    def _step_generated(self, problem: ControlProblem) -> StepResult | None:
        q = self.generated_qp(problem, copy=False)
        if q is None:
            return None
        command, Y_cmd = q.command, q.Y_cmd
        return self._complete(problem, q.problem, q.n_X, q.names.n_s, q.names, Y_cmd,
                              q.build_time, q.A, q.T_b, lambda X: command(X, Y_cmd), q.extras,
                              q.bands, q.condensed, command.body)

    # ------------------------------------------------------------------ solve, command
    def _complete(self, problem: ControlProblem, prob: QPProblem, n_X: int, n_s: int,
                  names: _RowNames, Y_cmd: np.ndarray, build_time: float, A: np.ndarray,
                  T_b: np.ndarray, command, extras: dict[str, float],  # noqa: ANN001
                  bands: np.ndarray | None = None, condensed: CondensedQP | None = None,
                  body: slice | None = None) -> StepResult:
        """Solve the built QP (through ``condensed`` when given) and turn its answer (or the
        fallback's) into the step result."""
        sys = problem.system
        part = sys.part
        key = (part.mode, part.phase)
        warm = self._warm.get(key)
        if warm is not None and warm.shape[0] != prob.P.shape[0]:
            warm = None
        sol = self._solve(prob, warm, condensed)
        fallback = ""
        x = sol.x
        # found => a finite primal residual => a finite x (QPSolver._finish); an injected
        # "nan" fault is found with a NaN x and a NaN residual
        if sol.found and x is not None and math.isfinite(sol.primal_residual):
            status = "solved"
            self._warm[key] = x  # the solver's own array: a direct daqp solve hot-starts on it
            X = x[:n_X]
        else:
            status = f"failed:{sol.status if sol.found else (sol.status or 'failed')}"
            self._warm.pop(key, None)
            fb = self._pinv.step(problem) if self.cfg.fallback == "pinv" else None
            if fb is not None and fb.ok:
                fallback = "pinv"
                X = np.concatenate([fb.x_act, fb.x_unk])
            else:
                fallback = "stop"
                X = np.zeros(n_X)
        slack_max = 0.0
        if not fallback and n_s and x is not None:
            slack_max = max(map(abs, (x[n_X:n_X + n_s] - x[n_X + n_s:]).tolist()))  # finite x
        active: list[str] = []
        if not fallback:
            active = names.active(X, x, prob, bands)
        z, qj_dot = command(X)
        body_twist = T_b @ z[body if body is not None else sys.z_slices.body]
        if fallback == "stop":
            qj_dot[actuated_joint_indices(problem)] = 0.0
            for li in self.model.legs:
                if li.wheel is not None:
                    qj_dot[li.wheel] = 0.0
            body_twist = np.zeros(6)
        eq_residual = float(_max(np.abs(A @ X - prob.b))) if len(X) else 0.0
        return StepResult(x_act=X[:part.n_a], x_unk=X[part.n_a:], z=z, qj_dot=qj_dot,
                          body_twist=body_twist,
                          status=status, solver=self.cfg.solver, fallback=fallback,
                          build_time=build_time, solve_time=sol.solve_time,
                          active=active, eq_residual=eq_residual,
                          extras={**extras, "iterations": sol.iterations,
                                  "solver_status": sol.status, "slack_max": slack_max})


class GeneratedQP(NamedTuple):
    """One step's QP from the compiled step, and what the step result needs of it.

    Attributes:
        problem: The numeric QP (same layout as :meth:`QPController.build`'s).
        n_X: Size of X; names: the bounds' and rows' names.
        Y_cmd: (n_d + n_k,) the commanded rates; A: (n_eq, n_X) of (10); T_b: (6, 6).
        extras: objective, margin, Lambda_to and the null-space step's norms.
        command: ``X, Y_cmd -> (z, qj_dot)``; build_time: [s].
        bands: (k, 2) the active-bound thresholds of the named bounds (``_RowNames.active``).
        condensed: The step's condensed QP (``[solver] condense``; views of the compiled
            function's buffers, valid until its next call), or None: solve ``problem``.
    """

    problem: QPProblem
    n_X: int
    names: _RowNames
    Y_cmd: np.ndarray
    A: np.ndarray
    T_b: np.ndarray
    extras: dict[str, float]
    command: CommandMap
    build_time: float
    bands: np.ndarray
    condensed: CondensedQP | None = None


def active_bands(lb: Any, ub: Any, m: Any = np) -> Any:
    """(k, 2) active-bound thresholds ``(ub - tol max(1, |ub|), lb + tol max(1, |lb|))``,
    ``tol = ACTIVE_TOL``, of bounds ``lb, ub`` (k,): numpy arrays (``m = numpy``) or CasADi
    expressions (``m = casadi``, inside a generated step). ``|b|`` is capped at 1e300, so that
    an infinite bound keeps an infinite threshold, which no finite X reaches, instead of
    ``inf - inf``; a finite bound is unaffected."""
    hi = ub - ACTIVE_TOL * m.fmax(1.0, m.fmin(m.fabs(ub), 1e300))
    lo = lb + ACTIVE_TOL * m.fmax(1.0, m.fmin(m.fabs(lb), 1e300))
    return ca.horzcat(hi, lo) if m is ca else np.column_stack([hi, lo])


@dataclass
class _RowNames:
    """Names of a built QP's bounds and inequality rows, and the active-set test on them.

    Attributes:
        n_ineq, n_s: Inequality rows and slacked quantities.
        bound_idx: (k,) indices into ``w`` of the named (joint) bounds.
        bound_labels: Their names.
        row_names: One per inequality row.
    """

    n_ineq: int
    n_s: int
    bound_idx: np.ndarray
    bound_labels: list[str]
    row_names: list[str]

    def __post_init__(self) -> None:
        i = self.bound_idx
        contiguous = i.size and np.array_equal(i, np.arange(i[0], i[0] + i.size))
        # the named bounds' entries of X: a slice (a view) when they are contiguous
        self._take: slice | np.ndarray = slice(int(i[0]), int(i[0]) + i.size) \
            if contiguous else i

    @classmethod
    def of(cls, built: BuiltQP) -> _RowNames:
        idx = [i for i, nm in enumerate(built.bound_names) if nm]
        G = built.problem.G
        return cls(0 if G is None else G.shape[0], built.n_s, np.array(idx, dtype=int),
                   [built.bound_names[i] for i in idx], list(built.row_names))

    @classmethod
    def build(cls, model: KinematicsModel, sys: PartitionedSystem, steps: Sequence[RowStep],
              st: CasadiQPStructure) -> _RowNames:
        bound_names, row_names = _names(model, sys, steps, st)
        idx = [i for i, nm in enumerate(bound_names) if nm]
        return cls(st.n_ineq, st.n_s, np.array(idx, dtype=int),
                   [bound_names[i] for i in idx], row_names)

    def active(self, X: np.ndarray, x: np.ndarray | None, prob: QPProblem,
               bands: np.ndarray | None = None) -> list[str]:
        """``name:upper`` / ``name:lower`` of the bounds ``X`` sits on (relative tolerance
        :data:`ACTIVE_TOL`: ``X >= ub - tol max(1, |ub|)``, finite bounds only), then the
        inequality rows within ``ACTIVE_TOL`` of their bound. ``bands`` (k, 2): those two
        thresholds of the named bounds, already computed (infinite for an infinite bound)."""
        out: list[str] = []
        if self.bound_idx.size:
            i = self._take
            Xi = X[i]
            if bands is None:
                bands = active_bands(prob.lb[i], prob.ub[i])
            up = Xi >= bands[:, 0]
            hit = up | (Xi <= bands[:, 1])
            if _count(hit):
                for k in hit.nonzero()[0].tolist():
                    out.append(f"{self.bound_labels[k]}:{'upper' if up[k] else 'lower'}")
        if prob.G is not None and prob.h is not None and x is not None:
            st = stacked_of(prob)  # its residual may have evaluated G x at this x already
            Gx = st.rows_at(x) if st is not None else None
            near = (prob.G @ x if Gx is None else Gx) - prob.h > -ACTIVE_TOL
            if _count(near):
                out += [self.row_names[k] for k in near.nonzero()[0].tolist()]
        return out


def _names(model: KinematicsModel, sys: PartitionedSystem, steps: Sequence[RowStep],
           st: CasadiQPStructure) -> tuple[list[str], list[str]]:
    """``(bound name per variable of w ("" for none), inequality row names)``."""
    n_w = st.n_X + 2 * st.n_s
    bound_names = [""] * n_w
    for xi, j in enumerate(sys.joints_of(sys.part.act)):
        bound_names[xi] = model.joint_names[j]
    row_names: list[str] = []
    for s, is_bounds in zip([s for s in steps if not s.layout.inactive], st.is_bounds):
        if is_bounds:
            for col, name in zip(s.layout.columns, s.names):
                bound_names[col] = name
        else:
            row_names += s.names
    return bound_names, row_names


register_formulation("qp", QPController)
