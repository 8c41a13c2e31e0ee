"""The simulated robot: joint integration, then the plant's own contact closure.

The plant is the "real robot" of the simulator. It knows the kinematics model and the
terrain, never the controller (nothing here imports ``hybrid_qp.control`` or
``hybrid_qp.partition``): each :meth:`Plant.step` integrates the commanded rates of the joints
a controller can command, then resolves by its own Gauss-Newton solve
(:mod:`~hybrid_qp.sim.plant.closure`) what no controller commands (body pose, passive
joints, wheel contact points), on the support chosen by
:mod:`~hybrid_qp.sim.plant.support`. Per-leg tuples follow ``model.legs``; nothing is
specific to SILO4.

Joints (by role, see :mod:`hybrid_qp.robot.description`):

* ``active``: the actuators are real ones. The commanded rate saturates at the velocity
  limit of the description, ``q_dot = clip(q_dot_cmd, -v, v)``: a command beyond
  ``v (1 + RATE_TOL)`` (:data:`~hybrid_qp.tolerances.RATE_TOL`) is saturated and counts as a
  rate violation (``rate_violations``, the joints named in ``rate_saturated``); one within
  that margin is round-off, executed as commanded and not counted. ``rate_worst`` is the
  largest ``|q_dot_cmd| / v`` over the commanded joints (saturated or not, 0 when none is
  commanded). Then ``q += q_dot dt``, clamped to ``[lower, upper]``; every clamp counts as a
  limit violation and its excess is reported (``limit_worst``); a command within
  :data:`~hybrid_qp.tolerances.LIMIT_TOL` of a limit is not a violation.
* ``wheel``: integrated like active joints in ``rolling`` (rate saturated at the wheel's
  velocity limit, position unbounded); locked (held) in ``walking``, where the locked
  wheel is the foot: it still touches with its disc (the contact point and gap of
  rolling, :mod:`~hybrid_qp.sim.plant.contact`), so a mode switch does not move the body.
* ``passive``: never commanded. In each mode, a passive joint is **compliant** when its
  description lists the mode in ``compliant`` (default ``["walking"]``, SILO4's wrists) and
  held where it is otherwise. Compliant joints are unknowns of the closure: in ``walking``
  for the feet that carry the robot, in ``rolling`` for every stance wheel (a rover's
  suspension: the wheel conforms to the ground, see :mod:`~hybrid_qp.sim.plant.support`);
  those of a leg out of stance spring back towards ``q0`` with time constant
  ``passive_relax``; those of a lifted leg are held.
* ``locked``: held.

Diagnostics of a step (:class:`~hybrid_qp.sim.plant.state.PlantStep`): rolling,
``contact_residual`` = max over carrying wheels of the norm of the two no-slip residuals at
the solution [m] (the slip the kinematics forces, 0 when the steering is consistent);
walking, the max over carrying feet of the tangential slip this step of the point at the
previous contact (a locked wheel's rim point, a point foot's origin) [m]. After the solve
every walking stance foot is **re-planted** where it is (its foothold becomes its resolved
leg-end pose, a point foot's snapped onto the terrain; a wheel leg's contact point becomes
its resolved disc point): a slip is permanent, not elastic, and a lifted stance foot's
foothold follows it. Lifted stance legs are named in ``lifted``, their largest gap in
``max_gap`` (not in ``contact_residual``).

Warm start: the closure starts from the previous step's body twist (``PlantState.v_B``) and
passive joint rates (``PlantState.qj_dot``): with smooth commands one Gauss-Newton step per
control step is typical. ``PlantStep.iterations`` counts the steps of all solves tried.

Failure
-------
Nothing non-finite ever enters the state. When the closure does not converge, the best
finite iterate is still used if its hard residual is within ``touch_tol`` (``converged =
False``); otherwise the previous body pose and passive joints are kept (the integrated
commanded joints are kept too), ``converged = False`` and ``contact_residual`` =
``height_error`` = the unresolved contact mismatch. The runner decides what to do.

Faults (:class:`~hybrid_qp.sim.plant.options.PlantOptions`, all off with ``faults=False``):
wheel slip (a fraction of the commanded wheel rotation lost at the ground, with optional
seeded noise; the wheel joint itself still turns by the full, saturated command), a stuck joint
(its command ignored in a time window; its rate violations are still counted: they are the
controller's) and IMU noise (roll/pitch noise in :meth:`Plant.measure` only).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from hybrid_qp.exceptions import ConfigError
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.plant.actuation import clamp_to_limits, commanded_joints, measure, saturate
from hybrid_qp.sim.plant.arguments import (
    check_dt,
    check_joint_vector,
    check_mode,
    check_pose,
    check_stance,
    check_state,
)
from hybrid_qp.sim.plant.closure import Closure, ClosureSolution
from hybrid_qp.sim.plant.contact import E3, Contacts, Stance
from hybrid_qp.sim.plant.kinematics import PlantKinematics
from hybrid_qp.sim.plant.options import PlantOptions
from hybrid_qp.sim.plant.state import ContactNormals, Measurement, PlantState, PlantStep
from hybrid_qp.sim.plant.support import select_support
from hybrid_qp.sim.terrain import Terrain

__all__ = ["Plant"]


class Plant:
    """The simulated robot (see the module docstring).

    Args:
        model: The kinematics model (its description is the robot).
        terrain: The true terrain.
        options: Tolerances and faults (default :class:`PlantOptions`).

    Attributes:
        leg_names: Leg names in ``model.legs`` order (the order of every per-leg tuple).
        rolling_sign: Per leg ``s_i`` (:mod:`~hybrid_qp.sim.plant.contact`): +1 when the
            physical rolling direction ``a x n`` of a positive wheel rate agrees with the
            leg-end x axis.
        kinematics: The plant's own forward kinematics.
        contacts: The wheel and foot contact model.
        closure: The contact closure.

    Raises:
        ConfigError: When ``options`` is not a PlantOptions or ``options.stuck_joint`` names
            no joint of the model.
    """

    def __init__(self, model: KinematicsModel, terrain: Terrain,
                 options: PlantOptions | None = None) -> None:
        self.model = model
        self.terrain = terrain
        self.options = PlantOptions() if options is None else options
        if not isinstance(self.options, PlantOptions):
            raise ConfigError("expected a PlantOptions", "Plant", "options", self.options)
        o = self.options
        self.kinematics = PlantKinematics(model)
        self.contacts = Contacts(model, terrain, self.kinematics, o.contact_iter)
        self.closure = Closure(model, terrain, self.kinematics, self.contacts, o)
        self.leg_names: tuple[str, ...] = self.contacts.leg_names
        self.rolling_sign: tuple[float, ...] = self.contacts.rolling_sign
        self._commanded = commanded_joints(model)
        self._passive_mask = np.array(model.roles) == "passive"
        self._stuck: int | None = None
        if o.stuck_joint is not None:
            if o.stuck_joint not in model.joint_names:
                raise ConfigError(f"unknown joint {o.stuck_joint!r}; joints: "
                                  + ", ".join(model.joint_names), "PlantOptions",
                                  "stuck_joint", o.stuck_joint)
            self._stuck = model.joint_names.index(o.stuck_joint)
        self._slip_rng = np.random.default_rng(o.slip_seed)
        self._imu_rng = np.random.default_rng(o.imu_seed)

    @property
    def n_legs(self) -> int:
        return len(self.leg_names)

    # ------------------------------------------------------------------ public API
    def settle(self, T_world_B_guess: pin.SE3, qj: np.ndarray, mode: str,
               stance: tuple[bool, ...] | list[bool] | None = None) -> PlantState:
        """Place the robot on the terrain.

        The body height, roll and pitch are solved, starting from the guess, so that the
        stance contacts touch (wheel discs, in both modes; leg-end origins of walking legs
        without a wheel); the body's x, y and yaw are held at the guess's (three soft rows)
        and the joints are kept. With more than three stance legs the support is chosen as
        in a step (a rigid robot on uneven ground rests on three of them).

        Args:
            T_world_B_guess: Initial guess of the body pose.
            qj: (n_joints,) joint positions [rad or m].
            mode: ``"rolling"`` or ``"walking"``.
            stance: Per leg in stance (default: all).

        Returns:
            The state at ``t = 0`` (walking: footholds planted at the stance leg-end poses).

        Raises:
            ConfigError: On malformed arguments.
        """
        src = "Plant.settle"
        T0 = check_pose(T_world_B_guess, src)
        q = check_joint_vector(qj, "qj", self.model.joint_names, src)
        mode = check_mode(mode, src)
        stn = (True,) * self.n_legs if stance is None \
            else check_stance(stance, self.leg_names, src)
        legs = [i for i in range(self.n_legs) if stn[i]]
        st = self.contacts.stance(legs, mode, src)
        st.anchor = (float(T0.translation[0]), float(T0.translation[1]),
                     float(pin.rpy.matrixToRpy(T0.rotation)[2]))
        sol = None
        if legs:
            self.kinematics.forward(T0, q)
            ref = self.kinematics.frames([self.contacts.legs[i].end_frame for i in legs])[1]
            sol, _ = select_support(self.closure, T0, q, st, set(legs), ref)
        ok = sol is not None and sol.finite and sol.hard_max <= self.options.touch_tol
        if sol is not None and ok:
            return self._state(0.0, sol.T, sol.qj, mode, stn, sol, st)
        return self._state(0.0, T0, q, mode, stn, None, st)

    def step(self, state: PlantState, qj_dot_cmd: np.ndarray, dt: float, *,
             mode: str | None = None,
             stance: tuple[bool, ...] | list[bool] | None = None) -> PlantStep:
        """Advance the plant by ``dt``.

        Args:
            state: The current state (not modified).
            qj_dot_cmd: (n_joints,) commanded joint rates [rad/s or m/s]; entries of passive
                and locked joints (and of wheels while walking) are ignored.
            dt: Time step [s] (> 0).
            mode: New mode (default: unchanged), applied at the start of the step.
            stance: New per-leg stance (default: unchanged), applied at the start.

        Returns:
            The new state and the step's diagnostics.

        Raises:
            ConfigError: On malformed arguments (shape, non-finite values, unknown mode,
                a leg without a wheel in stance while rolling).
        """
        src = "Plant.step"
        state = check_state(state, src)
        qd = check_joint_vector(qj_dot_cmd, "qj_dot_cmd", self.model.joint_names, src)
        dt = check_dt(dt, src)
        new_mode = state.mode if mode is None else check_mode(mode, src)
        new_stance = state.stance if stance is None \
            else check_stance(stance, self.leg_names, src)
        o = self.options
        n = self.n_legs
        rate, saturated, rate_worst = saturate(self.model, self._commanded[new_mode], qd)
        q_new, nviol, worst = self._integrate(state, rate, dt)
        if o.passive_relax > 0.0:
            # a leg out of stance: its joints compliant in this mode spring back towards
            # their neutral pose q0 (first order, time constant passive_relax): without it
            # the wrists stay wound up at their limits after a walk and the locked wheels
            # roll tilted and mis-steered
            a = 1.0 - math.exp(-dt / o.passive_relax)
            for i in range(n):
                idx = self.contacts.leg_compliant[new_mode][i]
                if not new_stance[i] and idx.size:
                    q_new[idx] += a * (self.model.q0[idx] - q_new[idx])
        st, sol, iters = self._solve(state, q_new, dt, new_mode, new_stance, src)
        accepted = self._accepted(sol)
        touched: list[int] = []
        if new_mode == "walking" and accepted and sol is not None:
            # a foot the step would push into the ground touches down: it is blocked at the
            # terrain (a contact of the re-solved step, landing where it lands), never inside
            touched = self._penetrating(sol, new_stance, src)
            if touched:
                new_stance = tuple(new_stance[i] or i in touched for i in range(n))
                st, sol, more = self._solve(state, q_new, dt, new_mode, new_stance, src)
                iters += more
                accepted = self._accepted(sol)
        residual, height_err, max_gap = 0.0, 0.0, 0.0
        lifted: list[str] = []
        if sol is None:
            new_state = self._state(state.t + dt, state.T_world_B, q_new, new_mode,
                                    new_stance, None, st)
        elif accepted:
            v_B = np.asarray(pin.log6(state.T_world_B.actInv(sol.T)).vector) / dt
            normals = None
            if sol.ev.normal is not None:
                at = np.zeros((n, 3))
                at[:, 2] = 1.0
                at[st.legs] = sol.ev.normal
                normals = ContactNormals(at, at if state.normals is None else state.normals.at)
            new_state = self._state(state.t + dt, sol.T, sol.qj, new_mode, new_stance, sol,
                                    st, v_B, (sol.qj - state.qj) / dt, normals)
            carrying = set(sol.carrying)
            gap, res = sol.ev.gap.tolist(), sol.ev.res.tolist()
            rank = -1  # of contact j among the soft ones
            for j, i in enumerate(st.legs.tolist()):
                rank += bool(sol.soft[j])
                if j in carrying:
                    height_err = max(height_err, abs(gap[j]))
                    if sol.soft[j]:
                        residual = max(residual, math.hypot(res[2 * rank], res[2 * rank + 1]))
                else:
                    lifted.append(self.leg_names[i])
                    max_gap = max(max_gap, gap[j])
        else:  # keep the previous unresolved part (body pose, passive joints)
            q_res = q_new.copy()
            q_res[self._passive_mask] = state.qj[self._passive_mask]
            new_state = self._state(state.t + dt, state.T_world_B, q_res, new_mode,
                                    new_stance, None, st)
            ev = self.closure.geometry(new_state.T_world_B, q_res, st)
            height_err = float(np.max(np.abs(ev.gap)))
            residual = height_err  # the closure mismatch left unresolved
        return PlantStep(state=new_state, contact_residual=residual, height_error=height_err,
                         limit_violations=nviol, limit_worst=worst,
                         rate_violations=len(saturated), rate_worst=rate_worst,
                         rate_saturated=saturated, iterations=iters,
                         converged=sol is None or sol.converged, lifted=tuple(lifted),
                         max_gap=max_gap,
                         touched_down=tuple(self.leg_names[i] for i in touched))

    def _solve(self, state: PlantState, q_new: np.ndarray, dt: float, mode: str,
               stance: tuple[bool, ...], src: str
               ) -> tuple[Stance, ClosureSolution | None, int]:
        """The contact solve of one step on ``stance`` (joints already integrated)."""
        n = self.n_legs
        legs = [i for i in range(n) if stance[i]]
        st = self.contacts.stance(legs, mode, src)
        ref = self.contacts.targets(state, st, mode) if legs else np.zeros((0, 3))
        if mode == "rolling" and legs:
            dtheta = (q_new - state.qj)[self.contacts.wheel_idx[st.legs]]
            st.adv = np.zeros((st.k, 2))
            st.adv[:, 0] = st.radii * dtheta * (1.0 - self._slip(st.k))
        # the legs that carried keep their soft rows and come first among the support
        # triples, across a mode switch too (a disc touches with the same point in both modes)
        prev_support = {i for i in range(n) if state.support[i]}
        T_guess = state.T_world_B
        if state.mode == mode:  # warm start: constant velocities
            if state.v_B.any():
                T_guess = T_guess * pin.exp6(state.v_B * dt)
            if state.qj_dot is not None:
                st.dq_guess = state.qj_dot * dt
        if not legs:
            return st, None, 0
        sol, iters = select_support(self.closure, T_guess, q_new, st, prev_support, ref)
        return st, sol, iters

    def _accepted(self, sol: ClosureSolution | None) -> bool:
        """A solve whose configuration the step uses: finite, and converged or with its hard
        residual within ``touch_tol`` (module docstring, *Failure*)."""
        return sol is not None and sol.finite and (sol.converged
                                                   or sol.hard_max <= self.options.touch_tol)

    def _penetrating(self, sol: ClosureSolution, stance: tuple[bool, ...], src: str
                     ) -> list[int]:
        """Legs outside ``stance`` whose contact lies below the terrain (by more than
        ``touch_tol``) at the solution."""
        free = [i for i in range(self.n_legs) if not stance[i]]
        if not free:
            return []
        ev = self.closure.geometry(sol.T, sol.qj, self.contacts.stance(free, "walking", src))
        return [i for j, i in enumerate(free) if float(ev.gap[j]) < -self.options.touch_tol]

    def measure(self, state: PlantState) -> Measurement:
        """The controller's view of ``state``: roll and pitch with IMU noise (if enabled).

        Args:
            state: The true state.

        Returns:
            A :class:`Measurement`; position, yaw, joints, stance and footholds are exact.

        Raises:
            ConfigError: When ``state`` is not a PlantState.
        """
        return measure(state, self.options, self._imu_rng, "Plant.measure")

    # ------------------------------------------------------------------ internals
    def _state(self, t: float, T: pin.SE3, qj: np.ndarray, mode: str,
               stance: tuple[bool, ...], sol: ClosureSolution | None, st: Stance,
               v_B: np.ndarray | None = None, qj_dot: np.ndarray | None = None,
               normals: ContactNormals | None = None) -> PlantState:
        """Assemble a state. Walking: every stance leg's foothold = its leg-end pose
        (re-planted; a point foot's snapped onto the terrain) and, for a leg with a wheel,
        its disc contact point; rolling: the disc contact points. ``sol`` (None when the
        closure was not accepted) provides the contact geometry and the support."""
        n = self.n_legs
        fh: list[pin.SE3 | None] = [None] * n
        wc: list[np.ndarray | None] = [None] * n
        sup: set[int] = set()
        if st.k:
            if sol is None:
                ev = self.closure.geometry(T, qj, st)
                carrying = [j for j in range(st.k)
                            if abs(float(ev.gap[j])) <= self.options.carry_tol]
            else:
                ev, carrying = sol.ev, list(sol.carrying)
            sup = {int(st.legs[j]) for j in carrying}
            if mode == "walking":
                ends = self.contacts.end_poses(ev.R, ev.p, st)
                for j, i in enumerate(st.legs):
                    if st.rim[j]:  # the leg-end pose itself; the disc point is the contact
                        fh[int(i)] = ends[j]
                        wc[int(i)] = ev.point[j].copy()
                    else:  # a point foot, snapped: h(p_x, p_y) = p_z - gap
                        fh[int(i)] = pin.SE3(ev.R[j], ev.p[j] - float(ev.gap[j]) * E3)
            else:
                for j, i in enumerate(st.legs):
                    wc[int(i)] = ev.point[j].copy()
        return PlantState(t=float(t), T_world_B=pin.SE3(T), qj=qj.copy(), mode=mode,
                          stance=stance, footholds=tuple(fh), wheel_contacts=tuple(wc),
                          support=tuple(i in sup for i in range(n)),
                          v_B=np.zeros(6) if v_B is None else v_B,
                          qj_dot=np.zeros(self.model.n_joints) if qj_dot is None else qj_dot,
                          normals=normals)

    def _integrate(self, state: PlantState, rate: np.ndarray, dt: float
                   ) -> tuple[np.ndarray, int, float]:
        """Integrate executed rates: ``(qj, limit violations, worst excess)``."""
        o = self.options
        rate = rate.copy()
        if o.faults and self._stuck is not None and o.stuck_start <= state.t < o.stuck_end:
            rate[self._stuck] = 0.0
        return clamp_to_limits(self.model, state.qj, rate, dt)

    def _slip(self, k: int) -> np.ndarray:
        """(k,) slip fractions of the wheels this step."""
        o = self.options
        if not o.faults:
            return np.zeros(k)
        s = np.full(k, o.wheel_slip)  # in [0, 1) (PlantOptions)
        if o.wheel_slip_noise > 0.0:
            s += o.wheel_slip_noise * self._slip_rng.standard_normal(k)
            s = np.clip(s, 0.0, 1.0)
        return s
