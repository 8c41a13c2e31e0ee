"""Step-time benchmark: every formulation and backend on the same recorded control steps.

Records the control problems of one run (the states the closed loop visited), then replays
them through each formulation, timing separately

* ``kin``: the kinematics model and the partitioned equation (10) at the measured state,
* ``build``: the QP's numeric data (objective, null-space step, CasADi data function,
  bounds and rows), zero for the pinv law,
* ``solve``: the backend call (the pinv law's pseudo-inverse and projection for ``pinv``),

and ``other``, the rest of the controller's step (the command's assembly, the active-row
bookkeeping, the result), as well as the solve's share of the step and the fraction of steps
with an active inequality. ``kin`` uses the formulation's ``engine`` (``pinocchio`` or
``generated``, :mod:`hybrid_qp.engine`). Besides the medians over every step, each entry has
its median over the walking steps with a swing leg, the steps pink is timed on, and the
comparison with pink uses those: the same steps on both sides. As a baseline of what users
pick today, the walking-phase steps are also posed to pink (``pin-pink``) on the same
Pinocchio model: stance feet as hard equality constraints, the swing foot as a task with the
same target velocity, a posture task, configuration and velocity limits; its stance-foot
velocity residual is reported beside ours. PlaCo's ``KinematicsSolver`` gets the same list of
steps posed the same way (stance feet hard, swing foot soft, posture, joint and velocity
limits); ``placo`` pins its own Pinocchio, so it runs in a venv of its own
(``bash benchmarks/placo_venv.sh``; ``--placo-venv`` or ``$HYBRID_QP_PLACO_VENV``) through
``benchmarks/placo_harness.py``, and is left out, with a message, when that venv is missing.
Every entry is timed with one BLAS thread, as the closed loop runs (:mod:`hybrid_qp.blas`).

Usage::

    python benchmarks/step_time.py --scenario short_bump --duration 20 \\
        --out benchmarks/results/step_time.json --results-md benchmarks/RESULTS.md
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from hybrid_qp.atomic import write_json_atomic, write_text_atomic
from hybrid_qp.blas import one_blas_thread
from hybrid_qp.control import load_formulation, make_controller
from hybrid_qp.control.base import ControlProblem
from hybrid_qp.control.qp import QPController
from hybrid_qp.engine import make_engine
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.robot.urdf import to_urdf, urdf_name
from hybrid_qp.sim.runner import Simulation
from hybrid_qp.sim.scenario import load_scenario

DEFAULT_FORMULATIONS = [
    "paper_pinv", "paper_pinv_generated", "qp_equality_only", "qp_qpsolvers_daqp",
    "qp_qpsolvers_daqp_generated", "qp_direct_daqp_generated", "qp_qpsolvers_proxqp",
    "qp_qpsolvers_quadprog", "qp_qpsolvers_osqp", "qp_qpsolvers_clarabel",
    "qp_qpsolvers_piqp", "qp_qpsolvers_highs", "qp_casadi_daqp", "qp_casadi_qpoases",
    "qp_casadi_osqp", "qp_casadi_proxqp", "qp_casadi_highs", "qp_casadi_qrqp",
]


def record_problems(scenario: str, duration: float) -> tuple[Simulation, list[dict[str, Any]]]:
    """Run the closed loop once (paper_pinv) and keep every step's state and reference."""
    sim = Simulation(load_scenario(scenario), load_formulation("paper_pinv"))
    rec: list[dict[str, Any]] = []
    inner = sim.controller.step

    def step(problem: ControlProblem):  # type: ignore[no-untyped-def]
        rec.append(dict(part=problem.system.part, qj=problem.qj.copy(),
                        R=problem.R_world_B.copy(), Y=problem.Y_rate.copy(),
                        E=problem.E.copy(), contact=list(problem.contact_legs),
                        dt=problem.dt, t=problem.t))
        return inner(problem)

    sim.controller.step = step  # type: ignore[method-assign]
    # a scratch run directory of our own (a fixed name would meet an earlier run's)
    with tempfile.TemporaryDirectory(prefix="hybrid_qp_step_time_") as scratch:
        sim.run(Path(scratch) / "run", duration=duration, progress=False)
    return sim, rec


def _stats(x: list[float]) -> dict[str, float]:
    a = np.asarray(x)
    return {"median_us": float(np.median(a) * 1e6), "p99_us": float(np.percentile(a, 99) * 1e6)}


@one_blas_thread
def time_formulation(sim: Simulation, rec: list[dict[str, Any]], name: str,
                     repeats: int = 1) -> dict[str, Any]:
    cfg = load_formulation(name)
    ctrl = make_controller(sim.model, cfg)
    engine = make_engine(sim.model, cfg.engine)
    kin, build, solve, total, walking = [], [], [], [], []
    active = failed = 0
    for _ in range(repeats):
        ctrl.reset()
        for r in rec:
            t0 = time.perf_counter()
            system = engine.system(r["part"], r["qj"], r["R"])
            t1 = time.perf_counter()
            pb = ControlProblem(system, r["Y"], r["E"], r["qj"], r["R"], r["contact"], r["dt"],
                                r["t"])
            if isinstance(ctrl, QPController):
                res = ctrl.step(pb)
                t2 = time.perf_counter()
                build.append(res.build_time)
                solve.append(res.solve_time)
                active += bool(res.active)
            else:
                res = ctrl.step(pb)
                t2 = time.perf_counter()
                build.append(0.0)
                solve.append(t2 - t1)
            failed += not res.ok
            kin.append(t1 - t0)
            total.append(t2 - t0)
            if r["part"].mode == "walking" and r["part"].swing is not None:
                walking.append(t2 - t0)
    n = len(total)
    other = np.asarray(total) - np.asarray(kin) - np.asarray(build) - np.asarray(solve)
    return dict(formulation=name, solver=cfg.solver_label, engine=cfg.engine, steps=n,
                kin=_stats(kin), build=_stats(build), solve=_stats(solve),
                other=_stats(list(other)), total=_stats(total),
                walking=_stats(walking) if walking else None,
                solve_share=float(np.median(np.asarray(solve) / np.asarray(total))),
                active_fraction=active / n, failures=failed)


@one_blas_thread
def time_pink(sim: Simulation, rec: list[dict[str, Any]]) -> dict[str, Any] | None:
    """pink's solve_ik on the walking steps: stance feet fixed, swing foot target, limits."""
    try:
        import pink
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask, PostureTask
    except ImportError:
        return None
    m = sim.model
    model = copy.deepcopy(m.model)
    data = model.createData()
    steps = walking_steps(rec)
    if not steps:
        return None
    times, resid, lim_viol = [], [], 0
    cfg_limit = ConfigurationLimit(model)
    vel_limit = VelocityLimit(model)
    legs = [li.limb.name for li in m.legs]
    for r in steps:
        t0 = time.perf_counter()
        T = pin.SE3(r["R"], np.zeros(3))
        q = m.full_q(r["qj"], T)
        conf = pink.Configuration(model, data, q)
        swing = r["part"].swing
        tasks, constraints = [], []
        for leg in legs:
            task = FrameTask(f"{leg}/end", position_cost=1.0,
                             orientation_cost=1.0 if leg != swing else 0.0)
            pose = conf.get_transform_frame_to_world(f"{leg}/end")
            if leg == swing:
                # same target rate as ours: the swing foot's desired velocity, one step ahead
                k = r["part"].names.index(f"{leg}.end.vx")
                Yd = dict(zip(r["part"].names_of(r["part"].Y), r["Y"] + 2.0 * r["E"]))
                v_E = np.array([Yd.get(r["part"].names[k + i], 0.0) for i in range(3)])
                target = pin.SE3(pose.rotation, pose.translation + pose.rotation @ v_E * r["dt"])
                task.set_target(target)
                tasks.append(task)
            else:
                task.set_target(pose)
                constraints.append(task)
        posture = PostureTask(cost=1e-3)
        posture.set_target(m.full_q(m.q0, T))
        tasks.append(posture)
        v = pink.solve_ik(conf, tasks, r["dt"], solver="daqp", limits=[cfg_limit, vel_limit],
                          constraints=constraints, safety_break=False)
        times.append(time.perf_counter() - t0)
        # stance-foot velocity residual of pink's answer (ours holds it as an equality)
        res = 0.0
        for leg in legs:
            if leg == swing:
                continue
            J = conf.get_frame_jacobian(f"{leg}/end")
            res = max(res, float(np.max(np.abs(J @ v))))
        resid.append(res)
        q1 = pin.integrate(model, q, v * r["dt"])
        lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
        lim_viol += int(np.any(q1[7:] > hi + 1e-9) or np.any(q1[7:] < lo - 1e-9))
    return dict(formulation="pink.solve_ik (daqp)", solver="pink/daqp", steps=len(steps),
                total=_stats(times), stance_velocity_residual_max=float(np.max(resid)),
                stance_velocity_residual_median=float(np.median(resid)),
                limit_violation_steps=lim_viol)


# ------------------------------------------------------------------ PlaCo (its own venv)
PLACO_VENV_ENV = "HYBRID_QP_PLACO_VENV"
PLACO_DEFAULT_VENV = Path(__file__).resolve().parent / ".venv-placo"
PLACO_HARNESS = Path(__file__).resolve().parent / "placo_harness.py"
PLACO_POSTURE_COST = 1e-3  # pink's PostureTask cost; PlaCo's soft weight is its square


def walking_steps(rec: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The walking steps with a swing leg: the one list pink and PlaCo are both timed on."""
    return [r for r in rec if r["part"].mode == "walking" and r["part"].swing is not None]


def swing_velocity(r: dict[str, Any]) -> np.ndarray:
    """The swing foot's desired velocity in its own frame, one step ahead (as ``time_pink``)."""
    part = r["part"]
    k = part.names.index(f"{part.swing}.end.vx")
    Yd = dict(zip(part.names_of(part.Y), r["Y"] + 2.0 * r["E"]))
    return np.array([Yd.get(part.names[k + i], 0.0) for i in range(3)])


def placo_urdf(m: KinematicsModel) -> str:
    """The URDF of ``m`` as PlaCo gets it: :func:`hybrid_qp.robot.urdf.to_urdf`, with each
    unbounded (``continuous``) joint written ``revolute`` with the +-1e10 limits
    KinematicsModel gives it.

    Pinocchio loads a continuous joint as (cos, sin), nq = 2, and PlaCo's joint-limit rows
    take ``q[-(nv - 6):]`` as the joint positions, which holds only when every joint has
    nq = nv (it would misalign every limit after the first wheel). As revolute joints the
    model is the one pink gets (``sim.model``: 1-dof wheels with +-1e10 limits).
    """
    text = to_urdf(m.description).replace('type="continuous"', 'type="revolute"')
    return re.sub(r"<limit effort=", '<limit lower="-1e10" upper="1e10" effort=', text)


def placo_steps(m: KinematicsModel, steps: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """The walking steps as arrays for ``placo_harness.py`` (names in URDF spelling).

    ``q`` (N, nq): floating base (xyz, quaternion xyzw) + joints in the URDF model's order;
    ``dt`` (N,); ``legs`` (L,) leg-end frames; ``swing`` (N,) index into ``legs`` (the others
    are stance); ``v_swing`` (N, 3) the swing foot's target velocity in its own frame (the
    target position is its position + R v dt, pink's target); ``posture_joints`` /
    ``posture`` the posture target (q0, pink's); ``frame_pos`` (N, L, 3) the leg ends' world
    positions from ``m``, which the harness checks its model against; ``t`` (N,).
    """
    umodel = pin.buildModelFromXML(placo_urdf(m), pin.JointModelFreeFlyer())
    iq = np.array([umodel.joints[umodel.getJointId(urdf_name(n, "joint"))].idx_q
                   for n in m.joint_names])
    legs = [li.limb.name for li in m.legs]
    model = copy.deepcopy(m.model)
    data = model.createData()
    fids = [model.getFrameId(f"{leg}/end") for leg in legs]
    n = len(steps)
    q = np.zeros((n, umodel.nq))
    frame_pos = np.zeros((n, len(legs), 3))
    for i, r in enumerate(steps):
        T = pin.SE3(r["R"], np.zeros(3))
        q[i, :7] = pin.SE3ToXYZQUAT(T)
        q[i, iq] = r["qj"]
        pin.framesForwardKinematics(model, data, m.full_q(r["qj"], T))
        frame_pos[i] = [data.oMf[f].translation for f in fids]
    return dict(
        q=q, dt=np.array([r["dt"] for r in steps], dtype=float),
        t=np.array([r["t"] for r in steps], dtype=float),
        legs=np.array([urdf_name(f"{leg}/end") for leg in legs]),
        swing=np.array([legs.index(r["part"].swing) for r in steps], dtype=int),
        v_swing=np.array([swing_velocity(r) for r in steps]).reshape(n, 3),
        posture_joints=np.array([urdf_name(j, "joint") for j in m.joint_names]),
        posture=np.asarray(m.q0, dtype=float),
        posture_weight=np.array(PLACO_POSTURE_COST ** 2),
        frame_pos=frame_pos)


def write_placo_steps(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """Write :func:`placo_steps`' arrays as an ``.npz`` (no pickles: strings are unicode)."""
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def placo_python(venv: str | Path | None = None) -> Path:
    """The PlaCo venv's python: ``venv``, else ``$HYBRID_QP_PLACO_VENV``, else the default."""
    root = Path(venv or os.environ.get(PLACO_VENV_ENV) or PLACO_DEFAULT_VENV)
    return root / "bin" / "python"


def time_placo(sim: Simulation, rec: list[dict[str, Any]],
               venv: str | Path | None = None) -> dict[str, Any] | None:
    """PlaCo's KinematicsSolver on the walking steps (the list pink gets), in its own venv.

    Writes the URDF and the steps to a scratch folder and runs ``placo_harness.py`` with the
    venv's python (``bash benchmarks/placo_venv.sh`` makes it); None, with the reason on
    stderr, when the venv or the steps are missing or the harness fails.
    """
    python = placo_python(venv)
    if not python.exists():
        print(f"PlaCo skipped: no venv python at {python} (bash benchmarks/placo_venv.sh, "
              f"or --placo-venv / ${PLACO_VENV_ENV})", file=sys.stderr)
        return None
    steps = walking_steps(rec)
    if not steps:
        print("PlaCo skipped: no walking step with a swing leg", file=sys.stderr)
        return None
    with tempfile.TemporaryDirectory(prefix="hybrid_qp_placo_") as scratch:
        d = Path(scratch)
        (d / "robot.urdf").write_text(placo_urdf(sim.model))
        write_placo_steps(d / "steps.npz", placo_steps(sim.model, steps))
        proc = subprocess.run([str(python), str(PLACO_HARNESS), "--urdf", str(d / "robot.urdf"),
                               "--steps", str(d / "steps.npz"), "--out", str(d / "out.json")],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            print(f"PlaCo skipped: the harness failed ({proc.returncode}):\n{proc.stderr}",
                  file=sys.stderr)
            return None
        out = json.loads((d / "out.json").read_text())
    reused, rebuilt = out["reused"], out["rebuilt"]
    return dict(formulation="placo.KinematicsSolver", solver=f"placo {out['placo_version']}",
                placo_version=out["placo_version"], pinocchio_version=out["pinocchio_version"],
                steps=len(reused["times"]), same_steps_as_pink=True,
                total=_stats(reused["times"]), rebuilt_per_step=_stats(rebuilt["times"]),
                stance_velocity_residual_max=reused["stance_velocity_residual_max"],
                stance_velocity_residual_median=reused["stance_velocity_residual_median"],
                limit_violation_steps=reused["limit_violation_steps"],
                failures=reused["failures"], solvers_built=reused["solvers_built"],
                model_check_max_m=out["model_check_max_m"],
                regularization=out["regularization"], posture_weight=out["posture_weight"])


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    py = platform.python_version()
    return f"{platform.platform()}, {cpu}, {os.cpu_count()} cores, Python {py}"


def to_markdown(result: dict[str, Any], command: str) -> str:
    lines = [f"Command: `{command}`  ", f"Machine: {result['machine']}  ",
             f"Replayed {result['steps']} recorded control steps of `{result['scenario']}` "
             f"({result['walking_steps']} in walking with a swing leg); times are medians / p99 "
             "in microseconds, measured in one run.", "",
             "| formulation | solver | engine | kinematics | build | solve | other "
             "| step total (median) | step total (p99) | walking steps (median) | solve share "
             "| active ineq. | failures |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in result["formulations"]:
        w = r.get("walking")
        walk = f"{w['median_us']:.0f}" if w else "n/a"
        lines.append(f"| {r['formulation']} | {r['solver']} | {r.get('engine', 'pinocchio')} "
                     f"| {r['kin']['median_us']:.0f} | {r['build']['median_us']:.0f} "
                     f"| {r['solve']['median_us']:.0f} | {r['other']['median_us']:.0f} "
                     f"| {r['total']['median_us']:.0f} | {r['total']['p99_us']:.0f} | {walk} "
                     f"| {100 * r['solve_share']:.0f} % | {100 * r['active_fraction']:.1f} % "
                     f"| {r['failures']} |")
    p = result.get("pink")
    if p:
        lines += ["", f"pink baseline on the {p['steps']} walking steps (same model, stance feet "
                  "as equality constraints, swing-foot task, posture task, configuration and "
                  "velocity limits, daqp): step median "
                  f"{p['total']['median_us']:.0f} us, p99 {p['total']['p99_us']:.0f} us; "
                  f"stance-foot velocity residual max {p['stance_velocity_residual_max']:.2e} "
                  f"(median {p['stance_velocity_residual_median']:.2e}) m/s or rad/s; "
                  f"steps ending beyond a joint limit: {p['limit_violation_steps']}."]
        for label, pool in (("QP", [r for r in result["formulations"]
                                    if r["solver"] != "pinv" and r.get("walking")]),
                            ("pinv", [r for r in result["formulations"]
                                      if r["solver"] == "pinv" and r.get("walking")])):
            if not pool:
                continue
            best = min(pool, key=lambda r: r["walking"]["median_us"])
            lines.append(f"Fastest {label} step on the same walking steps "
                         f"({best['formulation']}): {best['walking']['median_us']:.0f} us = "
                         f"{best['walking']['median_us'] / p['total']['median_us']:.2f} x "
                         "pink's.")
    lines += placo_markdown(result)
    return "\n".join(lines)


def placo_markdown(result: dict[str, Any]) -> list[str]:
    """The PlaCo line of :func:`to_markdown` (empty without a PlaCo result)."""
    pl, p = result.get("placo"), result.get("pink")
    if not pl:
        return []
    same = (f"the same {pl['steps']} walking steps as pink (one list)" if p
            and p["steps"] == pl["steps"] else f"the {pl['steps']} walking steps")
    lines = ["", f"PlaCo baseline ({pl['solver']}, its own venv, pinocchio "
             f"{pl['pinocchio_version']}) on {same}: stance feet as hard frame tasks, swing "
             "foot as a soft position task with pink's target, posture (weight 1e-6 = pink's "
             "cost squared), joint and velocity limits, one solve per step, one solver per "
             f"support phase reused: step median {pl['total']['median_us']:.0f} us, p99 "
             f"{pl['total']['p99_us']:.0f} us (solver rebuilt every step: "
             f"{pl['rebuilt_per_step']['median_us']:.0f} us); stance-foot velocity residual "
             f"max {pl['stance_velocity_residual_max']:.2e} "
             f"(median {pl['stance_velocity_residual_median']:.2e}); steps ending beyond a "
             f"joint limit: {pl['limit_violation_steps']}; failures: {pl['failures']}."]
    if p:
        lines.append(f"pink / PlaCo step medians: "
                     f"{p['total']['median_us'] / pl['total']['median_us']:.1f} x.")
    for label, pool in (("QP", [r for r in result["formulations"]
                                if r["solver"] != "pinv" and r.get("walking")]),
                        ("pinv", [r for r in result["formulations"]
                                  if r["solver"] == "pinv" and r.get("walking")])):
        if pool:
            best = min(pool, key=lambda r: r["walking"]["median_us"])
            lines.append(f"Fastest {label} step on the same walking steps "
                         f"({best['formulation']}): {best['walking']['median_us']:.0f} us = "
                         f"{best['walking']['median_us'] / pl['total']['median_us']:.2f} x "
                         "PlaCo's.")
    return lines


def splice(md_path: Path, section: str, body: str) -> None:
    start, end = f"<!-- bench:{section}:start -->", f"<!-- bench:{section}:end -->"
    text = md_path.read_text() if md_path.exists() else "# Benchmark results\n"
    block = f"{start}\n{body}\n{end}"
    if start in text and end in text:
        a, b = text.index(start), text.index(end) + len(end)
        text = text[:a] + block + text[b:]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    write_text_atomic(md_path, text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="short_bump")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--formulations", nargs="*", default=DEFAULT_FORMULATIONS)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", default="benchmarks/results/step_time.json")
    ap.add_argument("--results-md", default=None)
    ap.add_argument("--placo-venv", default=None,
                    help=f"PlaCo's venv (default ${PLACO_VENV_ENV}, else benchmarks/.venv-placo)")
    args = ap.parse_args(argv)
    sim, rec = record_problems(args.scenario, args.duration)
    result: dict[str, Any] = dict(scenario=args.scenario, duration=args.duration,
                                  steps=len(rec), machine=machine(),
                                  walking_steps=sum(r["part"].swing is not None for r in rec),
                                  formulations=[])
    for name in args.formulations:
        r = time_formulation(sim, rec, name, args.repeats)
        result["formulations"].append(r)
        print(f"{name:28s} total median {r['total']['median_us']:8.0f} us  p99 "
              f"{r['total']['p99_us']:8.0f} us  active {100 * r['active_fraction']:5.1f} %",
              file=sys.stderr)
    result["pink"] = time_pink(sim, rec)
    result["placo"] = time_placo(sim, rec, args.placo_venv)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out, result)
    command = "python benchmarks/step_time.py " + " ".join(argv if argv is not None
                                                            else sys.argv[1:])
    md = to_markdown(result, command)
    print(md)
    if args.results_md:
        splice(Path(args.results_md), "step_time", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
