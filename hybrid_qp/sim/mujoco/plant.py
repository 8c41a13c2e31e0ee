"""The MuJoCo plant: the same API and dataclasses as :class:`hybrid_qp.sim.plant.Plant`,
with rigid-body dynamics and MuJoCo's soft contacts in place of the kinematic closure.

The model is :func:`~hybrid_qp.sim.mujoco.mjcf.to_mjcf` of the robot on the true terrain
(parameters: :class:`~hybrid_qp.sim.mujoco.options.MujocoOptions`). MuJoCo is stateful: the
plant keeps its ``MjData``, and :meth:`MujocoPlant.step` advances from that internal state;
the ``state`` argument must be the last state the plant returned (checked by its time ``t``;
any other raises :class:`~hybrid_qp.exceptions.ConfigError`), it is not re-loaded.

Servos (the controller's commands, per joint role and mode):

* ``active``: the commanded rate is saturated at the velocity limit and integrated into the
  servo reference ``q_ref += q_dot dt`` (clamped to the limits) exactly as the kinematic plant
  integrates its joints (same :data:`~hybrid_qp.tolerances.RATE_TOL` /
  :data:`~hybrid_qp.tolerances.LIMIT_TOL` counting of rate and limit violations); a position
  servo ``tau = kp (q_ref - q) + kv (q_dot_cmd - q_dot)`` tracks the reference, interpolated
  linearly over the physics substeps of the step;
* ``wheel``: rolling, a velocity servo ``tau = wheel_kv (q_dot_cmd - q_dot)``; walking,
  held at the angle it had when walking began (``lock_kp``, ``lock_kv``);
* ``passive``: compliant in the mode (the description's ``compliant``), a spring-damper
  towards ``q0`` (``passive_stiffness``, ``passive_damping``); otherwise held at the angle it
  had when the mode began (a brake: ``lock_kp``, ``lock_kv``);
* ``locked``: no MuJoCo joint (welded at ``q0``).

State read from MuJoCo (:class:`~hybrid_qp.sim.plant.state.PlantState`): the free joint's
pose is ``T_world_B``; joint positions ``qj`` (locked joints at ``q0``); ``v_B`` the LOCAL body
twist ``(R^T v, w)``; ``qj_dot`` the joint velocities; a leg carries (``support``) when the
terrain's normal force on its disc / foot exceeds ``force_threshold`` or its clearance is
within ``carry_gap`` (:mod:`~hybrid_qp.sim.mujoco.options`: a four-legged stance rocks on
its diagonals by a millimetre or two); ``wheel_contacts`` the
force-weighted centre of its contacts (a stance wheel without contact: its disc's lowest
point, :mod:`~hybrid_qp.sim.plant.clearance`); ``footholds`` (walking stance legs) the
leg-end pose (a point foot's origin snapped onto the terrain). A swing leg the terrain pushes
(walking) is in the new state's stance and named in ``touched_down``.

Diagnostics (:class:`~hybrid_qp.sim.plant.state.PlantStep`): ``contact_residual`` = max over
carrying legs of slip speed x ``dt`` [m] (the distance the contact slid, at the step's end
speed); ``height_error`` = the deepest penetration of a carrying contact (MuJoCo's
``-dist``) [m]; ``lifted`` / ``max_gap`` the stance legs without force and their largest
clearance; ``iterations`` the physics substeps; ``converged`` False when MuJoCo raised a
warning this step (instability, solver, contact buffer) or the state became non-finite, in
which case the previous physics state is restored (the run goes on; the runner reports it).
``physics`` (:class:`~hybrid_qp.sim.plant.state.PhysicsSample`): torques, slip speeds and
normal forces. Faults: IMU noise (:meth:`measure`) and a stuck joint as in the kinematic
plant; wheel slip is the physics' own (the slip fault is rejected).
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
import pinocchio as pin

from hybrid_qp.exceptions import ConfigError
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.mujoco.mjcf import compile_model, to_mjcf
from hybrid_qp.sim.mujoco.options import MujocoOptions
from hybrid_qp.sim.plant.actuation import clamp_to_limits, commanded_joints, measure, saturate
from hybrid_qp.sim.plant.arguments import (
    check_dt,
    check_joint_vector,
    check_mode,
    check_pose,
    check_stance,
    check_state,
)
from hybrid_qp.sim.plant.clearance import leg_clearance
from hybrid_qp.sim.plant.options import PlantOptions
from hybrid_qp.sim.plant.state import Measurement, PhysicsSample, PlantState, PlantStep
from hybrid_qp.sim.terrain import Terrain

__all__ = ["MujocoPlant"]

LOG = logging.getLogger("hybrid_qp.sim.mujoco")


def _log_warning(message: str) -> None:
    """MuJoCo's warning handler: to the log (its default appends to ``MUJOCO_LOG.TXT`` in the
    working directory). The plant sees warnings through ``MjData.warning`` either way."""
    LOG.warning("MuJoCo: %s", message.strip())


class MujocoPlant:
    """The robot simulated by MuJoCo (see the module docstring).

    Args:
        model: The kinematics model (its description is the robot).
        terrain: The true terrain.
        options: Physical parameters (default :class:`MujocoOptions`).
        faults: IMU noise and stuck joint as :class:`PlantOptions` (its tolerances are not
            used; ``wheel_slip`` must be 0).

    Attributes:
        leg_names: Leg names in ``model.legs`` order.
        mj_model, mj_data: The MuJoCo model and data.
        n_substeps_per: Substeps of the last step.

    Raises:
        ConfigError: Bad options, a wheel-slip fault, an unknown stuck joint.
        ImportError: ``mujoco`` is not installed.
    """

    def __init__(self, model: KinematicsModel, terrain: Terrain,
                 options: MujocoOptions | None = None,
                 faults: PlantOptions | None = None) -> None:
        import mujoco

        self._mujoco = mujoco
        mujoco.set_mju_user_warning(_log_warning)
        self.model = model
        self.terrain = terrain
        self.options = MujocoOptions() if options is None else options
        if not isinstance(self.options, MujocoOptions):
            raise ConfigError("expected a MujocoOptions", "MujocoPlant", "options",
                              self.options)
        self.faults = PlantOptions() if faults is None else faults
        f = self.faults
        if f.faults and (f.wheel_slip > 0.0 or f.wheel_slip_noise > 0.0):
            raise ConfigError("the MuJoCo plant's wheels slip by physics: the wheel-slip "
                              "fault applies to the kinematic plant only", "MujocoPlant",
                              "faults.wheel_slip", f.wheel_slip)
        self._stuck: int | None = None
        if f.stuck_joint is not None:
            if f.stuck_joint not in model.joint_names:
                raise ConfigError(f"unknown joint {f.stuck_joint!r}", "MujocoPlant",
                                  "stuck_joint", f.stuck_joint)
            self._stuck = model.joint_names.index(f.stuck_joint)
        self._imu_rng = np.random.default_rng(f.imu_seed)
        self.mjcf = to_mjcf(model.description, self.options, terrain)
        self.mj_model = compile_model(self.mjcf)
        self.mj_data = mujoco.MjData(self.mj_model)
        m = self.mj_model
        self.leg_names: tuple[str, ...] = tuple(li.limb.name for li in model.legs)
        self._has = np.array([nm is not None for nm in self.mjcf.joints])
        self._qadr = np.array([m.jnt_qposadr[m.joint(nm).id] if nm else 0
                               for nm in self.mjcf.joints], dtype=int)
        self._vadr = np.array([m.jnt_dofadr[m.joint(nm).id] if nm else 0
                               for nm in self.mjcf.joints], dtype=int)
        self._act = np.array([m.actuator(nm).id if nm else -1 for nm in self.mjcf.joints],
                             dtype=int)
        self._jidx = np.flatnonzero(self._has)          # model joints with an actuator
        self._aidx = self._act[self._jidx]
        roles = np.array(model.roles)
        self._roles = roles
        self._commanded = commanded_joints(model)
        self._compliant = {mode: np.array([j.compliant_in(mode) for j in model.joints])
                           for mode in ("rolling", "walking")}
        self._terrain_geom = m.geom("terrain").id
        self._leg_geom = {}
        self._leg_body = np.zeros(self.n_legs, dtype=int)
        for i, li in enumerate(model.legs):
            gname = li.limb.name + ("/disc" if li.wheel is not None else "/foot")
            gid = m.geom(gname).id
            self._leg_geom[gid] = i
            self._leg_body[i] = m.geom_bodyid[gid]
        self._body_geom = m.geom("B/box").id
        self._warn0 = 0
        self._q_ref = model.q0.copy()
        self._hold = model.q0.copy()
        self._mode = "rolling"
        self._last_t: float | None = None
        self._torque_sum = np.zeros(m.nu)
        self.crashed = False   # the body box touched the terrain (a crash) at some step

    @property
    def n_legs(self) -> int:
        return len(self.leg_names)

    # ------------------------------------------------------------------ servos
    def _set_mode(self, mode: str) -> None:
        """Servo gains of ``mode``; held joints hold their present angle."""
        o = self.options
        m = self.mj_model
        q = self._read_qj()
        for j in self._jidx:
            a = self._act[j]
            role = self._roles[j]
            if role == "active":
                kp, kv = o.kp, o.kv
            elif role == "wheel" and mode == "rolling":
                m.actuator_gainprm[a, 0] = o.wheel_kv
                m.actuator_biasprm[a, :3] = (0.0, 0.0, -o.wheel_kv)
                continue
            elif role == "passive" and self._compliant[mode][j]:
                kp, kv = o.passive_stiffness, o.passive_damping
            else:  # a held wheel or a braked passive joint
                kp, kv = o.lock_kp, o.lock_kv
                if role == "wheel" or self._mode != mode or self._last_t is None:
                    self._hold[j] = q[j]
            m.actuator_gainprm[a, 0] = kp
            m.actuator_biasprm[a, :3] = (0.0, -kp, -kv)
        self._mode = mode

    def _ctrl(self, q_ref: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """(nu,) actuator inputs for references ``q_ref`` and feed-forward ``rate``."""
        o = self.options
        mode = self._mode
        u = np.empty(self.model.n_joints)
        for j in self._jidx:
            role = self._roles[j]
            if role == "active":
                u[j] = q_ref[j] + (o.kv / o.kp) * rate[j]
            elif role == "wheel" and mode == "rolling":
                u[j] = rate[j]
            elif role == "passive" and self._compliant[mode][j]:
                u[j] = self.model.q0[j]
            else:
                u[j] = self._hold[j]
        out = np.zeros(self.mj_model.nu)
        out[self._aidx] = u[self._jidx]
        return out

    # ------------------------------------------------------------------ reading MuJoCo
    def _read_qj(self) -> np.ndarray:
        q = self.model.q0.copy()
        q[self._jidx] = self.mj_data.qpos[self._qadr[self._jidx]]
        return q

    def _read_pose(self) -> pin.SE3:
        qp = self.mj_data.qpos
        w, x, y, z = qp[3:7]
        R = pin.Quaternion(float(w), float(x), float(y), float(z)).normalized().matrix()
        return pin.SE3(R, np.array(qp[:3], dtype=float))

    def _contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
        """Per leg: total normal force [N], force-weighted contact point (L, 3), slip speed
        [m/s] (NaN without contact), deepest penetration [m]; and whether the body box
        touches the terrain."""
        mj = self._mujoco
        m, d = self.mj_model, self.mj_data
        L = self.n_legs
        fn = np.zeros(L)
        pt = np.zeros((L, 3))
        pen = np.zeros(L)
        normal = np.zeros((L, 3))
        crash = False
        f6 = np.zeros(6)
        for k in range(d.ncon):
            c = d.contact[k]
            g1, g2 = int(c.geom1), int(c.geom2)
            if self._terrain_geom not in (g1, g2):
                continue
            other = g2 if g1 == self._terrain_geom else g1
            if other == self._body_geom:
                crash = True
                continue
            i = self._leg_geom.get(other)
            if i is None:
                continue
            mj.mj_contactForce(m, d, k, f6)
            f = max(float(f6[0]), 0.0)
            fn[i] += f
            pt[i] += f * np.asarray(c.pos)
            normal[i] += f * np.asarray(c.frame[:3]) * (1.0 if g1 == self._terrain_geom
                                                         else -1.0)
            pen[i] = max(pen[i], -float(c.dist))
        slip = np.full(L, np.nan)
        v6 = np.zeros(6)
        for i in range(L):
            if fn[i] <= 0.0:
                continue
            pt[i] /= fn[i]
            b = int(self._leg_body[i])
            mj.mj_objectVelocity(m, d, mj.mjtObj.mjOBJ_BODY, b, v6, 0)
            v = v6[3:] + np.cross(v6[:3], pt[i] - d.xpos[b])
            nrm = normal[i] / max(np.linalg.norm(normal[i]), 1e-12)
            slip[i] = float(np.linalg.norm(v - np.dot(v, nrm) * nrm))
        return fn, pt, slip, pen, crash

    def _warnings(self) -> int:
        return int(sum(int(w.number) for w in self.mj_data.warning))

    def _build(self, mode: str, stance: tuple[bool, ...], fn: np.ndarray, pt: np.ndarray
               ) -> tuple[PlantState, Any]:
        """The PlantState of the present MuJoCo state, and the clearances."""
        T = self._read_pose()
        qj = self._read_qj()
        d = self.mj_data
        R = T.rotation
        v_B = np.concatenate([R.T @ d.qvel[:3], d.qvel[3:6]])
        qd = np.zeros(self.model.n_joints)
        qd[self._jidx] = d.qvel[self._vadr[self._jidx]]
        clear = leg_clearance(self.model, self.terrain, qj, T)
        thr, gap = self.options.force_threshold, self.options.carry_gap
        support = tuple(bool(stance[i] and (fn[i] > thr or clear.clearance[i] <= gap))
                        for i in range(self.n_legs))
        wc: list[np.ndarray | None] = [None] * self.n_legs
        fh: list[pin.SE3 | None] = [None] * self.n_legs
        for i, li in enumerate(self.model.legs):
            if not stance[i]:
                continue
            has_wheel = li.wheel is not None
            if has_wheel:
                wc[i] = pt[i].copy() if fn[i] > thr else clear.point[i].copy()
            if mode == "walking":
                E = self.model.frame_pose(li.end_frame, qj, T)
                if not has_wheel:
                    p = E.translation.copy()
                    p[2] = float(self.terrain.height(p[0], p[1]))
                    E = pin.SE3(E.rotation.copy(), p)
                fh[i] = E
        st = PlantState(t=float(d.time), T_world_B=T, qj=qj, mode=mode, stance=stance,
                        footholds=tuple(fh), wheel_contacts=tuple(wc), support=support,
                        v_B=v_B, qj_dot=qd, normals=None)
        return st, clear

    # ------------------------------------------------------------------ public API
    def settle(self, T_world_B_guess: pin.SE3, qj: np.ndarray, mode: str,
               stance: tuple[bool, ...] | list[bool] | None = None) -> PlantState:
        """Place the robot on the terrain and let it settle for ``settle_time``.

        The body is put at the guess, lowered or raised so that its lowest stance contact
        touches, and simulated with every servo holding ``qj`` until it rests; the clock is
        then reset to ``t = 0``.

        Args:
            T_world_B_guess: Initial guess of the body pose.
            qj: (n_joints,) joint positions [rad or m] (the servo references).
            mode: ``"rolling"`` or ``"walking"``.
            stance: Per leg in stance (default: all).

        Returns:
            The state at ``t = 0``.

        Raises:
            ConfigError: On malformed arguments.
        """
        src = "MujocoPlant.settle"
        mj = self._mujoco
        T0 = check_pose(T_world_B_guess, src)
        q = check_joint_vector(qj, "qj", self.model.joint_names, src)
        mode = check_mode(mode, src)
        stn = (True,) * self.n_legs if stance is None \
            else check_stance(stance, self.leg_names, src)
        m, d = self.mj_model, self.mj_data
        mj.mj_resetData(m, d)
        clear = leg_clearance(self.model, self.terrain, q, T0)
        legs = [i for i in range(self.n_legs) if stn[i]] or list(range(self.n_legs))
        dz = -float(np.min(clear.clearance[legs]))
        quat = pin.Quaternion(T0.rotation)
        d.qpos[:3] = T0.translation + np.array([0.0, 0.0, dz])
        d.qpos[3:7] = (quat.w, quat.x, quat.y, quat.z)
        d.qpos[self._qadr[self._jidx]] = q[self._jidx]
        self._last_t = None
        mj.mj_forward(m, d)
        self._q_ref = q.copy()
        self._hold = q.copy()
        self._mode = mode
        self._set_mode(mode)
        self._hold[self._jidx] = q[self._jidx]
        u = self._ctrl(self._q_ref, np.zeros(self.model.n_joints))
        n = int(round(self.options.settle_time / m.opt.timestep))
        for _ in range(n):
            d.ctrl[:] = u
            mj.mj_step(m, d)
        d.time = 0.0
        self._warn0 = self._warnings()
        fn, pt, _, _, _ = self._contacts()
        state, _ = self._build(mode, stn, fn, pt)
        self._last_t = state.t
        return state

    def step(self, state: PlantState, qj_dot_cmd: np.ndarray, dt: float, *,
             mode: str | None = None,
             stance: tuple[bool, ...] | list[bool] | None = None) -> PlantStep:
        """Advance the physics by ``dt`` (``ceil(dt / substep)`` equal substeps).

        Args:
            state: The last state this plant returned (module docstring).
            qj_dot_cmd: (n_joints,) commanded joint rates [rad/s or m/s]; entries of passive
                and locked joints (and of wheels while walking) are ignored.
            dt: Time step [s] (> 0).
            mode: New mode (default: unchanged), applied at the start of the step.
            stance: New per-leg stance (default: unchanged), applied at the start.

        Returns:
            The new state and the step's diagnostics.

        Raises:
            ConfigError: On malformed arguments, or a ``state`` that is not the last one
                returned.
        """
        src = "MujocoPlant.step"
        mj = self._mujoco
        state = check_state(state, src)
        if self._last_t is None or state.t != self._last_t:
            raise ConfigError(f"the MuJoCo plant steps from its own internal state: pass the "
                              f"last state it returned (t = {self._last_t!r}), got t = "
                              f"{state.t!r}", src, "state", state.t)
        qd = check_joint_vector(qj_dot_cmd, "qj_dot_cmd", self.model.joint_names, src)
        dt = check_dt(dt, src)
        new_mode = state.mode if mode is None else check_mode(mode, src)
        new_stance = state.stance if stance is None \
            else check_stance(stance, self.leg_names, src)
        m, d = self.mj_model, self.mj_data
        if new_mode != self._mode:
            self._set_mode(new_mode)
        rate, saturated, rate_worst = saturate(self.model, self._commanded[new_mode], qd)
        f = self.faults
        if f.faults and self._stuck is not None and f.stuck_start <= state.t < f.stuck_end:
            rate[self._stuck] = 0.0
        # the new servo references (the kinematic plant's limit rule, on the references)
        q_new, nviol, worst = clamp_to_limits(self.model, self._q_ref, rate, dt)
        n_sub = max(1, int(math.ceil(dt / self.options.substep - 1e-9)))
        m.opt.timestep = dt / n_sub
        saved = (d.time, d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.qacc_warmstart.copy())
        q_start = self._q_ref
        tsum = np.zeros(m.nu)
        w0 = self._warnings()
        for s in range(1, n_sub + 1):
            d.ctrl[:] = self._ctrl(q_start + (q_new - q_start) * (s / n_sub), rate)
            mj.mj_step(m, d)
            tsum += d.actuator_force
        ok = (self._warnings() == w0 and np.all(np.isfinite(d.qpos))
              and np.all(np.isfinite(d.qvel)) and np.all(np.isfinite(d.qacc)))
        if not ok:  # never let a blown-up state through: restore, report not converged
            d.time, d.qpos[:], d.qvel[:], d.act[:], d.qacc_warmstart[:] = saved
            d.time += dt
            d.qvel[:] = 0.0
            mj.mj_forward(m, d)
        self._q_ref = q_new
        fn, pt, slip, pen, crash = self._contacts()
        self.crashed = self.crashed or crash
        thr = self.options.force_threshold
        touched: list[int] = []
        if new_mode == "walking":
            touched = [i for i in range(self.n_legs) if not new_stance[i] and fn[i] > thr]
            if touched:
                new_stance = tuple(new_stance[i] or i in touched for i in range(self.n_legs))
        new_state, clear = self._build(new_mode, new_stance, fn, pt)
        # the clock is the control clock (no round-off drift of the substep sums)
        new_state = _with_t(new_state, state.t + dt)
        d.time = new_state.t
        self._last_t = new_state.t
        residual, height_err, max_gap = 0.0, 0.0, 0.0
        lifted: list[str] = []
        for i in range(self.n_legs):
            if not new_stance[i]:
                continue
            if new_state.support[i]:
                residual = max(residual, float(slip[i]) * dt)
                height_err = max(height_err, float(pen[i]))
            else:
                lifted.append(self.leg_names[i])
                max_gap = max(max_gap, float(clear.clearance[i]))
        torque = np.full(self.model.n_joints, np.nan)
        torque[self._jidx] = (tsum / n_sub)[self._aidx]
        physics = PhysicsSample(torque=torque, slip=slip, normal_force=fn)
        return PlantStep(state=new_state, contact_residual=residual, height_error=height_err,
                         limit_violations=nviol, limit_worst=worst,
                         rate_violations=len(saturated), rate_worst=rate_worst,
                         rate_saturated=saturated, iterations=n_sub, converged=bool(ok),
                         lifted=tuple(lifted), max_gap=max_gap,
                         touched_down=tuple(self.leg_names[i] for i in touched),
                         physics=physics)

    def measure(self, state: PlantState) -> Measurement:
        """The controller's view of ``state`` (as :meth:`hybrid_qp.sim.plant.Plant.measure`:
        roll and pitch with IMU noise when enabled, the rest exact)."""
        return measure(state, self.faults, self._imu_rng, "MujocoPlant.measure")


def _with_t(s: PlantState, t: float) -> PlantState:
    return PlantState(t=t, T_world_B=s.T_world_B, qj=s.qj, mode=s.mode, stance=s.stance,
                      footholds=s.footholds, wheel_contacts=s.wheel_contacts,
                      support=s.support, v_B=s.v_B, qj_dot=s.qj_dot, normals=s.normals)
