"""PlaCo's KinematicsSolver on recorded walking steps (run by benchmarks/step_time.py).

Runs with the PlaCo venv's python (``bash benchmarks/placo_venv.sh``): it imports numpy, placo,
pinocchio (the 3.8 that placo pins) and the standard library only, not hybrid_qp.

Input: the URDF (``step_time.placo_urdf``, loaded with a free-flyer root) and the ``.npz``
of the walking steps (``step_time.placo_steps``). Each step is posed as pink gets it in
``step_time.time_pink``:

* the stance leg-end frames as **hard** frame tasks (position and orientation) at their
  current pose, so their velocity is held at zero;
* the swing leg-end as a **soft** position task, weight 1, target its position plus
  ``R v dt`` (pink: FrameTask position cost 1, orientation cost 0, same target);
* a posture (JointsTask, soft) on every joint to q0, weight 1e-6 = pink's cost 1e-3 squared
  (pink's cost multiplies the residual, PlaCo's weight its square);
* joint limits and velocity limits enabled, ``solver.dt = dt``; PlaCo's default
  regularization (its ``problem.regularization``) stays.

One ``solve`` per step (one QP = one control step). The timed work per step is what a
controller does: set the state (``robot.state.q``, ``update_kinematics``), set the task
targets (the stance feet's current poses, the swing target), set ``dt``, solve.

Two passes over the steps: ``reused``, the way PlaCo is meant to be used, one solver per
support phase (one per swing leg, built before the timing and reused whenever that leg
swings), and ``rebuilt``, a new KinematicsSolver and its tasks inside the timing of every
step, as pink rebuilds its Configuration and tasks each step.

The two answers are close, not equal: pink's swing FrameTask linearises the SE(3) log of the
pose error (its linear rows see the angular velocity through Jlog6, orientation cost 0 or
not), PlaCo's PositionTask the world position; on short_bump the velocities differed by
~0.2 % (median, relative; ~1 % at worst) with the same limits active, and neither PlaCo's
regularization (1e-8 vs pink's 1e-12 damping, ``--regularization``) nor pink's
configuration-limit gain moved that. ``--save-dq`` writes PlaCo's dq for such a check.

Output (JSON): per pass the per-step times [s], the stance-foot velocity residual
``max |J v|`` over the stance feet (LOCAL Jacobians, v = dq / dt), the steps whose joint
configuration after ``integrate(q, dq)`` is beyond a joint limit, failures; and the placo
and pinocchio versions, the largest distance between the recorded leg-end positions and this
model's (a check that both sides pose the same robot).

Usage::

    .venv-placo/bin/python benchmarks/placo_harness.py --urdf robot.urdf --steps steps.npz \\
        --out placo.json
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio
import placo


def load_steps(path: str | Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


class Phase:
    """One support phase's solver: the stance feet hard, the swing foot soft, the posture."""

    def __init__(self, robot: Any, legs: list[str], swing: int, posture: dict[str, float],
                 posture_weight: float, regularization: float | None = None) -> None:
        self.solver = placo.KinematicsSolver(robot)
        if regularization is not None:
            self.solver.problem.regularization = regularization
        self.stance: list[tuple[str, Any]] = []
        for k, frame in enumerate(legs):
            if k == swing:
                self.swing_frame = frame
                self.swing = self.solver.add_position_task(frame, np.zeros(3))
                self.swing.configure(f"swing {frame}", "soft", 1.0)
            else:
                task = self.solver.add_frame_task(frame, np.eye(4))
                task.configure(f"stance {frame}", "hard", 1.0, 1.0)
                self.stance.append((frame, task))
        self.posture = self.solver.add_joints_task()
        self.posture.set_joints(posture)
        self.posture.configure("posture", "soft", posture_weight)
        self.solver.enable_joint_limits(True)
        self.solver.enable_velocity_limits(True)

    def step(self, robot: Any, q: np.ndarray, v_swing: np.ndarray, dt: float) -> np.ndarray:
        """One control step: state, targets, dt, one solve; returns dq."""
        robot.state.q = q
        robot.update_kinematics()
        for frame, task in self.stance:
            task.T_world_frame = robot.get_T_world_frame(frame)
        T = robot.get_T_world_frame(self.swing_frame)
        self.swing.target_world = T[:3, 3] + T[:3, :3] @ v_swing * dt
        self.solver.dt = dt
        return self.solver.solve(False)


def run(robot: Any, st: dict[str, np.ndarray], rebuild: bool,
        dqs: list[np.ndarray] | None = None,
        regularization: float | None = None) -> dict[str, Any]:
    legs = [str(x) for x in st["legs"]]
    posture = {str(n): float(v) for n, v in zip(st["posture_joints"], st["posture"])}
    weight = float(st["posture_weight"])
    model = robot.model
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    phases: dict[int, Phase] = {}
    times: list[float] = []
    resid: list[float] = []
    violations = failures = 0
    for i in range(len(st["dt"])):
        q, dt, sw, v_sw = st["q"][i], float(st["dt"][i]), int(st["swing"][i]), st["v_swing"][i]
        if not rebuild and sw not in phases:
            phases[sw] = Phase(robot, legs, sw, posture, weight,  # once per phase, untimed
                               regularization)
        t0 = time.perf_counter()
        phase = (Phase(robot, legs, sw, posture, weight, regularization) if rebuild
                 else phases[sw])
        try:
            dq = phase.step(robot, q, v_sw, dt)
        except RuntimeError as e:  # placo.QPError derives from it
            times.append(time.perf_counter() - t0)
            failures += 1
            print(f"step {i}: {e}", file=sys.stderr)
            continue
        times.append(time.perf_counter() - t0)
        if dqs is not None:
            dqs.append(dq)
        v = dq / dt
        res = 0.0
        for k, frame in enumerate(legs):
            if k != sw:
                J = robot.frame_jacobian(frame, "local")
                res = max(res, float(np.max(np.abs(J @ v))))
        resid.append(res)
        q1 = pinocchio.integrate(model, q, dq)
        violations += int(np.any(q1[7:] > hi + 1e-9) or np.any(q1[7:] < lo - 1e-9))
    return dict(times=times,
                stance_velocity_residual_max=float(np.max(resid)) if resid else None,
                stance_velocity_residual_median=float(np.median(resid)) if resid else None,
                limit_violation_steps=violations, failures=failures,
                solvers_built=len(times) if rebuild else len(phases))


def model_check(robot: Any, st: dict[str, np.ndarray]) -> float:
    """Largest distance between the recorded leg-end positions and this model's."""
    legs = [str(x) for x in st["legs"]]
    worst = 0.0
    for i in range(len(st["dt"])):
        robot.state.q = st["q"][i]
        robot.update_kinematics()
        for k, frame in enumerate(legs):
            p = robot.get_T_world_frame(frame)[:3, 3]
            worst = max(worst, float(np.max(np.abs(p - st["frame_pos"][i, k]))))
    return worst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--urdf", required=True)
    ap.add_argument("--steps", required=True, help=".npz written by step_time.placo_steps")
    ap.add_argument("--out", required=True, help="JSON result")
    ap.add_argument("--regularization", type=float, default=None,
                    help="PlaCo's L2 regularization on dq (default: PlaCo's own, 1e-8 in 0.10; "
                         "pink's solve_ik damping is 1e-12)")
    ap.add_argument("--save-dq", default=None,
                    help="also write the reused pass's dq per step (N, nv) to this .npy")
    args = ap.parse_args(argv)
    st = load_steps(args.steps)
    robot = placo.RobotWrapper(args.urdf, placo.Flags.ignore_collisions)
    model = robot.model
    if model.nq != st["q"].shape[1]:
        raise SystemExit(f"the URDF model has nq = {model.nq}, the steps {st['q'].shape[1]}")
    names = set(model.names)
    missing = [str(n) for n in st["posture_joints"] if str(n) not in names]
    if missing:
        raise SystemExit(f"joints not in the URDF: {missing}")
    check = model_check(robot, st)
    dqs: list[np.ndarray] = []
    reused = run(robot, st, rebuild=False, dqs=dqs, regularization=args.regularization)
    if args.save_dq:
        np.save(args.save_dq, np.array(dqs))
    rebuilt = run(robot, st, rebuild=True, regularization=args.regularization)
    out = dict(placo_version=importlib.metadata.version("placo"),
               pinocchio_version=pinocchio.__version__, steps=len(st["dt"]),
               model_check_max_m=check,
               regularization=(args.regularization if args.regularization is not None else
                               float(placo.KinematicsSolver(robot).problem.regularization)),
               posture_weight=float(st["posture_weight"]), reused=reused, rebuilt=rebuilt)
    Path(args.out).write_text(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
