"""Scenario files: robot, path, terrain, gait, mode switching, faults, duration.

Layout (``benchmarks/scenarios/*.toml``) and the range of every field (``[a, b]``
inclusive, ``(a, b)`` exclusive; a value outside is rejected naming the file, the field, the
value and the range)::

    name = "paper_circle"     # a name (hybrid_qp.config): no separators, '..' or NUL
    description = "..."       # optional text, at most 10000 characters
    robot = "silo4"           # a shipped robot or a path (relative: to this file)
    duration = 400.0          # [s], a whole multiple of dt (1e-9 relative), >= 1 step,
                              # at most MAX_STEPS = 1e7 steps (planned_steps)
    dt = 0.01                 # control period [s], [1e-5, 1]
    initial_mode = "rolling"  # "rolling" | "walking" (default: rolling for a robot whose
                              # legs all end in wheels, else walking; a robot with a
                              # point foot asked to roll is an error)
    [path]       kind = "circle" | "line" | "polyline" | "figure_eight" (keys and ranges
                 per kind: sim/path.py)
    [terrain]    kind = "flat" | "bumps" | "annulus_bumps" | "grid" (registered kinds:
                 sim/terrain/config.py, whose modules give their ranges), map_error
    [gait]       cycle (0, 600] s, shift_fraction [0, 0.9], com_shift [0, 1],
                 swing_height [0, 1] m (least apex height above each end, 0.03),
                 order (legs of the robot), lift_margin [-1, 1], max_wait [0, 600] s,
                 wait_boost [0, 2], clearance [0, 1] m (apex above the map under the
                 step, 0.04), foot_speed (0, 10] m/s (peak, 0.3), max_step (0, 5] m
                 (0.2), descent_speed (0, 10] m/s (0.05), max_descent [0, 1] m (0.08),
                 target = "body" | "com" (what the shift phases move to the support
                 target; "com": the CoM at q0, for a robot whose CoM is off its body
                 origin; default "body"):
                 see hybrid_qp/sim/gait.py and hybrid_qp/sim/swing.py
                 (stability-gated lift-off); order defaults to the robot file's
                 gait_order (robot/description.py), else to the wave gait of the
                 nominal footholds (sim/gait.py wave_order); com_shift to the robot
                 file's com_shift, else to default_com_shift of the nominal footholds
                 (sim/gait.py: 0.3 for a rectangle of four feet)
    [switching]  criterion = "support_plane" | "body" | "lookahead", a [0, (pi/2)^2]
                 rad^2, eps [0, a] rad^2 (or a_deg, eps_deg in [0, 90] deg: a =
                 radians(a_deg)^2), lookahead [0, 100] m, lookahead_threshold [0, 10] m,
                 enabled (default: true for a robot whose legs all end in wheels;
                 true for a robot that cannot roll is an error)
    [reference]  k_lat [0, 1e3] 1/m, body_height (0, 10] m (absent: the robot file's
                 body_height, else its nominal height at q0), max_heading_error
                 [0, pi/2] rad (0.1; the wheel heading error fed back,
                 hybrid_qp.sim.reference), stance_point = "leg_end" | "contact"
                 (where a stance wheel's rows act while walking: hybrid_qp/sim/stance_point.py)
    [faults]     imu_noise_deg [0, 45] deg, wheel_slip [0, 1) (fraction of rotation lost),
                 wheel_slip_noise [0, 1], seed [0, 2^32 - 1],
                 [faults.stuck_joint] joint = "leg2/knee" (a joint of the robot),
                 start, end [0, 1e7] s (end >= start),
                 [faults.solver] rate [0, 1] (probability per step), kind = "fail" |
                 "nan" | "max_iter", seed [0, 2^32 - 1] (accepted; the draws use the
                 generator of faults.seed)
    [validity]   overrides of hybrid_qp.validity.ValidityThresholds: penetration_m,
                 hover_m [0, 1] m, jump_m [0, 10] m, jump_deg [0, 180] deg,
                 discontinuity_m (0, 10] m, discontinuity_deg (0, 180] deg,
                 degraded_fallback_fraction [0, 1], rate_violations, limit_violations,
                 tip_over_events [0, 1e7] steps / events, arm_end_error_m [0, 10] m
    [arm_task.<arm>]  kind = "hold" | "line", position [m] and rpy_deg [deg] in W
                 (default: the start pose), velocity [m/s] ("line"): hybrid_qp/sim/arm_task.py
    [plant]      kind = "kinematic" (default: hybrid_qp.sim.plant) | "mujoco"
                 (hybrid_qp.sim.mujoco); with "mujoco" any option of MujocoOptions but
                 extent: substep, kp, kv, wheel_kv, lock_kp, lock_kv, passive_stiffness,
                 passive_damping, torque_limit, armature, friction, solref, solimp,
                 settle_time, force_threshold, hfield_resolution, wheel_half_width,
                 foot_radius (ranges: hybrid_qp/sim/mujoco/options.py)

The robot is loaded with the scenario, so an unknown robot, a gait order naming a leg it
does not have or an unknown stuck joint is reported against this file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_qp.config import (
    MAX_SEED,
    Fields,
    bare_message,
    check_name,
    is_path_spec,
    read_toml,
    resolve_named_file,
    resolve_relative,
)
from hybrid_qp.control.base import FAULT_KINDS
from hybrid_qp.exceptions import ConfigError, ScenarioError
from hybrid_qp.robot.description import RobotDescription, load_description, read_gait_order
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.shipped import SCENARIO_DIRS, SCENARIOS_DIR, shipped_names
from hybrid_qp.sim.arm_task import ArmTask, parse_arm_tasks
from hybrid_qp.sim.gait import GaitConfig, SwitchConfig, default_com_shift, wave_order
from hybrid_qp.sim.mujoco.options import PlantConfig, plant_from_table
from hybrid_qp.sim.path import Path as ReferencePath
from hybrid_qp.sim.path import path_from_config
from hybrid_qp.sim.stance_point import STANCE_POINTS
from hybrid_qp.sim.terrain import TerrainMaps, terrain_maps_from_config
from hybrid_qp.validity import ValidityThresholds

__all__ = ["Scenario", "FaultConfig", "load_scenario", "load_scenario_robot", "parse_scenario",
           "planned_steps",
           "scenario_path", "SCENARIOS_DIR", "MAX_CYCLE", "MAX_STEPS", "MAX_TIME", "MIN_DT",
           "MAX_DT"]

MAX_SWITCH_ANGLE_DEG = 90.0
"""Largest ``switching.a_deg`` / ``eps_deg`` [deg]: a body tilt beyond 90 deg is not a tilt."""
MIN_DT, MAX_DT = 1e-5, 1.0
"""Range of the control period ``dt`` [s]."""
MAX_STEPS = 10**7
"""Most control steps a run may plan (its rows are kept in memory by the metrics)."""
MAX_TIME = 1e7
"""Largest time [s] a fault window may name (MAX_STEPS steps of the largest dt)."""
MAX_CYCLE = 600.0
"""Longest gait cycle and lift-off wait [s]."""
DURATION_TOLERANCE = 1e-9
"""Relative tolerance of ``duration / dt`` to a whole number of steps."""


@dataclass(frozen=True)
class FaultConfig:
    """Injected faults (all off by default)."""

    imu_noise: float = 0.0            # std of roll/pitch noise [rad]
    wheel_slip: float = 0.0           # fraction of commanded wheel rotation lost
    wheel_slip_noise: float = 0.0     # std of the per-step slip fraction
    stuck_joint: str | None = None    # "<limb>/<joint>"
    stuck_start: float = 0.0
    stuck_end: float = 0.0
    solver_rate: float = 0.0          # probability per step of an injected solver fault
    solver_kind: str = "fail"         # fail | nan | max_iter
    seed: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    robot: str
    duration: float
    dt: float
    path: ReferencePath
    terrain: TerrainMaps
    terrain_spec: dict[str, Any]
    gait: GaitConfig
    switching: SwitchConfig
    faults: FaultConfig = field(default_factory=FaultConfig)
    k_lat: float = 5.0
    body_height: float | None = None
    max_heading_error: float = 0.1
    stance_point: str = "leg_end"
    source: str = "<dict>"
    validity: ValidityThresholds = field(default_factory=ValidityThresholds)
    plant: PlantConfig = field(default_factory=PlantConfig)
    arm_tasks: tuple[ArmTask, ...] = ()


def planned_steps(duration: float, dt: float, source: str | Path, field: str) -> int:
    """The number of control steps of a run of ``duration`` [s] at period ``dt`` [s].

    ``duration`` must be a finite number > 0, a whole multiple of ``dt`` (within
    :data:`DURATION_TOLERANCE` relative), at least one step and at most :data:`MAX_STEPS`.

    Args:
        duration: The run's duration [s] (from a file or the command line).
        dt: The control period [s] (already validated).
        source, field: Where ``duration`` came from, for the message (``"<cli>"``,
            ``"--duration"`` for the command line).

    Raises:
        ScenarioError: naming ``source``, ``field``, the value and the accepted range.
    """
    def fail(message: str) -> ScenarioError:
        return ScenarioError(message, source, field, duration)

    if isinstance(duration, bool) or not isinstance(duration, (int, float)):
        raise fail(f"expected a number [s], got {duration!r}")
    duration = float(duration)
    if not math.isfinite(duration):
        raise fail(f"must be finite, got {duration!r}")
    if duration <= 0.0:
        raise fail(f"must be > 0, got {duration!r} (a whole multiple of dt = {dt!r} s, "
                   f"1 to {MAX_STEPS} steps)")
    ratio = duration / dt
    if ratio > MAX_STEPS + 0.5:
        raise fail(f"plans more than {MAX_STEPS} steps of dt = {dt!r} s, got {duration!r} "
                   f"(range [{dt!r}, {MAX_STEPS * dt!r}] s)")
    n = round(ratio)
    if n < 1:
        raise fail(f"must be at least one control period dt = {dt!r} s, got {duration!r}")
    if abs(ratio - n) > DURATION_TOLERANCE * n:
        lo, hi = math.floor(ratio), math.ceil(ratio)
        raise fail(f"must be a whole multiple of dt = {dt!r} s, got {duration!r} "
                   f"({ratio:.6g} steps; e.g. {max(lo, 1) * dt:.10g} or {hi * dt:.10g})")
    return n


def parse_scenario(data: dict[str, Any], source: str | Path = "<dict>") -> Scenario:
    """Validate a scenario table (ranges in the module docstring).

    Raises:
        ScenarioError / TerrainError: naming the file, the field, the value and the range.
    """
    f = Fields(data, source, "", ScenarioError)
    in_file = str(source) != "<dict>"
    base_dir = Path(str(source)).parent if in_file else Path(".")
    name = f.name("name", Path(str(source)).stem)
    f.text("description")
    robot = _robot_spec(f, base_dir if in_file else None)
    desc = load_scenario_robot(robot, f.source)
    dt = f.float("dt", 0.01, min=MIN_DT, max=MAX_DT, unit="s")
    duration = f.float("duration")
    planned_steps(duration, dt, f.source, "duration")
    initial = f.str("initial_mode", "rolling" if desc.can_roll else "walking",
                    choices=("rolling", "walking"))
    if initial == "rolling" and not desc.can_roll:
        raise f.fail("initial_mode", f"robot {desc.name!r} has legs without wheels ("
                     + ", ".join(lb.name for lb in desc.legs if lb.end.kind not in
                                 ("wheel", "lockable_wheel"))
                     + "): it cannot roll; use initial_mode = \"walking\"", initial)
    path = path_from_config(f.table("path", {"kind": "circle"}))
    tf = f.table("terrain", {"kind": "flat"})
    maps = terrain_maps_from_config(tf, base_dir)
    g = f.table("gait", {})
    legs = [lb.name for lb in desc.legs]
    feet = _nominal_feet(desc)
    order = read_gait_order(g, "order", desc.gait_order or wave_order(feet), legs)
    gait = GaitConfig(order=order,
                      cycle=g.float("cycle", 3.5, min=0.0, strict_min=True, max=MAX_CYCLE,
                                    unit="s"),
                      shift_fraction=g.float("shift_fraction", 0.5, min=0.0, max=0.9),
                      com_shift=g.float("com_shift", desc.com_shift if desc.com_shift is not None
                                        else default_com_shift(feet, order),
                                        min=0.0, max=1.0),
                      swing_height=g.float("swing_height", 0.03, min=0.0, max=1.0, unit="m"),
                      lift_margin=g.float("lift_margin", 0.05, min=-1.0, max=1.0),
                      max_wait=g.float("max_wait", 1.75, min=0.0, max=MAX_CYCLE, unit="s"),
                      wait_boost=g.float("wait_boost", 0.8, min=0.0, max=2.0),
                      clearance=g.float("clearance", 0.04, min=0.0, max=1.0, unit="m"),
                      foot_speed=g.float("foot_speed", 0.3, min=0.0, strict_min=True,
                                         max=10.0, unit="m/s"),
                      max_step=g.float("max_step", 0.2, min=0.0, strict_min=True, max=5.0,
                                       unit="m"),
                      descent_speed=g.float("descent_speed", 0.05, min=0.0, strict_min=True,
                                            max=10.0, unit="m/s"),
                      max_descent=g.float("max_descent", 0.08, min=0.0, max=1.0, unit="m"),
                      com_offset=_com_offset(desc, g.str("target", "body",
                                                         choices=GAIT_TARGETS)))
    g.check_unknown(["order", "cycle", "shift_fraction", "com_shift", "swing_height",
                     "lift_margin", "max_wait", "wait_boost", "clearance", "foot_speed",
                     "max_step", "descent_speed", "max_descent", "target"])
    s = f.table("switching", {})
    max_a = math.radians(MAX_SWITCH_ANGLE_DEG) ** 2
    if s.has("a_deg"):
        a = math.radians(s.float("a_deg", min=0.0, max=MAX_SWITCH_ANGLE_DEG, unit="deg")) ** 2
    else:
        a = s.float("a", math.radians(4.0) ** 2, min=0.0, max=max_a, unit="rad^2")
    if s.has("eps_deg"):
        eps = math.radians(s.float("eps_deg", min=0.0, max=MAX_SWITCH_ANGLE_DEG,
                                   unit="deg")) ** 2
    else:
        eps = s.float("eps", 0.3 * a, min=0.0, max=max_a, unit="rad^2")
    if eps > a:
        raise s.fail("eps", f"the hysteresis half-width eps = {eps!r} exceeds a = {a!r}: "
                     "walking could never end", eps)
    switching = SwitchConfig(a=a, eps=eps,
                             criterion=s.str("criterion", "support_plane",
                                             choices=("support_plane", "body", "lookahead")),
                             lookahead=s.float("lookahead", 0.6, min=0.0, max=100.0, unit="m"),
                             lookahead_threshold=s.float("lookahead_threshold", 0.04, min=0.0,
                                                         max=10.0, unit="m"),
                             enabled=s.bool("enabled", desc.can_roll),
                             initial_mode=initial)
    if switching.enabled and not desc.can_roll:
        raise s.fail("enabled", f"robot {desc.name!r} has legs without wheels: it cannot "
                     "switch to rolling; set enabled = false (the default for it)", True)
    s.check_unknown(["a", "eps", "a_deg", "eps_deg", "criterion", "lookahead",
                     "lookahead_threshold", "enabled"])
    r = f.table("reference", {})
    k_lat = r.float("k_lat", 5.0, min=0.0, max=1e3, unit="1/m")
    bh = (r.float("body_height", min=0.0, strict_min=True, max=10.0, unit="m")
          if r.has("body_height") else desc.body_height)
    max_heading = r.float("max_heading_error", 0.1, min=0.0, max=math.pi / 2, unit="rad")
    stance_point = r.str("stance_point", "leg_end", choices=STANCE_POINTS)
    r.check_unknown(["k_lat", "body_height", "max_heading_error", "stance_point"])
    faults = _faults(f.table("faults", {}), desc)
    validity = _validity(f.table("validity", {}))
    plant = plant_from_table(f.table("plant", {}))
    arm_tasks = parse_arm_tasks(f.table("arm_task", {}), desc)
    if plant.kind == "mujoco" and (faults.wheel_slip > 0.0 or faults.wheel_slip_noise > 0.0):
        raise ScenarioError("the MuJoCo plant's wheels slip by physics: the wheel-slip fault "
                            "applies to the kinematic plant only", source,
                            "faults.wheel_slip", faults.wheel_slip)
    f.check_unknown(["name", "robot", "duration", "dt", "initial_mode", "path", "terrain",
                     "gait", "switching", "reference", "faults", "validity", "description",
                     "plant", "arm_task"])
    return Scenario(name=name, robot=robot, duration=duration, dt=dt, path=path, terrain=maps,
                    terrain_spec=dict(tf.data), gait=gait, switching=switching, faults=faults,
                    k_lat=k_lat, body_height=bh, max_heading_error=max_heading,
                    stance_point=stance_point, source=str(source), validity=validity,
                    plant=plant, arm_tasks=arm_tasks)


GAIT_TARGETS = ("body", "com")
"""``[gait] target``: what the shift phases put at the support target, the body origin or
the CoM (:class:`hybrid_qp.sim.gait.GaitConfig` ``com_offset``)."""


def _com_offset(desc: RobotDescription, target: str) -> tuple[float, float]:
    """``(x, y)`` [m] of the CoM in B at q0 for ``target = "com"``, else ``(0, 0)``."""
    if target == "body":
        return (0.0, 0.0)
    m = KinematicsModel(desc)
    c = m.com(m.q0)
    return (float(c[0]), float(c[1]))


def _nominal_feet(desc: RobotDescription) -> dict[str, np.ndarray]:
    """Every leg's end position (3,) in B [m] at q0 (the geometry the gait defaults come
    from)."""
    m = KinematicsModel(desc)
    return {li.limb.name: m.T_B_E(m.limbs.index(li), m.q0).translation.copy()
            for li in m.legs}


def _validity(v: Fields) -> ValidityThresholds:
    """The ``[validity]`` table: overrides of :class:`~hybrid_qp.validity.ValidityThresholds`
    (ranges in the module docstring; angles in degrees)."""
    d = ValidityThresholds()
    out = ValidityThresholds(
        penetration_m=v.float("penetration_m", d.penetration_m, min=0.0, max=1.0, unit="m"),
        hover_m=v.float("hover_m", d.hover_m, min=0.0, max=1.0, unit="m"),
        jump_m=v.float("jump_m", d.jump_m, min=0.0, max=10.0, unit="m"),
        jump_rad=math.radians(v.float("jump_deg", math.degrees(d.jump_rad), min=0.0,
                                      max=180.0, unit="deg")),
        discontinuity_m=v.float("discontinuity_m", d.discontinuity_m, min=0.0,
                                strict_min=True, max=10.0, unit="m"),
        discontinuity_rad=math.radians(v.float("discontinuity_deg",
                                               math.degrees(d.discontinuity_rad), min=0.0,
                                               strict_min=True, max=180.0, unit="deg")),
        degraded_fallback_fraction=v.float("degraded_fallback_fraction",
                                           d.degraded_fallback_fraction, min=0.0, max=1.0),
        rate_violations=v.int("rate_violations", d.rate_violations, min=0, max=MAX_STEPS),
        limit_violations=v.int("limit_violations", d.limit_violations, min=0, max=MAX_STEPS),
        tip_over_events=v.int("tip_over_events", d.tip_over_events, min=0, max=MAX_STEPS),
        arm_end_error_m=v.float("arm_end_error_m", d.arm_end_error_m, min=0.0, max=10.0,
                                unit="m"))
    v.check_unknown(["penetration_m", "hover_m", "jump_m", "jump_deg", "discontinuity_m",
                     "discontinuity_deg", "degraded_fallback_fraction", "rate_violations",
                     "limit_violations", "tip_over_events", "arm_end_error_m"])
    return out


def _faults(fl: Fields, desc: RobotDescription) -> FaultConfig:
    """The ``[faults]`` table (ranges in the module docstring)."""
    stuck = fl.table("stuck_joint", {}) if fl.has("stuck_joint") else None
    solver = fl.table("solver", {}) if fl.has("solver") else None
    joint = stuck.str("joint") if stuck else None
    if stuck and joint is not None:
        joints = [f"{lb.name}/{j.name}" for lb in desc.limbs for j in lb.joints]
        if joint not in joints:
            raise stuck.fail("joint", f"unknown joint {joint!r} of robot {desc.name!r}; "
                             "joints: " + ", ".join(joints), joint)
    faults = FaultConfig(
        imu_noise=math.radians(fl.float("imu_noise_deg", 0.0, min=0.0, max=45.0, unit="deg")),
        wheel_slip=fl.float("wheel_slip", 0.0, min=0.0, max=1.0, strict_max=True),
        wheel_slip_noise=fl.float("wheel_slip_noise", 0.0, min=0.0, max=1.0),
        stuck_joint=joint,
        stuck_start=stuck.float("start", 0.0, min=0.0, max=MAX_TIME, unit="s")
        if stuck else 0.0,
        stuck_end=stuck.float("end", 0.0, min=0.0, max=MAX_TIME, unit="s") if stuck else 0.0,
        solver_rate=solver.float("rate", 0.0, min=0.0, max=1.0) if solver else 0.0,
        solver_kind=solver.str("kind", "fail", choices=FAULT_KINDS)
        if solver else "fail",
        seed=fl.int("seed", 0, min=0, max=MAX_SEED))
    if stuck:
        stuck.check_unknown(["joint", "start", "end"])
        if faults.stuck_end < faults.stuck_start:
            raise stuck.fail("end", f"end {faults.stuck_end!r} < start {faults.stuck_start!r}",
                             faults.stuck_end)
    if solver:
        solver.int("seed", 0, min=0, max=MAX_SEED)
        solver.check_unknown(["rate", "kind", "seed"])
    fl.check_unknown(["imu_noise_deg", "wheel_slip", "wheel_slip_noise", "stuck_joint",
                      "solver", "seed"])
    return faults


def _robot_spec(f: Fields, base_dir: Path | None) -> str:
    """The ``robot`` field: a name (checked) or a path, made absolute against ``base_dir``."""
    robot = f.file_path("robot", "silo4")
    if not is_path_spec(robot):
        return check_name(robot, f.source, "robot", ScenarioError)
    return resolve_relative(robot, base_dir)


def load_scenario_robot(robot: str, source: str | Path) -> RobotDescription:
    """The robot a scenario names (``Scenario.robot``), errors reported against the scenario.

    Raises:
        ScenarioError: naming the scenario file ``source`` and its field ``robot``: an
            unknown name (listing the shipped robots), or a robot file that does not load
            (quoting its own error, which names that file).
    """
    try:
        return load_description(robot)
    except ConfigError as exc:
        # an unknown name is this file's error; a bad robot file's error names that file
        why = bare_message(exc) if exc.source == "<cli>" else f"cannot load robot: {exc}"
        raise ScenarioError(why, source, "robot", robot) from None


def scenario_path(name_or_path: str | Path) -> Path:
    """Resolve a scenario name (``benchmarks/scenarios/<name>.toml``) or a path."""
    return resolve_named_file(name_or_path, SCENARIO_DIRS, "scenario",
                              shipped_names(SCENARIO_DIRS), ScenarioError)


def load_scenario(name_or_path: str | Path) -> Scenario:
    path = scenario_path(name_or_path)
    return parse_scenario(read_toml(path, ScenarioError), path)
