"""The closed loop: plant -> measurement -> gait/mode -> partition -> controller -> plant.

The runner knows controllers only through :mod:`hybrid_qp.control.base`; the plant knows
nothing of controllers. One run writes a run directory (format in docs/architecture.md):
it is built in ``<out>.partial/`` and renamed to ``<out>/`` when the run ends, so a finished
directory is always complete; an interrupted run leaves ``<out>.partial/`` with a readable
time series (flushed about every second) and ``run.json`` saying ``interrupted``.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from hybrid_qp.control import make_controller
from hybrid_qp.control.base import Controller, ControlProblem, StepResult
from hybrid_qp.control.formulation import FormulationConfig, load_formulation
from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.partition import PartitionedSystem, Partitions, load_partitions, partitions_path
from hybrid_qp.progress import ProgressBar
from hybrid_qp.report.rundir import write_json_atomic
from hybrid_qp.robot.description import load_description
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.faults import inject_solver_faults
from hybrid_qp.sim.gait import CrawlGait, GaitPhase, ModeSwitcher, support_plane_attitude
from hybrid_qp.sim.plant import Plant, PlantOptions, PlantState
from hybrid_qp.sim.reference import ReferenceContext, build_reference, leg_end_poses
from hybrid_qp.sim.scenario import Scenario, load_scenario
from hybrid_qp.stability import force_angle, support_points, tip_over, up_in_body

__all__ = ["RunSummary", "Simulation", "run", "cli_run", "resolve_partitions"]

TIP_OVER_STOP = -0.05   # margin below which the robot has tipped: the run stops


def resolve_partitions(spec: str, robot: str, model: KinematicsModel) -> Partitions:
    """``default``: ``<robot>.partitions.toml``; ``paper``: ``<robot>.paper.partitions.toml``."""
    if spec == "default":
        return load_partitions(partitions_path(robot), model)
    if spec == "paper":
        p = partitions_path(robot)
        return load_partitions(p.with_name(p.name.replace(".partitions", ".paper.partitions")),
                               model)
    return load_partitions(spec, model)


@dataclass
class RunSummary:
    """What :func:`run` returns: where it wrote, how it ended, and the metrics."""

    out_dir: Path
    status: str
    steps: int
    wall_time: float
    metrics: dict[str, Any]


class Simulation:
    """One scenario x formulation closed loop (build with the constructor, then :meth:`run`).

    Args:
        scenario: The scenario.
        formulation: The formulation config.
    """

    def __init__(self, scenario: Scenario, formulation: FormulationConfig) -> None:
        self.scenario = scenario
        self.formulation = formulation
        self.model = KinematicsModel(load_description(scenario.robot))
        self.partitions = resolve_partitions(formulation.partitions, scenario.robot, self.model)
        for part in self.partitions:  # K_act's size is checked before any run starts
            formulation.K_matrix(part.n_a)
        legs = [li.limb.name for li in self.model.legs]
        for k, lg in enumerate(scenario.gait.order):
            if lg not in legs:
                raise ScenarioError(f"gait order names {lg!r}, not a leg of {scenario.robot}; "
                                    "legs: " + ", ".join(legs), scenario.source,
                                    f"gait.order[{k}]", lg)
        self.controller: Controller = make_controller(self.model, formulation)
        self.fault_rng = np.random.default_rng(scenario.faults.seed + 7)
        self.controller = inject_solver_faults(self.controller, scenario.faults, self.fault_rng)
        f = scenario.faults
        self.plant = Plant(self.model, scenario.terrain.true, PlantOptions(
            wheel_slip=f.wheel_slip, wheel_slip_noise=f.wheel_slip_noise,
            stuck_joint=f.stuck_joint, stuck_start=f.stuck_start, stuck_end=f.stuck_end,
            imu_noise=f.imu_noise, slip_seed=f.seed, imu_seed=f.seed + 1))
        m = self.model
        self.legs = [li.limb.name for li in m.legs]
        self.nominal_B = {li.limb.name: m.T_B_E(m.limbs.index(li), m.q0).translation.copy()
                          for li in m.legs}
        lateral = {k: float(v[1]) for k, v in self.nominal_B.items()}
        self.ctx = ReferenceContext(
            path=scenario.path, terrain_map=scenario.terrain.planned, lateral=lateral,
            longitudinal={k: float(v[0]) for k, v in self.nominal_B.items()},
            k_lat=scenario.k_lat,
            body_height=scenario.body_height or -float(np.mean(
                [v[2] for v in self.nominal_B.values()])))
        self.gait = CrawlGait(scenario.path, scenario.terrain.planned, self.nominal_B,
                              scenario.gait)
        self.switcher = ModeSwitcher(scenario.switching)
        self.track_width = float(np.mean([abs(v) for v in lateral.values()]) * 2.0)

    # ------------------------------------------------------------------ set-up
    def initial_state(self) -> PlantState:
        sc = self.scenario
        x, y, yaw = sc.path.body_pose(0.0)
        z = float(sc.terrain.true.height(x, y)) + self.ctx.body_height
        T0 = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, float(yaw)), np.array([x, y, z]))
        return self.plant.settle(T0, self.model.q0.copy(), sc.switching.initial_mode)

    def header(self) -> list[str]:
        cols = ["t", "mode", "phase", "base_x", "base_y", "base_z", "roll", "pitch", "yaw"]
        cols += [f"q:{n}" for n in self.model.joint_names]
        for leg in self.legs:
            cols += [f"contact:{leg}", f"end_x:{leg}", f"end_y:{leg}", f"end_z:{leg}",
                     f"des_x:{leg}", f"des_y:{leg}"]
        cols += ["margin", "Lambda_to", "force_angle", "status", "solver", "fallback",
                 "step_time", "solve_time", "eq_residual", "contact_residual",
                 "height_error", "max_gap", "plant_converged", "limit_violations",
                 "limit_worst"]
        return cols

    def run_json(self, status: str, **extra: Any) -> dict[str, Any]:
        sc = self.scenario
        sides = {leg: ("left" if self.ctx.lateral[leg] > 0 else "right") for leg in self.legs}
        extra.setdefault("duration", sc.duration)
        return dict(scenario=sc.name, scenario_file=sc.source, formulation=self.formulation.name,
                    formulation_file=self.formulation.source, robot=sc.robot, dt=sc.dt,
                    status=status, legs=self.legs, leg_sides=sides,
                    path=dict(kind="circle", center=list(sc.path.center), radius=sc.path.radius,
                              period=sc.path.period, direction=sc.path.direction,
                              start_angle=sc.path.start_angle, track_width=self.track_width),
                    gait_order=list(sc.gait.order), gait_cycle=sc.gait.cycle,
                    terrain=sc.terrain_spec, faults=sc.faults.as_dict(),
                    solver=self.formulation.solver_label,
                    **extra)

    # ------------------------------------------------------------------ one step
    def control_step(self, state: PlantState, t: float, mode: str, gphase: GaitPhase | None,
                     stance: tuple[bool, ...]) -> tuple[StepResult, dict[str, np.ndarray], float]:
        """Measure, build (10) and the reference, call the controller. Returns timing too."""
        t0 = time.perf_counter()
        m = self.model
        meas = self.plant.measure(state)
        R = meas.T_world_B.rotation
        phase = "rolling" if mode == "rolling" else (gphase.phase if gphase else "none")
        part = self.partitions.get(mode, phase)
        system = PartitionedSystem.build(m, part, meas.qj, R)
        rpy = np.array([meas.roll, meas.pitch, meas.yaw])
        Y_rate, E, des = build_reference(m, system, self.ctx, t, meas.T_world_B, rpy, meas.qj,
                                         mode, gphase)
        contact = [i for i, s in enumerate(stance) if s]
        if gphase is not None and gphase.swing is None and gphase.next_swing is not None:
            # shift phase: stability is judged on the support that the next swing leaves
            contact = [i for i, lg in enumerate(self.legs) if lg != gphase.next_swing]
        problem = ControlProblem(system=system, Y_rate=Y_rate, E=E, qj=meas.qj, R_world_B=R,
                                 contact_legs=contact, dt=self.scenario.dt, t=t)
        result = self.controller.step(problem)
        return result, des, time.perf_counter() - t0

    # ------------------------------------------------------------------ loop
    def run(self, out_dir: str | Path, *, duration: float | None = None,
            progress: bool = True) -> RunSummary:
        out = Path(out_dir)
        part_dir = out.with_name(out.name + ".partial")
        if part_dir.exists():
            shutil.rmtree(part_dir)
        part_dir.mkdir(parents=True)
        sc = self.scenario
        T = sc.duration if duration is None else duration
        n_steps = int(round(T / sc.dt))
        started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        write_json_atomic(part_dir / "run.json", self.run_json("running", started=started,
                                                               duration=T))
        wall0 = time.perf_counter()
        status = "completed"
        k = 0
        bar = ProgressBar(n_steps, progress, f"{sc.name}/{self.formulation.name}")
        m = self.model
        legs = m.legs
        try:
            state = self.initial_state()
            mode = state.mode
            with open(part_dir / "timeseries.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(self.header())
                last_flush = time.perf_counter()
                for k in range(n_steps):
                    t = k * sc.dt
                    poses = leg_end_poses(m, state.qj, state.T_world_B)
                    feet_W = {li.limb.name: p.translation for li, p in zip(legs, poses)}
                    roll, pitch, yaw = pin.rpy.matrixToRpy(state.T_world_B.rotation)
                    base_xy = state.T_world_B.translation[:2]
                    gphase = (self.gait.at(t, feet_W, self._margin_next(state), base_xy)
                              if mode == "walking" else None)
                    if sc.switching.criterion == "body":
                        meas = self.plant.measure(state)
                        c_r, c_p = meas.roll, meas.pitch
                    else:
                        c_r, c_p = support_plane_attitude(
                            np.array(list(feet_W.values())), float(yaw))
                    rough = None
                    if sc.switching.criterion == "lookahead":
                        rough = self._rough_ahead(t)
                    cycle_end = gphase is not None and gphase.cycle_end
                    new_mode = self.switcher.update(t, c_r, c_p, cycle_end, rough)
                    if new_mode != mode:
                        mode = new_mode
                        if mode == "walking":
                            self.gait.start(t, feet_W)
                            gphase = self.gait.at(t, feet_W, None,
                                                  state.T_world_B.translation[:2])
                        else:
                            gphase = None
                    stance = tuple(gphase is None or gphase.swing != lg for lg in self.legs)
                    result, des, t_ctrl = self.control_step(state, t, mode, gphase, stance)
                    if not np.all(np.isfinite(result.qj_dot)):
                        status = "stopped:nan_command"
                        break
                    ps = self.plant.step(state, result.qj_dot, sc.dt, mode=mode, stance=stance)
                    state = ps.state
                    # true stability of the new state (the plant's, not the controller's view)
                    contact = [i for i, s in enumerate(stance) if s]
                    P, c = support_points(m, state.qj, contact)
                    up = up_in_body(state.T_world_B.rotation)
                    tip = tip_over(P, c, up)
                    fa = force_angle(P, c, up, m.total_mass)
                    r2, p2, y2 = pin.rpy.matrixToRpy(state.T_world_B.rotation)
                    b = state.T_world_B.translation
                    row: list[Any] = [f"{t + sc.dt:.4f}", mode,
                                      -1 if mode == "rolling" else (
                                          self.legs.index(gphase.swing) if gphase and gphase.swing
                                          else len(self.legs)),
                                      f"{b[0]:.6f}", f"{b[1]:.6f}", f"{b[2]:.6f}",
                                      f"{r2:.6f}", f"{p2:.6f}", f"{y2:.6f}"]
                    row += [f"{v:.6f}" for v in state.qj]
                    new_poses = leg_end_poses(m, state.qj, state.T_world_B)
                    for i, (lg, pz) in enumerate(zip(self.legs, new_poses)):
                        p = pz.translation
                        d = des[lg]
                        row += [int(stance[i]), f"{p[0]:.6f}", f"{p[1]:.6f}", f"{p[2]:.6f}",
                                f"{d[0]:.6f}", f"{d[1]:.6f}"]
                    row += [f"{tip.margin:.6f}", f"{tip.Lambda_to:.6f}", f"{fa.margin:.4f}",
                            result.status, result.solver, result.fallback or "",
                            f"{t_ctrl:.6e}", f"{result.solve_time:.6e}",
                            f"{result.eq_residual:.3e}", f"{ps.contact_residual:.3e}",
                            f"{ps.height_error:.3e}", f"{ps.max_gap:.3e}", int(ps.converged),
                            ps.limit_violations, f"{ps.limit_worst:.3e}"]
                    w.writerow(row)
                    now = time.perf_counter()
                    if now - last_flush > 1.0:
                        fh.flush()
                        last_flush = now
                    bar.update(k, f"{mode} margin {tip.margin:+.2f}")
                    if tip.margin < TIP_OVER_STOP:
                        status = "tip_over"
                        break
        except KeyboardInterrupt:
            status = "interrupted"
            write_json_atomic(part_dir / "run.json", self.run_json(
                status, started=started, steps=k, wall_time=time.perf_counter() - wall0,
                duration=T))
            raise
        wall = time.perf_counter() - wall0
        write_json_atomic(part_dir / "run.json", self.run_json(
            status, started=started,
            finished=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            steps=k + 1, wall_time=wall, duration=T,
            mode_switches=[[float(a), b] for a, b in self.switcher.switches]))
        from hybrid_qp.metrics import write_metrics

        try:
            metrics = write_metrics(part_dir)
        except Exception as exc:  # noqa: BLE001 - a metrics bug must not lose a finished run
            metrics = {"metrics_error": f"{type(exc).__name__}: {exc}"}
            write_json_atomic(part_dir / "metrics.json", metrics)
        if out.exists():
            shutil.rmtree(out)
        os.replace(part_dir, out)
        return RunSummary(out, status, k + 1, wall, metrics)

    def _margin_next(self, state: PlantState) -> float | None:
        """Measured margin of the support the gait's next swing leaves (None if unknown)."""
        nxt = self.gait.next_swing()
        if nxt is None:
            return None
        legs = [i for i, lg in enumerate(self.legs) if lg != nxt]
        meas = self.plant.measure(state)
        P, c = support_points(self.model, meas.qj, legs)
        return tip_over(P, c, up_in_body(meas.T_world_B.rotation)).margin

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


def run(scenario: str | Path | Scenario, formulation: str | Path | FormulationConfig,
        out_dir: str | Path, *, duration: float | None = None,
        progress: bool = True) -> RunSummary:
    """Run one scenario with one formulation and write its run directory."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    fc = formulation if isinstance(formulation, FormulationConfig) else \
        load_formulation(formulation)
    return Simulation(sc, fc).run(out_dir, duration=duration, progress=progress)


def cli_run(args: argparse.Namespace) -> int:
    """``hybrid-qp run --scenario S --formulation F --out DIR``."""
    sc = load_scenario(args.scenario)
    fc = load_formulation(args.formulation)
    out = Path(args.out) if args.out else Path("runs") / f"{sc.name}-{fc.name}"
    res = run(sc, fc, out, duration=args.duration, progress=not args.no_progress)
    mt = res.metrics
    print(f"{sc.name} / {fc.name}: {res.status}, {res.steps} steps in {res.wall_time:.1f} s "
          f"-> {res.out_dir}")
    keys = ["circle_fraction", "path_error_max_m", "path_error_rms_m", "max_roll_deg",
            "max_pitch_deg", "min_margin", "limit_violation_steps", "max_contact_residual_m",
            "time_walking_s", "mean_cycle_s", "solver_failures", "fallback_steps",
            "step_time_median_s", "step_time_p99_s", "real_time_factor"]
    for key in keys:
        if key in mt:
            v = mt[key]
            print(f"  {key:<22} {v:.4g}" if isinstance(v, float) else f"  {key:<22} {v}")
    return 0 if res.status == "completed" else 1

