"""The closed loop: plant -> measurement -> gait/mode -> partition -> controller -> plant.

The runner knows controllers only through :mod:`hybrid_qp.control.base`; the plant knows
nothing of controllers. One run writes a run directory through
:class:`hybrid_qp.rundir.RunWriter` (format and columns there); metrics are computed by the
caller afterwards (:mod:`hybrid_qp.experiment`).

Continuity. Each row logs the body's motion over its step beyond the commanded one
(:func:`body_jump`: the pose reached against the previous pose moved by the controller's
``StepResult.body_twist`` for ``dt``). A step beyond the scenario's discontinuity
thresholds (``[validity]``, :class:`hybrid_qp.validity.ValidityThresholds`) ends the run
``failed:discontinuity`` after its row is written; ``run.json["discontinuity"]`` names the
step (``row``: its index in the time series, ``t``, ``jump_m``, ``jump_rad``). Each row
also logs every leg end's clearance above the true terrain
(:mod:`hybrid_qp.sim.plant.clearance`). A step's ``plant_converged`` means a small residual
(the contact solve converged) **and** a continuous step (its jump within the ``jump_m`` /
``jump_rad`` thresholds).

Contacts. The logged ``contact`` flags, the support polygon, the tip-over margin and the
path error use the legs the plant's own contact solve has **carrying** the robot
(``PlantState.support``: on their surface within ``PlantOptions.carry_tol``), not the gait's
stance: a stance foot the rigid robot has lifted does not count. A swing foot the plant
blocked at the terrain (``PlantStep.touched_down``) is in the next state's stance; the gait
is told (``touching``) and ends the swing there.

Fewer than three carrying contacts (possible with a physics plant only: the robot rocks on
a diagonal, or is tipping) leave no support polygon of carrying contacts: the margins are
then taken on the contacts of the legs in stance (the polygon it rocks back onto, or tips
over: as it tips, ``up`` leaves that polygon and the margin falls below the stop); with fewer
than three of those, the row's margins are NaN and the run ends ``tip_over``,
``run.json["support_lost"]`` naming the step and the stance legs. The logged ``contact``
flags stay the carrying ones (metrics: ``rocking_steps``).

Path time. In rolling the reference runs along the path at its own speed (``t_path``
advances with the clock); in walking the robot sets its own pace, so ``t_path`` is its
progress (:meth:`hybrid_qp.sim.path.Path.progress_time` of the body), and the rolling that follows
resumes from where the robot is, not from where the clock is.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from hybrid_qp.blas import one_blas_thread
from hybrid_qp.control import make_controller
from hybrid_qp.control.base import Controller, ControlProblem, StepResult
from hybrid_qp.control.formulation import PARTITION_NAMES, FormulationConfig, load_formulation
from hybrid_qp.engine import make_engine
from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.partition import (
    END_COMPONENTS,
    Partitions,
    end_quantity,
    load_partitions,
    partitions_path,
)
from hybrid_qp.progress import ProgressBar
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.rundir import RunHeader, RunWriter, StepRecord
from hybrid_qp.sim.faults import inject_solver_faults
from hybrid_qp.sim.gait import CrawlGait, GaitPhase, ModeSwitcher, support_plane_attitude
from hybrid_qp.sim.mujoco.options import MujocoOptions
from hybrid_qp.sim.path import Path as ReferencePath
from hybrid_qp.sim.plant import PhysicsSample, Plant, PlantOptions, PlantState
from hybrid_qp.sim.plant.clearance import leg_clearance
from hybrid_qp.sim.reference import (
    ReferenceContext,
    arm_end_poses,
    arm_task_errors,
    build_reference,
)
from hybrid_qp.sim.scenario import Scenario, load_scenario, load_scenario_robot, planned_steps
from hybrid_qp.sim.stance_point import contact_offsets, rows_at_contacts
from hybrid_qp.stability import checked_up_in_body, support_margins, support_points, tip_margins

if TYPE_CHECKING:
    from hybrid_qp.sim.mujoco.plant import MujocoPlant

__all__ = ["RunSummary", "Simulation", "body_jump", "path_extent", "run", "resolve_partitions"]

TIP_OVER_STOP = -0.05   # margin below which the robot has tipped: the run stops
EXTENT_MARGIN = 1.5     # [m] the MuJoCo height field reaches this far beyond the path


def path_extent(path: ReferencePath, margin: float = EXTENT_MARGIN, t_end: float = 0.0
                ) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` [m]: the box around the path (a circle: its whole
    square; another path: its points over ``[0, t_end]`` s, :meth:`Path.bounds`), widened
    by ``margin`` (the robot's half length and track width with room to stray): where the
    MuJoCo plant's terrain height field is sampled."""
    x0, x1, y0, y1 = path.bounds(t_end)
    return (x0 - margin, x1 + margin, y0 - margin, y1 + margin)


def resolve_partitions(spec: str, robot: str, model: KinematicsModel) -> Partitions:
    """``default``: ``<robot>.partitions.toml``; another shipped name ``<name>`` (``paper``,
    ``tipover``): ``<robot>.<name>.partitions.toml``; else a path."""
    if spec == "default":
        return load_partitions(partitions_path(robot), model)
    if spec in PARTITION_NAMES:
        p = partitions_path(robot)
        return load_partitions(p.with_name(p.name.replace(".partitions", f".{spec}.partitions")),
                               model)
    return load_partitions(spec, model)


def body_jump(T_prev: pin.SE3, T_new: pin.SE3, body_twist: np.ndarray, dt: float
              ) -> tuple[float, float]:
    """The body motion of one step beyond the commanded one.

    Args:
        T_prev, T_new: Body poses in the world before and after the step.
        body_twist: (6,) commanded body twist, LOCAL ``(v, w)`` in B [m/s, rad/s].
        dt: Step [s].

    Returns:
        ``(|p_new - p_cmd| [m], |log3(R_cmd^T R_new)| [rad])`` with
        ``T_cmd = T_prev exp6(body_twist dt)``.
    """
    T_cmd = T_prev * pin.exp6(np.asarray(body_twist, dtype=float) * dt)
    return (_norm3((T_new.translation - T_cmd.translation).tolist()),
            _norm3(pin.log3(T_cmd.rotation.T @ T_new.rotation).tolist()))


def _norm3(v: list[float]) -> float:
    """``|v|`` of a 3-vector, as ``np.linalg.norm`` (``sqrt(v . v)``) computes it."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@dataclass
class RunSummary:
    """What :func:`run` returns: where it wrote, how it ended (run.json's status), steps."""

    out_dir: Path
    status: str
    steps: int
    wall_time: float


class Simulation:
    """One scenario x formulation closed loop (build with the constructor, then :meth:`run`).

    Args:
        scenario: The scenario.
        formulation: The formulation config.
    """

    def __init__(self, scenario: Scenario, formulation: FormulationConfig) -> None:
        self.scenario = scenario
        self.formulation = formulation
        self.model = KinematicsModel(load_scenario_robot(scenario.robot, scenario.source))
        self.partitions = resolve_partitions(formulation.partitions, scenario.robot, self.model)
        for part in self.partitions:  # K_act's size is checked before any run starts
            formulation.K_matrix(part.n_a)
        legs = [li.limb.name for li in self.model.legs]
        for k, lg in enumerate(scenario.gait.order):
            if lg not in legs:
                raise ScenarioError(f"gait order names {lg!r}, not a leg of {scenario.robot}; "
                                    "legs: " + ", ".join(legs), scenario.source,
                                    f"gait.order[{k}]", lg)
        stuck = scenario.faults.stuck_joint
        if stuck is not None and stuck not in self.model.joint_names:
            raise ScenarioError(f"unknown joint {stuck!r} of robot {scenario.robot!r}; joints: "
                                + ", ".join(self.model.joint_names), scenario.source,
                                "faults.stuck_joint.joint", stuck)
        sw = scenario.switching  # every mode/phase the run can reach has a partition
        modes = ("rolling", "walking") if sw.enabled else (sw.initial_mode,)
        reach = [("rolling", "rolling")] if "rolling" in modes else []
        if "walking" in modes:
            reach += [("walking", lg) for lg in scenario.gait.order] + [("walking", "none")]
        self.partitions.require(reach, f"the gait of scenario {scenario.source}")
        self._check_arm_tasks(reach)
        # (10) is built with the engine the controller evaluates the objective with
        self.engine = make_engine(self.model, formulation.engine)
        self.controller: Controller = make_controller(self.model, formulation)
        self.fault_rng = np.random.default_rng(scenario.faults.seed + 7)
        self.controller = inject_solver_faults(self.controller, scenario.faults, self.fault_rng)
        f = scenario.faults
        faults = PlantOptions(
            wheel_slip=f.wheel_slip, wheel_slip_noise=f.wheel_slip_noise,
            stuck_joint=f.stuck_joint, stuck_start=f.stuck_start, stuck_end=f.stuck_end,
            imu_noise=f.imu_noise, slip_seed=f.seed, imu_seed=f.seed + 1)
        self.plant: Plant | MujocoPlant
        if scenario.plant.kind == "mujoco":
            from hybrid_qp.sim.mujoco.plant import MujocoPlant  # needs mujoco only here

            opts = replace(scenario.plant.mujoco or MujocoOptions(),
                           extent=path_extent(scenario.path, t_end=scenario.duration))
            try:
                self.plant = MujocoPlant(self.model, scenario.terrain.true, opts, faults)
            except ImportError as exc:
                raise ScenarioError(f"the MuJoCo plant needs the mujoco package (pip install "
                                    f"mujoco, or the dev extra): {exc}", scenario.source,
                                    "plant.kind", "mujoco") from None
        else:
            self.plant = Plant(self.model, scenario.terrain.true, faults)
        m = self.model
        self.legs = [li.limb.name for li in m.legs]
        self.nominal_B = {li.limb.name: m.T_B_E(m.limbs.index(li), m.q0).translation.copy()
                          for li in m.legs}
        lateral = {k: float(v[1]) for k, v in self.nominal_B.items()}
        widest = max(lateral, key=lambda k: abs(lateral[k]))
        if not abs(lateral[widest]) < scenario.path.min_radius:
            raise ScenarioError(f"the side track of {widest} ({lateral[widest]:+.4g} m to the "
                                f"left of the path) needs a radius of curvature above "
                                f"{abs(lateral[widest]):.4g} m; the path's smallest is "
                                f"{scenario.path.min_radius:.4g} m", scenario.source, "path",
                                scenario.path.as_dict())
        self.ctx = ReferenceContext(
            path=scenario.path, terrain_map=scenario.terrain.planned, lateral=lateral,
            longitudinal={k: float(v[0]) for k, v in self.nominal_B.items()},
            k_lat=scenario.k_lat, max_heading_error=scenario.max_heading_error,
            body_height=scenario.body_height or -float(np.mean(
                [v[2] for v in self.nominal_B.values()])))
        self.gait = CrawlGait(scenario.path, scenario.terrain.planned, self.nominal_B,
                              scenario.gait, foot_extent=float(max(
                                  [li.limb.end.radius for li in m.legs
                                   if li.wheel is not None] or [0.0])))
        self.switcher = ModeSwitcher(scenario.switching)
        self.track_width = float(np.mean([abs(v) for v in lateral.values()]) * 2.0)

    # ------------------------------------------------------------------ set-up
    def _check_arm_tasks(self, reach: list[tuple[str, str]]) -> None:
        """An arm whose end twist is desired needs a task, and a task needs its arm's end
        twist desired in some reachable mode/phase (else it would be ignored silently)."""
        sc = self.scenario
        tasks = {task.arm for task in sc.arm_tasks}
        desired_by: dict[str, tuple[str, str]] = {}
        for key in reach:
            part = self.partitions.get(*key)
            des = set(part.names_of(part.des))
            for li in self.model.arms:
                arm = li.limb.name
                if any(end_quantity(arm, c) in des for c in END_COMPONENTS):
                    desired_by.setdefault(arm, key)
        for arm, (mode, phase) in desired_by.items():
            if arm not in tasks:
                raise ScenarioError(
                    f"partition {mode}/{phase} ({self.partitions.source}) has {arm}.end "
                    f"quantities desired, but the scenario gives no task for arm {arm!r} "
                    "(add [arm_task." + arm + "], hybrid_qp/sim/arm_task.py)",
                    sc.source, "arm_task", arm)
        for arm in tasks:
            if arm not in desired_by:
                raise ScenarioError(
                    f"arm {arm!r} has a task, but no partition the run reaches has its end "
                    f"quantities desired ({self.partitions.source}): the task would be "
                    "ignored", sc.source, f"arm_task.{arm}", arm)

    def initial_state(self) -> PlantState:
        sc = self.scenario
        x, y, yaw = sc.path.body_pose(0.0)
        z = float(sc.terrain.true.height(x, y)) + self.ctx.body_height
        T0 = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, float(yaw)), np.array([x, y, z]))
        return self.plant.settle(T0, self.model.q0.copy(), sc.switching.initial_mode)

    def run_json(self, status: str, **extra: Any) -> dict[str, Any]:
        sc = self.scenario
        sides = {leg: ("left" if self.ctx.lateral[leg] > 0 else "right") for leg in self.legs}
        extra.setdefault("duration", sc.duration)
        return dict(scenario=sc.name, scenario_file=sc.source, formulation=self.formulation.name,
                    formulation_file=self.formulation.source, robot=sc.robot, dt=sc.dt,
                    status=status, legs=self.legs, leg_sides=sides,
                    leg_lateral={leg: float(self.ctx.lateral[leg]) for leg in self.legs},
                    path=dict(sc.path.as_dict(), track_width=self.track_width),
                    gait_order=list(sc.gait.order), gait_cycle=sc.gait.cycle,
                    arms=[li.limb.name for li in self.model.arms],
                    arm_tasks=[t.as_dict() for t in (self.ctx.arm_tasks.values()
                                                     or sc.arm_tasks)],
                    terrain=sc.terrain_spec, faults=sc.faults.as_dict(),
                    plant=sc.plant.as_dict(),
                    solver=self.formulation.solver_label,
                    **extra)

    # ------------------------------------------------------------------ one step
    def control_step(self, state: PlantState, t: float, mode: str, gphase: GaitPhase | None,
                     stance: tuple[bool, ...], t_clock: float | None = None
                     ) -> tuple[StepResult, dict[str, np.ndarray], float]:
        """Measure, build (10) and the reference at path time ``t`` (arm tasks at clock time
        ``t_clock``, default ``t``), call the controller. Returns timing too."""
        t0 = time.perf_counter()
        m = self.model
        meas = self.plant.measure(state)
        R = meas.T_world_B.rotation
        phase = "rolling" if mode == "rolling" else (gphase.phase if gphase else "none")
        part = self.partitions.get(mode, phase)
        system = self.engine.system(part, meas.qj, R)
        if mode == "walking" and self.scenario.stance_point == "contact":
            stance_legs = [i for i, s in enumerate(stance) if s]
            system = rows_at_contacts(system, contact_offsets(
                m, self.ctx.terrain_map, meas.qj, meas.T_world_B, stance_legs))
        rpy = np.array([meas.roll, meas.pitch, meas.yaw])
        Y_rate, E, des = build_reference(m, system, self.ctx, t, meas.T_world_B, rpy, meas.qj,
                                         mode, gphase, t_clock)
        contact = [i for i, s in enumerate(stance) if s]
        if gphase is not None and gphase.swing is None and gphase.next_swing is not None:
            # shift phase: stability is judged on the support that the next swing leaves
            contact = [i for i, lg in enumerate(self.legs) if lg != gphase.next_swing]
        problem = ControlProblem(system=system, Y_rate=Y_rate, E=E, qj=meas.qj, R_world_B=R,
                                 contact_legs=contact, dt=self.scenario.dt, t=t)
        result = self.controller.step(problem)
        return result, des, time.perf_counter() - t0

    # ------------------------------------------------------------------ loop
    @one_blas_thread
    def run(self, out_dir: str | Path, *, duration: float | None = None,
            progress: bool = True, force: bool = False) -> RunSummary:
        """Run the loop and write the run directory ``out_dir`` (:mod:`hybrid_qp.rundir`).

        ``force`` replaces an existing run directory of this program (never anything else).
        An exception inside the loop leaves ``<out_dir>.partial`` with ``run.json`` status
        ``failed:<Type>: <message>`` (``interrupted`` for Ctrl-C / SIGTERM) and the rows
        written so far, then propagates.
        """
        sc = self.scenario
        T = sc.duration if duration is None else duration
        n_steps = (planned_steps(T, sc.dt, sc.source, "duration") if duration is None
                   else planned_steps(T, sc.dt, "<cli>", "--duration"))
        started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        writer = RunWriter(out_dir, RunHeader(tuple(self.model.joint_names), tuple(self.legs),
                                              tuple(li.limb.name for li in self.model.arms)),
                           self.run_json("running", started=started, duration=T), force=force)
        wall0 = time.perf_counter()
        status = "completed"
        jump_stop: dict[str, float | int] = {}
        support_lost: dict[str, Any] = {}
        thr = sc.validity
        k = 0
        bar = ProgressBar(n_steps, progress, f"{sc.name}/{self.formulation.name}")
        m = self.model
        end_frames = [li.end_frame for li in m.legs]
        try:
            with writer:
                state = self.initial_state()
                mode = state.mode
                # the arm tasks' poses left out are the settled start's arm-end poses
                starts = arm_end_poses(m, state.qj, state.T_world_B)
                self.ctx.arm_tasks = {
                    task.arm: task.resolve(starts[[li.limb.name for li in m.arms].index(
                        task.arm)]) for task in sc.arm_tasks}
                t_path = 0.0  # the robot's progress along the path, as a path time
                # the leg-end positions and the attitude of `state` (the last row's)
                ends = m.frame_positions(end_frames, state.qj, state.T_world_B)
                rpy = pin.rpy.matrixToRpy(state.T_world_B.rotation)
                for k in range(n_steps):
                    t = k * sc.dt
                    feet_W = dict(zip(self.legs, ends))
                    roll, pitch, yaw = rpy
                    base_xy = state.T_world_B.translation[:2]
                    if mode == "walking":  # the walk sets its own pace: progress, not clock
                        t_path = sc.path.progress_time(base_xy, t_path)
                    touching = frozenset(lg for lg, s in zip(self.legs, state.stance) if s)
                    gphase = (self.gait.at(t, feet_W, self._margin_next(state), base_xy,
                                           touching, t_path, float(yaw))
                              if mode == "walking" else None)
                    if sc.switching.criterion == "body":
                        meas = self.plant.measure(state)
                        c_r, c_p = meas.roll, meas.pitch
                    else:
                        c_r, c_p = support_plane_attitude(
                            np.array(list(feet_W.values())), float(yaw))
                    rough = None
                    if sc.switching.criterion == "lookahead":
                        rough = self._rough_ahead(t_path)
                    cycle_end = gphase is not None and gphase.cycle_end
                    new_mode = self.switcher.update(t, c_r, c_p, cycle_end, rough)
                    if new_mode != mode:
                        mode = new_mode
                        if mode == "walking":
                            t_path = sc.path.progress_time(base_xy, t_path)
                            self.gait.start(t, feet_W)
                            gphase = self.gait.at(t, feet_W, None, base_xy, touching, t_path,
                                                  float(yaw))
                        else:
                            gphase = None
                    stance = tuple(gphase is None or gphase.swing != lg for lg in self.legs)
                    result, des, t_ctrl = self.control_step(state, t_path, mode, gphase,
                                                            stance, t)
                    if not np.isfinite(result.qj_dot).all():
                        status = "stopped:nan_command"
                        break
                    ps = self.plant.step(state, result.qj_dot, sc.dt, mode=mode, stance=stance)
                    jump_m, jump_rad = body_jump(state.T_world_B, ps.state.T_world_B,
                                                 result.body_twist, sc.dt)
                    state = ps.state
                    if mode == "rolling":
                        t_path += sc.dt
                    clear = leg_clearance(m, self.plant.terrain, state.qj, state.T_world_B)
                    # true stability of the new state (the plant's, not the controller's
                    # view), on the contacts that carry it in the plant's own contact solve
                    carrying = tuple(bool(s) for s in state.support)
                    contact = [i for i, s in enumerate(carrying) if s]
                    if len(contact) < 3:  # rocking (a physics plant only): stance polygon
                        contact = [i for i, s in enumerate(state.stance) if s]
                    if len(contact) >= 3:
                        P, c = self._contact_points_B(state, contact)
                        margin, Lambda_to, fa_margin = support_margins(
                            P, c, checked_up_in_body(state.T_world_B.rotation), m.total_mass)
                    else:  # on a line or a point (a physics plant only): no support polygon
                        margin = Lambda_to = fa_margin = float("nan")
                        support_lost = {"row": k, "t": t + sc.dt,
                                        "carrying": [self.legs[i] for i in contact]}
                    ends = m.frame_positions(end_frames, state.qj, state.T_world_B)
                    rpy = pin.rpy.matrixToRpy(state.T_world_B.rotation)
                    arm_poses, arm_err, arm_rot = arm_task_errors(
                        m, state.qj, state.T_world_B, self.ctx.arm_tasks, t + sc.dt)
                    phase = (-1 if mode == "rolling" else
                             self.legs.index(gphase.swing) if gphase and gphase.swing
                             else len(self.legs))
                    writer.append(StepRecord(
                        t=t + sc.dt, mode=mode, phase=phase,
                        base=state.T_world_B.translation, rpy=rpy, q=state.qj,
                        contact=carrying, end=ends,
                        des=[des[lg] for lg in self.legs], margin=margin,
                        Lambda_to=Lambda_to, force_angle=fa_margin, status=result.status,
                        solver=result.solver, fallback=result.fallback or "",
                        step_time=t_ctrl, solve_time=result.solve_time,
                        eq_residual=result.eq_residual, contact_residual=ps.contact_residual,
                        height_error=ps.height_error, max_gap=ps.max_gap,
                        plant_converged=(ps.converged and jump_m <= thr.jump_m
                                         and jump_rad <= thr.jump_rad),
                        limit_violations=ps.limit_violations,
                        limit_worst=ps.limit_worst, rate_violations=ps.rate_violations,
                        rate_worst=ps.rate_worst, rate_saturated=" ".join(ps.rate_saturated),
                        jump_m=jump_m, jump_rad=jump_rad,
                        slack_max=float(result.extras.get("slack_max", np.nan)),
                        null_space_norm=float(result.extras.get("null_space_norm", np.nan)),
                        null_space_tip_norm=float(result.extras.get("null_space_tip_norm",
                                                                    np.nan)),
                        clearance=clear.clearance, terrain_z=clear.terrain_z,
                        arm_end=[pz.translation for pz in arm_poses],
                        arm_rpy=[pin.rpy.matrixToRpy(pz.rotation) for pz in arm_poses],
                        arm_err=arm_err,
                        arm_rot_err=arm_rot,
                        **_physics(ps.physics)))
                    if bar.enabled:
                        bar.update(k, f"{mode} margin {margin:+.2f}")
                    if jump_m > thr.discontinuity_m or jump_rad > thr.discontinuity_rad:
                        status = "failed:discontinuity"
                        jump_stop = {"row": k, "t": t + sc.dt, "jump_m": jump_m,
                                     "jump_rad": jump_rad}
                        break
                    if support_lost or margin < TIP_OVER_STOP:
                        status = "tip_over"
                        break
        except BaseException as exc:
            why = ("interrupted" if isinstance(exc, KeyboardInterrupt)
                   else f"failed:{type(exc).__name__}: {exc}")
            writer.abort(self.run_json(why, started=started, steps=writer.rows,
                                       wall_time=time.perf_counter() - wall0, duration=T))
            raise
        wall = time.perf_counter() - wall0
        out = writer.close(self.run_json(
            status, started=started,
            finished=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            steps=k + 1, wall_time=wall, duration=T,
            mode_switches=[[float(a), b] for a, b in self.switcher.switches],
            **({"discontinuity": jump_stop} if jump_stop else {}),
            **({"support_lost": support_lost} if support_lost else {})))
        return RunSummary(out, status, k + 1, wall)

    def _contact_points_B(self, state: PlantState, legs: list[int]
                          ) -> tuple[np.ndarray, np.ndarray]:
        """The plant's contact points of ``legs`` (its wheels' disc points, its point feet's
        footholds) and the CoM, in B [m]: the support the tip-over measure is taken on."""
        T = state.T_world_B
        P_W = state.contact_points(legs)
        return (T.rotation.T @ (P_W - T.translation).T).T, self.model.com(state.qj)

    def _margin_next(self, state: PlantState) -> float | None:
        """Measured margin of the support the gait's next swing leaves (None if unknown)."""
        nxt = self.gait.next_swing()
        if nxt is None:
            return None
        legs = [i for i, lg in enumerate(self.legs) if lg != nxt]
        meas = self.plant.measure(state)
        P, c = support_points(self.model, meas.qj, legs)
        return tip_margins(P, c, checked_up_in_body(meas.T_world_B.rotation))[0]

    def _rough_ahead(self, t: float) -> bool:
        sc = self.scenario
        v = sc.path.speed
        ts = t + np.linspace(0.0, sc.switching.lookahead / max(v, 1e-9), 12)
        hs = []
        for lg in self.legs:
            lat, lon = self.ctx.lateral[lg], self.ctx.longitudinal[lg]
            pts = np.array([sc.path.offset_point(tt, lat, lon) for tt in ts])
            hs.append(sc.terrain.planned.height(pts[:, 0], pts[:, 1]))
        h = np.concatenate(hs)
        return bool(np.max(h) - np.min(h) > sc.switching.lookahead_threshold)


def _physics(sample: PhysicsSample | None) -> dict[str, Any]:
    """The StepRecord fields of a physics plant's step sample (none for the kinematic plant:
    its columns are written NaN)."""
    if sample is None:
        return {}
    return {"slip": sample.slip, "normal_force": sample.normal_force, "torque": sample.torque}


def run(scenario: str | Path | Scenario, formulation: str | Path | FormulationConfig,
        out_dir: str | Path, *, duration: float | None = None, progress: bool = True,
        force: bool = False) -> RunSummary:
    """Run one scenario with one formulation and write its run directory."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    fc = formulation if isinstance(formulation, FormulationConfig) else \
        load_formulation(formulation)
    return Simulation(sc, fc).run(out_dir, duration=duration, progress=progress, force=force)
