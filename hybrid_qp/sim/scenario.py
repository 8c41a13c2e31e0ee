"""Scenario files: robot, path, terrain, gait, mode switching, faults, duration.

Layout (``benchmarks/scenarios/*.toml``)::

    name = "paper_circle"
    robot = "silo4"
    duration = 400.0          # [s]
    dt = 0.01                 # control period [s]
    initial_mode = "rolling"
    [path]       kind = "circle", radius, period, center, direction, start_angle  (sim/path.py)
    [terrain]    kind = "flat" | "bumps" | "annulus_bumps" | "grid" (registered kinds:
                 sim/terrain/config.py), map_error
    [gait]       cycle [s], shift_fraction, com_shift, swing_height [m], order,
                 lift_margin, max_wait [s], wait_boost (stability-gated lift-off);
                 order defaults to the robot file's gait_order (robot/description.py)
    [switching]  criterion = "support_plane" | "body" | "lookahead", a, eps [rad^2]
                 (or a_deg, eps_deg in [0, 90] deg: a = radians(a_deg)^2), lookahead [m],
                 lookahead_threshold [m], enabled
    [reference]  k_lat [1/m], body_height [m]
    [faults]     imu_noise_deg, wheel_slip (fraction of rotation lost), wheel_slip_noise,
                 seed, [faults.stuck_joint] joint = "leg2/knee", start, end [s],
                 [faults.solver] rate (probability per step), kind = "fail" | "nan" |
                 "max_iter", seed
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hybrid_qp.config import Fields, read_toml, resolve_named_file
from hybrid_qp.control.base import FAULT_KINDS
from hybrid_qp.exceptions import HybridQPError, ScenarioError
from hybrid_qp.robot.description import load_description, read_gait_order
from hybrid_qp.shipped import SCENARIO_DIRS, SCENARIOS_DIR, shipped_names
from hybrid_qp.sim.gait import GaitConfig, SwitchConfig
from hybrid_qp.sim.path import CirclePath, path_from_config
from hybrid_qp.sim.terrain import TerrainMaps, terrain_maps_from_config

__all__ = ["Scenario", "FaultConfig", "load_scenario", "parse_scenario", "scenario_path",
           "SCENARIOS_DIR"]

MAX_SWITCH_ANGLE_DEG = 90.0
"""Largest ``switching.a_deg`` / ``eps_deg`` [deg]: a body tilt beyond 90 deg is not a tilt."""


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
    path: CirclePath
    terrain: TerrainMaps
    terrain_spec: dict[str, Any]
    gait: GaitConfig
    switching: SwitchConfig
    faults: FaultConfig = field(default_factory=FaultConfig)
    k_lat: float = 5.0
    body_height: float | None = None
    source: str = "<dict>"


def parse_scenario(data: dict[str, Any], source: str | Path = "<dict>") -> Scenario:
    """Validate a scenario table. Raises ScenarioError / TerrainError naming the field."""
    f = Fields(data, source, "", ScenarioError)
    base_dir = Path(str(source)).parent if str(source) != "<dict>" else Path(".")
    name = f.str("name", Path(str(source)).stem)
    robot = f.str("robot", "silo4")
    duration = f.float("duration", min=0.0, strict_min=True)
    dt = f.float("dt", 0.01, min=0.0, strict_min=True, max=1.0)
    initial = f.str("initial_mode", "rolling", choices=("rolling", "walking"))
    path = path_from_config(f.table("path", {"kind": "circle"}))
    tf = f.table("terrain", {"kind": "flat"})
    maps = terrain_maps_from_config(tf, base_dir)
    g = f.table("gait", {})
    order = read_gait_order(g, "order", None if g.has("order") else _robot_gait_order(f, robot))
    swing_h = g.float("swing_height", 0.0, min=0.0)
    gait = GaitConfig(order=order, cycle=g.float("cycle", 3.5, min=0.0, strict_min=True),
                      shift_fraction=g.float("shift_fraction", 0.5, min=0.0, max=0.9),
                      com_shift=g.float("com_shift", 0.3, min=0.0, max=1.0),
                      swing_height=swing_h if swing_h > 0 else None,
                      lift_margin=g.float("lift_margin", 0.05, min=-1.0, max=1.0),
                      max_wait=g.float("max_wait", 1.75, min=0.0),
                      wait_boost=g.float("wait_boost", 0.8, min=0.0, max=2.0))
    g.check_unknown(["order", "cycle", "shift_fraction", "com_shift", "swing_height",
                     "lift_margin", "max_wait", "wait_boost"])
    s = f.table("switching", {})
    if s.has("a_deg"):
        a = math.radians(s.float("a_deg", min=0.0, max=MAX_SWITCH_ANGLE_DEG)) ** 2
    else:
        a = s.float("a", math.radians(4.0) ** 2, min=0.0)
    if s.has("eps_deg"):
        eps = math.radians(s.float("eps_deg", min=0.0, max=MAX_SWITCH_ANGLE_DEG)) ** 2
    else:
        eps = s.float("eps", 0.3 * a, min=0.0)
    if eps > a:
        raise s.fail("eps", f"the hysteresis half-width eps = {eps!r} exceeds a = {a!r}: "
                     "walking could never end", eps)
    switching = SwitchConfig(a=a, eps=eps,
                             criterion=s.str("criterion", "support_plane",
                                             choices=("support_plane", "body", "lookahead")),
                             lookahead=s.float("lookahead", 0.6, min=0.0),
                             lookahead_threshold=s.float("lookahead_threshold", 0.04, min=0.0),
                             enabled=s.bool("enabled", True), initial_mode=initial)
    s.check_unknown(["a", "eps", "a_deg", "eps_deg", "criterion", "lookahead",
                     "lookahead_threshold", "enabled"])
    r = f.table("reference", {})
    k_lat = r.float("k_lat", 5.0, min=0.0)
    bh = r.float("body_height", 0.0, min=0.0)
    r.check_unknown(["k_lat", "body_height"])
    fl = f.table("faults", {})
    stuck = fl.table("stuck_joint", {}) if fl.has("stuck_joint") else None
    solver = fl.table("solver", {}) if fl.has("solver") else None
    faults = FaultConfig(
        imu_noise=math.radians(fl.float("imu_noise_deg", 0.0, min=0.0)),
        wheel_slip=fl.float("wheel_slip", 0.0, min=0.0, max=1.0),
        wheel_slip_noise=fl.float("wheel_slip_noise", 0.0, min=0.0),
        stuck_joint=stuck.str("joint") if stuck else None,
        stuck_start=stuck.float("start", 0.0, min=0.0) if stuck else 0.0,
        stuck_end=stuck.float("end", 0.0, min=0.0) if stuck else 0.0,
        solver_rate=solver.float("rate", 0.0, min=0.0, max=1.0) if solver else 0.0,
        solver_kind=solver.str("kind", "fail", choices=FAULT_KINDS)
        if solver else "fail",
        seed=fl.int("seed", 0, min=0))
    if faults.wheel_slip >= 1.0:  # the plant needs a fraction in [0, 1)
        raise fl.fail("wheel_slip", f"must be < 1 (a fraction in [0, 1)), got "
                      f"{faults.wheel_slip!r}", faults.wheel_slip)
    if stuck:
        stuck.check_unknown(["joint", "start", "end"])
        if faults.stuck_end < faults.stuck_start:
            raise stuck.fail("end", f"end {faults.stuck_end!r} < start {faults.stuck_start!r}",
                             faults.stuck_end)
    if solver:
        solver.check_unknown(["rate", "kind", "seed"])
    fl.check_unknown(["imu_noise_deg", "wheel_slip", "wheel_slip_noise", "stuck_joint",
                      "solver", "seed"])
    f.check_unknown(["name", "robot", "duration", "dt", "initial_mode", "path", "terrain",
                     "gait", "switching", "reference", "faults", "description"])
    return Scenario(name=name, robot=robot, duration=duration, dt=dt, path=path, terrain=maps,
                    terrain_spec=dict(tf.data), gait=gait, switching=switching, faults=faults,
                    k_lat=k_lat, body_height=bh if bh > 0 else None, source=str(source))


def _robot_gait_order(f: Fields, robot: str) -> tuple[str, ...]:
    """The robot file's ``gait_order``, the default of ``gait.order``."""
    try:
        return load_description(robot).gait_order
    except HybridQPError as exc:
        raise f.fail("robot", f"cannot load robot {robot!r} for the default gait order "
                     f"(give gait.order): {exc}", robot) from None


def scenario_path(name_or_path: str | Path) -> Path:
    """Resolve a scenario name (``benchmarks/scenarios/<name>.toml``) or a path."""
    return resolve_named_file(name_or_path, SCENARIO_DIRS, "scenario",
                              shipped_names(SCENARIO_DIRS), ScenarioError)


def load_scenario(name_or_path: str | Path) -> Scenario:
    path = scenario_path(name_or_path)
    return parse_scenario(read_toml(path, ScenarioError), path)
