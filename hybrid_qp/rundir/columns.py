"""The time series' columns, declared once: :data:`COLUMNS`, :class:`RunHeader`, records.

Per-joint columns (``q:{joint}``) repeat for every joint of
``KinematicsModel.joint_names``; each run of consecutive per-leg columns
(``contact:{leg}`` ... ``des_y:{leg}``, then ``clearance:{leg}``, ``terrain_z:{leg}``)
repeats, as one block, for every leg; the per-arm columns (``arm_x:{arm}`` ...) repeat, as
one block, for every arm (none for a robot without arms). A new column is one
:class:`Column` line plus the :class:`StepRecord` field it reads. Units are SI and radians.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

__all__ = ["Column", "COLUMNS", "RunHeader", "StepRecord", "describe_columns"]


@dataclass(frozen=True)
class Column:
    """One ``timeseries.csv`` column.

    Attributes:
        name: CSV name; ``{joint}`` / ``{leg}`` in per-joint / per-leg columns.
        field: The :class:`StepRecord` attribute it is written from.
        kind: ``"float"``, ``"int"``, ``"bool"`` (written 1/0) or ``"str"``.
        unit: SI unit, ``"rad"``, ``"-"`` or ``""`` for text.
        doc: Meaning.
        fmt: Format spec of a float (e.g. ``".6f"``).
        index: Component of a vector field (``base[0]``), or None.
        per: ``""``, ``"joint"`` (field indexed by joint), ``"leg"`` (indexed by leg) or
            ``"arm"`` (indexed by arm, ``model.arms`` order).
        required: :func:`load_run` rejects a time series without it.
    """

    name: str
    field: str
    kind: str
    unit: str
    doc: str
    fmt: str = ""
    index: int | None = None
    per: str = ""
    required: bool = False


#: Every column, in file order (the one declaration of the format).
COLUMNS: tuple[Column, ...] = (
    Column("t", "t", "float", "s", "end of the row's control interval", ".4f", required=True),
    Column("mode", "mode", "str", "", "rolling or walking", required=True),
    Column("phase", "phase", "int", "", "-1 rolling; swing leg index 0..L-1; L all feet down",
           required=True),
    Column("base_x", "base", "float", "m", "body origin in the world", ".6f", 0, required=True),
    Column("base_y", "base", "float", "m", "body origin in the world", ".6f", 1, required=True),
    Column("base_z", "base", "float", "m", "body origin in the world", ".6f", 2, required=True),
    Column("roll", "rpy", "float", "rad", "body roll (Rz(yaw) Ry(pitch) Rx(roll))", ".6f", 0,
           required=True),
    Column("pitch", "rpy", "float", "rad", "body pitch", ".6f", 1, required=True),
    Column("yaw", "rpy", "float", "rad", "body yaw", ".6f", 2, required=True),
    Column("q:{joint}", "q", "float", "rad or m", "joint position (model.joint_names order)",
           ".6f", per="joint"),
    Column("contact:{leg}", "contact", "bool", "", "leg-end in stance", per="leg",
           required=True),
    Column("end_x:{leg}", "end", "float", "m", "world leg-end position", ".6f", 0, per="leg",
           required=True),
    Column("end_y:{leg}", "end", "float", "m", "world leg-end position", ".6f", 1, per="leg",
           required=True),
    Column("end_z:{leg}", "end", "float", "m", "world leg-end position", ".6f", 2, per="leg",
           required=True),
    Column("des_x:{leg}", "des", "float", "m", "desired point on the leg's circle", ".6f", 0,
           per="leg"),
    Column("des_y:{leg}", "des", "float", "m", "desired point on the leg's circle", ".6f", 1,
           per="leg"),
    Column("margin", "margin", "float", "-", "min lambda_i of the stance legs (14)", ".6f"),
    Column("Lambda_to", "Lambda_to", "float", "-", "1 - prod lambda_i (16)", ".6f"),
    Column("force_angle", "force_angle", "float", "N rad",
           "min beta_i, force-angle measure (Papadopoulos & Rey)", ".4f"),
    Column("status", "status", "str", "", "solver status of the step"),
    Column("solver", "solver", "str", "", "solver that produced the command"),
    Column("fallback", "fallback", "str", "", "name of the fallback used, empty if none"),
    Column("step_time", "step_time", "float", "s", "wall time of the control step", ".6e"),
    Column("solve_time", "solve_time", "float", "s", "wall time of the solve", ".6e"),
    Column("eq_residual", "eq_residual", "float", "-", "residual of the equality rows (10)",
           ".3e"),
    Column("contact_residual", "contact_residual", "float", "m", "plant contact closure residual",
           ".3e"),
    Column("height_error", "height_error", "float", "m",
           "max |contact z - h| of the carrying contacts", ".3e"),
    Column("max_gap", "max_gap", "float", "m", "largest lift of a stance wheel", ".3e"),
    Column("plant_converged", "plant_converged", "bool", "",
           "plant contact solve converged and the step continuous"),
    Column("limit_violations", "limit_violations", "int", "", "joints beyond a limit this step"),
    Column("limit_worst", "limit_worst", "float", "rad", "worst limit excess this step", ".3e"),
    Column("rate_violations", "rate_violations", "int", "",
           "commanded joints beyond their velocity limit this step (saturated)"),
    Column("rate_worst", "rate_worst", "float", "-",
           "max |commanded rate| / velocity limit over the commanded joints", ".6f"),
    Column("rate_saturated", "rate_saturated", "str", "",
           "space-separated names of the joints saturated this step"),
    Column("jump_m", "jump_m", "float", "m",
           "body translation this step beyond the commanded one (StepResult.body_twist)", ".3e"),
    Column("jump_rad", "jump_rad", "float", "rad",
           "body rotation this step beyond the commanded one (StepResult.body_twist)", ".3e"),
    Column("slack_max", "slack_max", "float", "-",
           "largest |slack| of the QP's soft rows (NaN: the formulation has none)", ".3e"),
    Column("null_space_norm", "null_space_norm", "float", "-",
           "|(I - A# A) X0|, the size of the null-space step (2-norm over X: rad/s, m/s; NaN: "
           "not reported)", ".3e"),
    Column("null_space_tip_norm", "null_space_tip_norm", "float", "-",
           "|X_to|, the tip-over part of the null-space step (margin_rate; NaN: not separate)",
           ".3e"),
    Column("torque:{joint}", "torque", "float", "N m or N",
           "physics plant: actuator torque, mean over the step's substeps (NaN: no actuator, "
           "or the kinematic plant)", ".5f", per="joint"),
    Column("clearance:{leg}", "clearance", "float", "m",
           "leg end (wheel: its disc's lowest point) above the true terrain; < 0 penetrates",
           ".6f", per="leg"),
    Column("terrain_z:{leg}", "terrain_z", "float", "m",
           "true terrain height under the leg end (wheel: under its disc's lowest point)",
           ".6f", per="leg"),
    Column("slip:{leg}", "slip", "float", "m/s",
           "physics plant: tangential speed of the leg's terrain contact (NaN: no contact, "
           "or the kinematic plant)", ".6f", per="leg"),
    Column("normal_force:{leg}", "normal_force", "float", "N",
           "physics plant: terrain normal force on the leg end (NaN: the kinematic plant)",
           ".4f", per="leg"),
    Column("arm_x:{arm}", "arm_end", "float", "m", "world arm-end position", ".6f", 0,
           per="arm"),
    Column("arm_y:{arm}", "arm_end", "float", "m", "world arm-end position", ".6f", 1,
           per="arm"),
    Column("arm_z:{arm}", "arm_end", "float", "m", "world arm-end position", ".6f", 2,
           per="arm"),
    Column("arm_roll:{arm}", "arm_rpy", "float", "rad",
           "world arm-end attitude (Rz(yaw) Ry(pitch) Rx(roll))", ".6f", 0, per="arm"),
    Column("arm_pitch:{arm}", "arm_rpy", "float", "rad", "world arm-end attitude", ".6f", 1,
           per="arm"),
    Column("arm_yaw:{arm}", "arm_rpy", "float", "rad", "world arm-end attitude", ".6f", 2,
           per="arm"),
    Column("arm_err:{arm}", "arm_err", "float", "m",
           "|p_des - p| of the arm end's task (NaN: the arm has no task)", ".3e", per="arm"),
    Column("arm_rot_err:{arm}", "arm_rot_err", "float", "rad",
           "|log3(R_des R^T)| of the arm end's task (NaN: no task)", ".3e", per="arm"),
)

@dataclass(frozen=True)
class RunHeader:
    """What the per-joint, per-leg and per-arm columns expand over."""

    joints: tuple[str, ...]
    legs: tuple[str, ...]
    arms: tuple[str, ...] = ()

    def expand(self) -> list[tuple[Column, str, int | None]]:
        """``(column, csv name, joint or leg index)`` in file order."""
        out: list[tuple[Column, str, int | None]] = []
        k = 0
        while k < len(COLUMNS):
            c = COLUMNS[k]
            if c.per == "joint":
                out += [(c, c.name.format(joint=j), i) for i, j in enumerate(self.joints)]
                k += 1
            elif c.per in ("leg", "arm"):
                block = []
                while k < len(COLUMNS) and COLUMNS[k].per == c.per:
                    block.append(COLUMNS[k])
                    k += 1
                limbs = self.legs if c.per == "leg" else self.arms
                out += [(b, b.name.format(**{c.per: lg}), i) for i, lg in enumerate(limbs)
                        for b in block]
            else:
                out.append((c, c.name, None))
                k += 1
        return out

    def names(self) -> list[str]:
        """The header line."""
        return [name for _, name, _ in self.expand()]


@dataclass
class StepRecord:
    """One row: the state reached at ``t`` and the step taken over ``(t - dt, t]``.

    Shapes: ``n`` joints, ``L`` legs. Units as in :data:`COLUMNS`.
    """

    t: float
    mode: str
    phase: int
    base: Sequence[float]                # (3,) [m]
    rpy: Sequence[float]                 # (3,) [rad]
    q: Sequence[float]                   # (n,)
    contact: Sequence[bool]              # (L,)
    end: Sequence[Sequence[float]]       # (L, 3) [m]
    des: Sequence[Sequence[float]]       # (L, 2) [m]
    margin: float
    Lambda_to: float
    force_angle: float
    status: str
    solver: str
    fallback: str
    step_time: float
    solve_time: float
    eq_residual: float
    contact_residual: float
    height_error: float
    max_gap: float
    plant_converged: bool
    limit_violations: int
    limit_worst: float
    jump_m: float
    jump_rad: float
    slack_max: float
    clearance: Sequence[float]           # (L,) [m]
    terrain_z: Sequence[float]           # (L,) [m]
    # actuator saturation (defaults: a writer that knows no actuators logs none)
    rate_violations: int = field(default=0, kw_only=True)
    rate_worst: float = field(default=0.0, kw_only=True)   # [-]
    rate_saturated: str = field(default="", kw_only=True)  # joint names, space-separated
    null_space_norm: float = field(default=float("nan"), kw_only=True)
    null_space_tip_norm: float = field(default=float("nan"), kw_only=True)
    # a physics plant's measurements (None: not measured, written NaN)
    slip: Sequence[float] | None = field(default=None, kw_only=True)          # (L,) [m/s]
    normal_force: Sequence[float] | None = field(default=None, kw_only=True)  # (L,) [N]
    torque: Sequence[float] | None = field(default=None, kw_only=True)        # (n,) [N m]
    # the arms (m of them; empty for a robot without arms)
    arm_end: Sequence[Sequence[float]] = field(default=(), kw_only=True)      # (m, 3) [m]
    arm_rpy: Sequence[Sequence[float]] = field(default=(), kw_only=True)      # (m, 3) [rad]
    arm_err: Sequence[float] = field(default=(), kw_only=True)                # (m,) [m]
    arm_rot_err: Sequence[float] = field(default=(), kw_only=True)            # (m,) [rad]


def describe_columns() -> str:
    """The column declaration as a Markdown table (``python -m hybrid_qp.rundir``)."""
    lines = ["| column | kind | unit | meaning |", "|---|---|---|---|"]
    lines += [f"| `{c.name}` | {c.kind} | {c.unit} | {c.doc} |" for c in COLUMNS]
    return "\n".join(lines)
