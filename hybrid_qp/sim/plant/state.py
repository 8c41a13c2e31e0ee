"""What the plant returns: its true state, the diagnostics of a step, the controller's view.

Conventions: poses are ``pinocchio.SE3`` in the world frame W (``T_world_B`` maps body
coordinates to W); per-leg tuples follow ``model.legs``; joint vectors follow
``model.joint_names``; body twists are LOCAL ``(v, w)`` in B. Units: [m], [rad], [s].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

__all__ = ["MODES", "ContactNormals", "Measurement", "PhysicsSample", "PlantState", "PlantStep",
           "copy_pose"]

MODES: tuple[str, ...] = ("rolling", "walking")


def copy_pose(T: pin.SE3 | None) -> pin.SE3 | None:
    """A copy of an optional pose (``None`` stays ``None``)."""
    return None if T is None else pin.SE3(T)


def _copy_array(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else a.copy()


@dataclass(frozen=True)
class ContactNormals:
    """Upward unit terrain normals at a state's contacts, kept for the next step.

    Attributes:
        at: (n_legs, 3) normals at the stance contacts of this state (``e_z`` rows for the
            other legs).
        before: (n_legs, 3) those of the state it was stepped from (``at`` again when that
            one had none): with ``at`` they extrapolate the warm start of the next wheel
            contact fixed point.
    """

    at: np.ndarray
    before: np.ndarray

    def copy(self) -> ContactNormals:
        return ContactNormals(self.at.copy(), self.before.copy())


@dataclass(frozen=True)
class PlantState:
    """The true state of the simulated robot.

    Attributes:
        t: Time [s].
        T_world_B: Body pose in the world.
        qj: (n_joints,) joint positions [rad or m], ``model.joint_names`` order.
        mode: ``"rolling"`` or ``"walking"``.
        stance: Per leg (``model.legs`` order): the leg is in stance (its wheel on the
            ground in rolling, its foot planted in walking), as commanded by the gait.
        footholds: Per leg: world pose of the leg-end frame while planted (walking stance
            legs), else ``None``: for a leg with a wheel the leg-end pose itself (its locked
            disc touches at ``wheel_contacts``), for a point foot that pose with its origin
            snapped vertically onto the terrain.
        wheel_contacts: Per leg: (3,) world contact point of the wheel disc (stance legs
            with a wheel, in both modes; for a lifted wheel its point nearest the terrain),
            else ``None``.
        support: Per leg: the leg actually carries the robot (a stance leg that is not
            lifted).
        v_B: (6,) body twist over the last step, LOCAL ``(v, w)`` in B [m/s, rad/s]:
            ``log6(T_prev^-1 T) / dt`` (zeros after :meth:`Plant.settle`). The plant uses it
            only to warm-start the next closure.
        qj_dot: (n_joints,) joint rates over the last step ``(qj - qj_prev) / dt`` [rad/s
            or m/s]: commanded (after saturation and clamping) for active and wheel joints,
            resolved for passive ones (zeros after :meth:`Plant.settle`).
        normals: The terrain normals at the contacts as the accepted closure that produced
            this state last evaluated them; ``None`` when no accepted closure produced it
            (after :meth:`Plant.settle` or a failed step). The next step takes its rolling
            directions and tangent bases from them instead of recomputing them.

    ``normals`` is held on the state rather than in a plant-side cache keyed on the state
    object: a step is then a function of the state it is given (a :meth:`copy` steps exactly
    like the original, and no other state can be mistaken for it).
    """

    t: float
    T_world_B: pin.SE3
    qj: np.ndarray
    mode: str
    stance: tuple[bool, ...]
    footholds: tuple[pin.SE3 | None, ...]
    wheel_contacts: tuple[np.ndarray | None, ...]
    support: tuple[bool, ...]
    v_B: np.ndarray = field(default_factory=lambda: np.zeros(6))
    qj_dot: np.ndarray | None = None
    normals: ContactNormals | None = None

    def contact_points(self, legs: list[int] | tuple[int, ...]) -> np.ndarray:
        """(len(legs), 3) world contact points [m] of stance legs: the disc point of a leg
        with a wheel (``wheel_contacts``), else its foothold's origin.

        Raises:
            ValueError: A leg of ``legs`` has no contact point (not in stance).
        """
        out = []
        for i in legs:
            c = self.wheel_contacts[i]
            if c is None and self.footholds[i] is not None:
                c = self.footholds[i].translation
            if c is None:
                raise ValueError(f"leg {i} has no contact point (not in stance)")
            out.append(np.asarray(c, dtype=float))
        return np.array(out).reshape(len(out), 3)

    def copy(self) -> PlantState:
        """A deep copy (poses and arrays copied)."""
        return PlantState(
            t=self.t, T_world_B=pin.SE3(self.T_world_B), qj=self.qj.copy(), mode=self.mode,
            stance=self.stance, footholds=tuple(copy_pose(F) for F in self.footholds),
            wheel_contacts=tuple(_copy_array(c) for c in self.wheel_contacts),
            support=self.support, v_B=self.v_B.copy(), qj_dot=_copy_array(self.qj_dot),
            normals=None if self.normals is None else self.normals.copy())


@dataclass(frozen=True)
class PhysicsSample:
    """What only a physics plant measures over one step (:mod:`hybrid_qp.sim.mujoco`).

    Attributes:
        torque: (n_joints,) actuator torque [N m] (force [N] for prismatic joints) averaged
            over the step's physics substeps (NaN for a joint without an actuator: locked).
        slip: (n_legs,) tangential speed [m/s] of the leg's contact point (the wheel disc or
            foot point at the normal-force-weighted centre of its terrain contacts) at the
            end of the step; NaN for a leg without contact.
        normal_force: (n_legs,) total terrain normal force on the leg end [N] at the end of
            the step (0 without contact).
    """

    torque: np.ndarray
    slip: np.ndarray
    normal_force: np.ndarray


@dataclass(frozen=True)
class PlantStep:
    """The result of one :meth:`Plant.step`.

    Attributes:
        state: The new state.
        contact_residual: Max over carrying contacts of the unsatisfiable part of the
            contact closure [m]: wheel slip (rolling) or tangential foot mismatch (walking).
        height_error: Max ``|contact z - h(x, y)|`` over carrying contacts [m].
        limit_violations: Commanded positions beyond their limits this step (clamped).
        limit_worst: Largest excess of a command over a limit [rad or m] (0 if none).
        rate_violations: Commanded joints whose rate command exceeded its velocity limit by
            more than :data:`~hybrid_qp.tolerances.RATE_TOL` (relative) this step
            (saturated at the limit).
        rate_worst: Largest ``|commanded rate| / velocity limit`` over the commanded joints
            [-] (saturated or not; 0 when no joint is commanded).
        rate_saturated: Names of those joints (``model.joint_names`` order).
        iterations: Gauss-Newton iterations spent (all candidate solves).
        converged: The closure converged.
        lifted: Names of the stance legs whose contact is open (gap > ``carry_tol``).
        max_gap: Largest gap of a lifted stance leg [m] (0 if none).
        touched_down: Names of the legs not in the commanded stance that the step would
            have pushed into the terrain (walking): they touched down and are in the new
            state's stance (:meth:`Plant.step`).
        physics: A physics plant's per-step measurements (None for the kinematic plant).
    """

    state: PlantState
    contact_residual: float
    height_error: float
    limit_violations: int
    limit_worst: float
    rate_violations: int
    rate_worst: float
    rate_saturated: tuple[str, ...]
    iterations: int
    converged: bool
    lifted: tuple[str, ...]
    max_gap: float
    touched_down: tuple[str, ...] = ()
    physics: PhysicsSample | None = None


@dataclass(frozen=True)
class Measurement:
    """The controller's view of the state: the state with roll/pitch (IMU) noise.

    Attributes:
        t: Time [s].
        mode: ``"rolling"`` or ``"walking"``.
        T_world_B: Measured body pose (attitude from the noisy roll/pitch and the true yaw).
        qj: (n_joints,) joint positions (encoders: exact).
        stance: Per leg, as in :class:`PlantState`.
        footholds: Per leg, as in :class:`PlantState`.
        roll, pitch, yaw: Measured attitude [rad] (``R = Rz(yaw) Ry(pitch) Rx(roll)``).
    """

    t: float
    mode: str
    T_world_B: pin.SE3
    qj: np.ndarray
    stance: tuple[bool, ...]
    footholds: tuple[pin.SE3 | None, ...]
    roll: float
    pitch: float
    yaw: float
