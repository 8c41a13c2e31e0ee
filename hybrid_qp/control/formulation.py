"""Formulation files: one TOML per formulation + solver choice (what users swap).

Layout (every key but ``formulation`` optional; defaults shown) and the range of every
number (``[a, b]`` inclusive, ``(a, b)`` exclusive; a value outside it is rejected naming
the file, the field, the value and the range)::

    name = "qp_qpsolvers_daqp"       # a name (hybrid_qp.config): no separators, '..', NUL
    description = "..."              # optional text, at most 10000 characters
    formulation = "qp"               # "pinv" (the paper's law), "qp", or a registered name
    partitions = "default"           # "default", "paper", "tipover" (<robot>.<name>.
                                     # partitions.toml), or a path to a partitions TOML
                                     # (relative: to this file's directory)
    engine = "pinocchio"             # who evaluates (10) and the tip-over rates
                                     # (hybrid_qp.engine): "pinocchio" (the reference) or
                                     # "generated" (the symbolic twin compiled to C; the
                                     # whole control step is then one compiled function,
                                     # hybrid_qp.control.generated_step)
    [gains]
    kappa = 8.0                      # error feedback gain [1/s], eqs. (18)-(22); [0, 1e3]
    null_space = 1.0                 # k in the null-space step -k (I - A#A) Gamma, eq. (12);
                                     # [0, 1e3] 1/s
    [objective]                      # eq. (17): k_to Lambda_to + dX_act' K_act dX_act
    k_to = 1.0                       # [0, 1e6]
    K_act = 1.0                      # scalar or list (n_a) diagonal in [0, 1e6], or an
                                     # n_a x n_a PSD matrix with entries in [-1e6, 1e6]
    step = "gradient"                # the null-space step X0 (hybrid_qp.control.null_space):
                                     # "gradient" (eq. 13, the paper's) or "margin_rate"
    margin_target = 0.1              # margin_rate: the margin the step restores; [0, 1]
    max_rate = 0.5                   # margin_rate: cap on |X_to| [rad/s or m/s]; (0, 100]
    posture = "mid_range"            # the posture reference X_act_ref of (17):
                                     # "mid_range" (default) or "q0" (the robot's q0;
                                     # hybrid_qp.control.objective)
    [pinv]
    damping = 0.0                    # damped pseudo-inverse A'(AA' + mu^2 I)^-1 [same units
                                     # as A]; [0, 100]
    unknown_estimate = "previous"    # eq. (19)-(20): X_unk(t-1) (paper) or "current"
    [qp]
    weight = 1.0                     # W = weight * I in 1/2 |X - X0|_W^2; (0, 1e6]
    desired_slack = true             # L1-penalised slack on the desired quantities only
    slack_weight = 1e3               # rho: exact penalty while rho > the row multipliers;
                                     # (0, 1e6]
    slack_scale = 1.0                # s_ref: the quadratic slack weight is rho / s_ref, so
                                     # each slack's cost has its unconstrained minimum at
                                     # -s_ref (hybrid_qp.control.qp, "Scaling");
                                     # [1e-3, 1e3] rad/s or m/s
    free_bound = 100.0               # |w_i| <= free_bound for otherwise free variables;
                                     # [1, 1e6] rad/s or m/s
    # the constraint rows, as switches (a fixed set, in this order):
    velocity_limits = true           # |X_act| <= velocity limit, and each unknown wheel
                                     # rolling rate |end.vx| <= r * the wheel's limit
    position_limits = true           # q + dt X_act within [lower + margin, upper - margin]
    passive_limits = true            # unknown passive joints kept in their limits too
    tip_over = true                  # linearised lambda_i(t + dt) >= lambda_min
    lambda_min = 0.02                # [-1, 1]
    tip_recovery = 2.0               # [1/s] an edge below lambda_min recovers at this rate;
                                     # [0, 1e3]
    limit_margin = 0.0               # [rad or m]; [0, 1]
    [solver]
    name = "qpsolvers:daqp"          # see hybrid_qp.control.solvers.available_solvers()
    fallback = "pinv"                # "pinv" or "stop" when the QP fails
    primal_tol = 1e-6                # a solve is "found" when its primal residual is below;
                                     # [1e-14, 0.1]
    condense = false                 # solve the equality-eliminated QP (w = w_p + Z xi,
                                     # hybrid_qp.control.condensed); only with
                                     # engine = "generated" and name = "direct:daqp"
    [solver.options]                 # passed to the backend untouched

The constraint rows can instead be listed, by kind, with their options (then none of the
switches above may be given)::

    [[qp.rows]]
    kind = "joint_velocity"          # see hybrid_qp.control.rows.row_kinds()
    joints = "actuated"
    [[qp.rows]]
    kind = "joint_position"
    joints = "actuated"
    margin = 0.0
    [[qp.rows]]
    kind = "tip_over"
    lambda_min = 0.02
    recovery = 2.0

The switches map onto exactly these rows: ``velocity_limits`` -> ``joint_velocity``
(actuated) + ``joint_velocity`` (wheel), ``position_limits`` -> ``joint_position``
(actuated, ``margin = limit_margin``), ``passive_limits`` -> ``joint_velocity`` +
``joint_position`` (passive), ``tip_over`` -> ``tip_over`` (``lambda_min``,
``recovery = tip_recovery``). ``qp.rows = []`` lists no row.
The rows' options have their ranges in their modules (:mod:`hybrid_qp.control.rows`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_qp.config import Fields, is_path_spec, read_toml, resolve_named_file, resolve_relative
from hybrid_qp.control.base import formulation_names
from hybrid_qp.control.null_space import NULL_SPACE_STEPS
from hybrid_qp.control.objective import POSTURES
from hybrid_qp.control.rows import (
    MAX_LIMIT_MARGIN,
    MAX_RECOVERY,
    ConstraintRow,
    JointPositionRow,
    JointVelocityRow,
    TipOverRow,
    row_from_table,
)
from hybrid_qp.engine import ENGINES
from hybrid_qp.exceptions import FormulationError
from hybrid_qp.shipped import FORMULATIONS_DIR

__all__ = [
    "FormulationConfig",
    "QPConfig",
    "load_formulation",
    "parse_formulation",
    "formulation_path",
    "FORMULATIONS_DIR",
    "ROW_SWITCHES",
    "MAX_DAMPING",
    "MAX_FREE_BOUND",
    "MAX_PRIMAL_TOL",
    "MAX_RATE_GAIN",
    "MAX_WEIGHT",
    "MIN_FREE_BOUND",
    "MIN_PRIMAL_TOL",
    "MIN_SLACK_SCALE",
    "MAX_SLACK_SCALE",
    "PARTITION_NAMES",
]

MAX_RATE_GAIN = 1e3
"""Largest feedback and null-space gain [1/s]."""
MAX_WEIGHT = 1e6
"""Largest objective or QP weight (``k_to``, ``K_act``, ``weight``, ``slack_weight``)."""
MAX_DAMPING = 100.0
"""Largest pseudo-inverse damping ``mu`` [units of A]."""
MIN_FREE_BOUND, MAX_FREE_BOUND = 1.0, 1e6
"""Range of ``qp.free_bound`` [rad/s or m/s]: below a joint's speed every step would fail."""
MIN_SLACK_SCALE, MAX_SLACK_SCALE = 1e-3, 1e3
"""Range of ``qp.slack_scale`` [rad/s or m/s]."""
MIN_PRIMAL_TOL, MAX_PRIMAL_TOL = 1e-14, 1e-1
"""Range of ``solver.primal_tol``."""
PARTITION_NAMES = ("default", "paper", "tipover")
"""The shipped partitions a formulation names without a path."""

#: The ``[qp]`` switches that stand for constraint rows (module docstring).
ROW_SWITCHES = ("position_limits", "velocity_limits", "passive_limits", "tip_over",
                "lambda_min", "tip_recovery", "limit_margin")


@dataclass(frozen=True)
class QPConfig:
    """The QP formulation's options (see the module docstring).

    ``rows`` is the listed rows (``[[qp.rows]]``), or None when the switches say which rows
    the QP has (:meth:`constraint_rows`); the two are exclusive.
    """

    weight: float = 1.0
    desired_slack: bool = True
    slack_weight: float = 1e3
    slack_scale: float = 1.0
    position_limits: bool = True
    velocity_limits: bool = True
    passive_limits: bool = True
    tip_over: bool = True
    lambda_min: float = 0.02
    tip_recovery: float = 2.0
    limit_margin: float = 0.0
    free_bound: float = 100.0
    rows: tuple[ConstraintRow, ...] | None = None

    def __post_init__(self) -> None:
        if self.rows is not None:
            default = QPConfig()
            for key in ROW_SWITCHES:
                if getattr(self, key) != getattr(default, key):
                    raise FormulationError("a row switch cannot be combined with listed rows "
                                           "(qp.rows): list the row instead", "<QPConfig>",
                                           f"qp.{key}", getattr(self, key))

    def constraint_rows(self) -> tuple[ConstraintRow, ...]:
        """The QP's rows in stacking order: the listed ones, or those the switches name."""
        if self.rows is not None:
            return self.rows
        rows: list[ConstraintRow] = []
        if self.velocity_limits:
            rows += [JointVelocityRow("actuated"), JointVelocityRow("wheel")]
        if self.position_limits:
            rows.append(JointPositionRow("actuated", self.limit_margin))
        if self.passive_limits:
            rows += [JointVelocityRow("passive"), JointPositionRow("passive", self.limit_margin)]
        if self.tip_over:
            rows.append(TipOverRow(self.lambda_min, self.tip_recovery))
        return tuple(rows)


@dataclass(frozen=True)
class FormulationConfig:
    """A validated formulation file."""

    name: str
    kind: str
    partitions: str = "default"
    engine: str = "pinocchio"
    kappa: float = 8.0
    null_space_gain: float = 1.0
    k_to: float = 1.0
    K_act: Any = 1.0
    null_space_step: str = "gradient"
    margin_target: float = 0.1
    null_space_max_rate: float = 0.5
    posture: str = "mid_range"
    damping: float = 0.0
    unknown_estimate: str = "previous"
    qp: QPConfig = field(default_factory=QPConfig)
    solver: str = "qpsolvers:daqp"
    solver_options: dict[str, Any] = field(default_factory=dict)
    primal_tol: float = 1e-6
    fallback: str = "pinv"
    condense: bool = False
    source: str = "<dict>"

    @property
    def solver_label(self) -> str:
        """The solver a run reports: the backend name for ``qp``, else the formulation kind."""
        return self.solver if self.kind == "qp" else self.kind

    def K_matrix(self, n_a: int) -> np.ndarray:
        """``K_act`` as an (n_a, n_a) matrix, validated against the model's n_a."""
        K = self.K_act
        if isinstance(K, (int, float)):
            return float(K) * np.eye(n_a)
        arr = np.asarray(K, dtype=float)
        if arr.ndim == 1:
            if arr.shape[0] != n_a:
                raise FormulationError(f"K_act has {arr.shape[0]} entries, the partition has "
                                       f"n_a = {n_a} actuated joints", self.source,
                                       "objective.K_act", K)
            return np.diag(arr)
        if arr.shape != (n_a, n_a):
            raise FormulationError(f"K_act is {arr.shape[0]}x{arr.shape[1]}, expected "
                                   f"{n_a}x{n_a}", self.source, "objective.K_act", K)
        if np.any(np.linalg.eigvalsh(0.5 * (arr + arr.T)) < -1e-12):
            raise FormulationError("K_act must be positive semi-definite", self.source,
                                   "objective.K_act", K)
        return arr


def parse_formulation(data: dict[str, Any], source: str | Path = "<dict>",
                      check_solver: bool = True) -> FormulationConfig:
    """Validate a formulation table.

    Raises:
        FormulationError: naming the file and the field (unknown formulation, solver or
            row kind, negative weights or gains, malformed K_act, a row switch given with
            ``qp.rows``, unknown keys, ...).
    """
    f = Fields(data, source, "", FormulationError)
    name = f.name("name", Path(str(source)).stem)
    f.text("description")
    kind = f.str("formulation", choices=formulation_names())
    partitions = _partitions_spec(f, Path(str(source)).parent if str(source) != "<dict>"
                                  else None)
    engine = f.str("engine", "pinocchio", choices=ENGINES)
    g = f.table("gains", {})
    kappa = g.float("kappa", 8.0, min=0.0, max=MAX_RATE_GAIN, unit="1/s")
    k_ns = g.float("null_space", 1.0, min=0.0, max=MAX_RATE_GAIN, unit="1/s")
    g.check_unknown(["kappa", "null_space"])
    o = f.table("objective", {})
    k_to = o.float("k_to", 1.0, min=0.0, max=MAX_WEIGHT)
    K_raw = o.data.get("K_act", 1.0)
    if isinstance(K_raw, bool) or not isinstance(K_raw, (int, float, list)):
        raise o.fail("K_act", f"expected a number, a list or a matrix, got {K_raw!r}", K_raw)
    if isinstance(K_raw, (int, float)):
        K_act: Any = o.float("K_act", 1.0, min=0.0, max=MAX_WEIGHT)
    elif K_raw and isinstance(K_raw[0], list):
        n = len(K_raw)
        K_act = tuple(tuple(r) for r in o.matrix("K_act", (n, n), min=-MAX_WEIGHT,
                                                 max=MAX_WEIGHT))
    else:
        K_act = tuple(o.vector("K_act", min=0.0, max=MAX_WEIGHT))
    ns_step = o.str("step", "gradient", choices=NULL_SPACE_STEPS)
    margin_target = o.float("margin_target", 0.1, min=0.0, max=1.0)
    max_rate = o.float("max_rate", 0.5, min=0.0, strict_min=True, max=100.0,
                       unit="rad/s or m/s")
    posture = o.str("posture", "mid_range", choices=POSTURES)
    o.check_unknown(["k_to", "K_act", "step", "margin_target", "max_rate", "posture"])
    p = f.table("pinv", {})
    damping = p.float("damping", 0.0, min=0.0, max=MAX_DAMPING)
    unk = p.str("unknown_estimate", "previous", choices=("previous", "current"))
    p.check_unknown(["damping", "unknown_estimate"])
    q = f.table("qp", {})
    rows = None
    if q.has("rows"):
        for key in ROW_SWITCHES:
            if q.has(key):
                raise q.fail(key, "a row switch cannot be combined with qp.rows: list the row "
                             "in qp.rows instead", q.data[key])
        rows = tuple(row_from_table(r) for r in q.tables("rows"))
    qp = QPConfig(
        weight=q.float("weight", 1.0, min=0.0, strict_min=True, max=MAX_WEIGHT),
        desired_slack=q.bool("desired_slack", True),
        slack_weight=q.float("slack_weight", 1e3, min=0.0, strict_min=True, max=MAX_WEIGHT),
        slack_scale=q.float("slack_scale", 1.0, min=MIN_SLACK_SCALE, max=MAX_SLACK_SCALE,
                            unit="rad/s or m/s"),
        position_limits=q.bool("position_limits", True),
        velocity_limits=q.bool("velocity_limits", True),
        passive_limits=q.bool("passive_limits", True),
        tip_over=q.bool("tip_over", True),
        lambda_min=q.float("lambda_min", 0.02, min=-1.0, max=1.0),
        tip_recovery=q.float("tip_recovery", 2.0, min=0.0, max=MAX_RECOVERY, unit="1/s"),
        limit_margin=q.float("limit_margin", 0.0, min=0.0, max=MAX_LIMIT_MARGIN,
                             unit="rad or m"),
        free_bound=q.float("free_bound", 100.0, min=MIN_FREE_BOUND, max=MAX_FREE_BOUND,
                           unit="rad/s or m/s"),
        rows=rows)
    q.check_unknown(["weight", "desired_slack", "slack_weight", "slack_scale",
                     "free_bound", "rows", *ROW_SWITCHES])
    s = f.table("solver", {})
    solver = s.str("name", "qpsolvers:daqp")
    fallback = s.str("fallback", "pinv", choices=("pinv", "stop"))
    primal_tol = s.float("primal_tol", 1e-6, min=MIN_PRIMAL_TOL, max=MAX_PRIMAL_TOL)
    options = s.table("options", {}).data
    condense = s.bool("condense", False)
    s.check_unknown(["name", "fallback", "options", "primal_tol", "condense"])
    if condense and (kind != "qp" or engine != "generated" or solver != "direct:daqp"):
        raise s.fail("condense", "the condensed QP needs formulation = \"qp\", engine = "
                     f"\"generated\" and solver name \"direct:daqp\" (got {kind!r}, "
                     f"{engine!r}, {solver!r})", condense)
    if kind == "qp" and check_solver:
        from hybrid_qp.control.solvers import available_solvers

        avail = available_solvers()
        if solver not in avail:
            raise s.fail("name", f"unknown or uninstalled solver {solver!r}; available: "
                         + ", ".join(avail), solver)
    f.check_unknown(["name", "formulation", "partitions", "engine", "gains", "objective", "pinv",
                     "qp", "solver", "description"])
    return FormulationConfig(name=name, kind=kind, partitions=partitions, engine=engine,
                             kappa=kappa,
                             null_space_gain=k_ns, k_to=k_to, K_act=K_act,
                             null_space_step=ns_step, margin_target=margin_target,
                             null_space_max_rate=max_rate, posture=posture,
                             damping=damping,
                             unknown_estimate=unk, qp=qp, solver=solver,
                             solver_options=dict(options), primal_tol=primal_tol,
                             fallback=fallback, condense=condense, source=str(source))


def _partitions_spec(f: Fields, base_dir: Path | None) -> str:
    """``partitions``: a shipped name, or a path made absolute against ``base_dir``."""
    spec = f.file_path("partitions", "default")
    if spec in PARTITION_NAMES:
        return spec
    if not is_path_spec(spec):
        raise f.fail("partitions", f"expected {' or '.join(map(repr, PARTITION_NAMES))} or a "
                     f"path to a partitions .toml file, got {spec!r}", spec)
    return resolve_relative(spec, base_dir)


def formulation_path(name_or_path: str | Path) -> Path:
    """Resolve ``paper_pinv`` (a file in ``formulations/``) or a path."""
    have = sorted(x.stem for x in FORMULATIONS_DIR.glob("*.toml"))
    return resolve_named_file(name_or_path, [FORMULATIONS_DIR], "formulation", have,
                              FormulationError)


def load_formulation(name_or_path: str | Path) -> FormulationConfig:
    """Load a formulation by name (``formulations/<name>.toml``) or path."""
    path = formulation_path(name_or_path)
    return parse_formulation(read_toml(path, FormulationError), path)
