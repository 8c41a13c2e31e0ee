"""Wheel and foot contact: stance sets, wheel contact points, normals, soft-contact targets.

Per-leg arrays follow ``model.legs``; points and directions are in the world frame W [m].

Rolling (wheels free; legs rigid but for their joints compliant while rolling)
------------------------------------------------------------------------------
A wheel is a disc of radius ``r``: hub ``o`` at the origin of the frame ``"<leg>/carrier"``,
axle ``a`` = that frame's z axis (world). On a terrain with upward unit normal ``n`` its
contact point is the disc point lowest along ``n``::

    c = o - r * unit(n - (n.a) a),      n = n(c_x, c_y)

(a fixed point, warm-started from the last normal and iterated until ``n`` changes by less
than 1e-6: ``c`` is extremal along ``n``, so the gap is stationary in the rim angle and a
normal error ``dn`` moves it by only ``r dn^2 / 2``). Its **gap** is ``c_z - h(c_x, c_y)``.
For the same reason the first-order change of the gap under a motion of the carrier is the
motion of the carrier-fixed point at ``c`` along ``(-dh/dx, -dh/dy, 1)`` (sliding along the
rim is tangent to the terrain).

No slip at the contact (the soft target of a carrying wheel): let ``m`` be the
carrier-fixed material point at the previous contact ``c_old``, ``t = s_i unit(a x n)`` the
rolling direction and ``l = n x t`` the lateral one there (``s_i = +-1`` makes ``t`` agree
with the leg-end x axis at ``q0``, so that ``u_ei'[0] = r * wheel_rate`` as in
:mod:`hybrid_qp.robot.model`; for SILO4 ``s_i = +1``: the physical sign of a spin about the
axle). Over the step ``m`` must advance by ``r * dtheta * (1 - slip)`` along ``t`` and not
at all along ``l``.

Walking (wheels locked as feet)
-------------------------------
A stance leg has a **foothold** ``F`` (world pose of its leg-end frame while planted); the
contact point is the leg-end origin ``p``, its gap ``p_z - h(p_x, p_y)``. The soft target of
a carrying foot is its foothold: position along an orthonormal basis ``B`` of the tangent
plane there, and orientation.

Mode and stance changes (at the start of a step, at the previous configuration)
--------------------------------------------------------------------------------
rolling -> walking locks the wheels and plants every stance leg's current leg-end pose,
snapped onto the terrain (``z = h(x, y)``), as its foothold; walking -> rolling unlocks the
wheels, locks the passive joints not compliant in rolling where they are and drops the
footholds (the joint locks are the plant's integration, :mod:`~hybrid_qp.sim.plant.plant`).
In walking a leg leaving stance releases its foothold; a leg entering stance plants one at
its current leg-end pose snapped onto the terrain (a foot above the ground stays lifted
until it touches).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hybrid_qp.exceptions import ConfigError
from hybrid_qp.geometry import cross3
from hybrid_qp.robot.model import KinematicsModel, LimbIndex
from hybrid_qp.sim.plant.kinematics import PlantKinematics
from hybrid_qp.sim.plant.state import MODES, PlantState
from hybrid_qp.sim.terrain import Terrain, surface_normal

__all__ = ["E3", "NORMAL_TOL", "Contacts", "Stance", "disc_fixed_point", "tangent_bases"]

E3 = np.array([0.0, 0.0, 1.0])
NORMAL_TOL = 1e-6  # wheel contact fixed point: normal change [-] at which it stops


@dataclass
class Stance:
    """The stance legs of one closure problem, stacked (``k`` legs, one contact kind).

    ``kind`` is ``"wheel"`` (frame = carrier, contact = disc point) or ``"foot"`` (frame =
    leg-end, contact = its origin). Soft targets (``target``; none in ``Plant.settle``):
    wheels: ``M`` (k, 3) carrier-fixed points at the previous contacts (carrier
    coordinates), ``P`` (k, 3) those contacts, ``Dirs`` (k, 2, 3) rolling and lateral
    directions there, ``adv`` (k, 2) rows ``(r dtheta (1 - slip), 0)`` [m]; feet: ``P`` (k, 3)
    foothold positions, ``Dirs`` (k, 2, 3) tangent bases there, ``RF`` (k, 3, 3) foothold
    orientations. ``passive`` (per leg, indices in ``qj``): its passive joints compliant in
    this mode, ``iv`` their velocity indices in the Pinocchio model. ``anchor`` (settle
    only): body ``(x, y, yaw)`` to stay at, three extra soft rows after the contact rows.
    ``dq_guess`` (n_joints,): warm-start increments of the passive unknowns (their rates
    over the previous step times dt).
    """

    kind: str
    legs: np.ndarray
    fids: list[int]
    radii: np.ndarray
    passive: list[np.ndarray]
    iv: list[np.ndarray]
    target: bool = False
    M: np.ndarray | None = None
    P: np.ndarray | None = None
    Dirs: np.ndarray | None = None
    adv: np.ndarray | None = None
    RF: np.ndarray | None = None
    anchor: tuple[float, float, float] | None = None
    dq_guess: np.ndarray | None = None

    @property
    def k(self) -> int:
        return int(self.legs.size)


def disc_fixed_point(terrain: Terrain, hubs: np.ndarray, axles: np.ndarray, radii: np.ndarray,
                     n0: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """Rim points (k, 3) of discs extremal along the terrain normal there, and the normals.

    Fixed point ``c = o - r unit(n - (n.a) a)``, ``n = n(c)`` from normals ``n0`` (k, 3),
    for hubs ``o`` (k, 3), unit axles ``a`` (k, 3) and radii ``r`` (k,) [m]; stops when the
    normal changes by less than :data:`NORMAL_TOL` (``converged``), else after
    ``iterations`` passes. ``c`` is the last pass's point, ``n`` the normal evaluated there.
    """
    n = n0
    c = hubs
    for _ in range(iterations):
        c = _rim_point(hubs, axles, radii, n)
        nn = surface_normal(*terrain.gradient(c[:, 0], c[:, 1]))
        same = float(np.max(np.abs(nn - n))) < NORMAL_TOL
        n = nn
        if same:
            return c, n, True
    return c, n, False


def _rim_point(hubs: np.ndarray, axles: np.ndarray, radii: np.ndarray,
               n: np.ndarray) -> np.ndarray:
    """``o - r unit(n - (n.a) a)``: each disc's rim point extremal along ``n``."""
    Pn = n - np.einsum("ij,ij->i", n, axles)[:, None] * axles
    return hubs - (radii / np.sqrt(np.einsum("ij,ij->i", Pn, Pn)))[:, None] * Pn


def tangent_bases(N: np.ndarray) -> np.ndarray:
    """(k, 2, 3) orthonormal tangent bases of the planes with unit normals ``N`` (k, 3)."""
    ref = np.zeros_like(N)
    use_x = np.abs(N[:, 0]) < 0.9
    ref[use_x, 0] = 1.0
    ref[~use_x, 1] = 1.0
    t1 = ref - np.sum(ref * N, axis=1)[:, None] * N
    t1 /= np.linalg.norm(t1, axis=1)[:, None]
    return np.stack([t1, cross3(N, t1)], axis=1)


class Contacts:
    """Wheel and foot contact of one robot's legs on one terrain.

    Args:
        model: The kinematics model.
        terrain: The true terrain.
        kinematics: The plant's forward kinematics.
        contact_iter: Fixed-point passes for a wheel contact point.

    Attributes:
        legs: ``model.legs``.
        leg_names: Their names (the order of every per-leg tuple).
        radius: (n_legs,) wheel radii [m] (0 for a leg without a wheel).
        wheel_idx: (n_legs,) index of each leg's wheel joint in ``qj`` (-1 for none).
        leg_passive: Per leg: indices of its passive joints in ``qj``.
        leg_compliant: Per mode, per leg: indices of its passive joints compliant in that
            mode (the description's ``compliant``), the closure's unknowns for that leg.
        rolling_sign: Per leg ``s_i`` (module docstring): +1 when the physical rolling
            direction ``a x n`` of a positive wheel rate agrees with the leg-end x axis.
        n_est: (n_legs, 3) the last terrain normal found at each wheel contact: the warm
            start of the next fixed point (updated by every :meth:`disc_contacts`).
    """

    def __init__(self, model: KinematicsModel, terrain: Terrain, kinematics: PlantKinematics,
                 contact_iter: int) -> None:
        self.terrain = terrain
        self.kin = kinematics
        self.contact_iter = contact_iter
        self.legs: list[LimbIndex] = list(model.legs)
        self.leg_names: tuple[str, ...] = tuple(li.limb.name for li in self.legs)
        self.leg_passive = [np.array([k for k in li.joints if model.roles[k] == "passive"],
                                     dtype=int) for li in self.legs]
        self.leg_compliant = {mode: [np.array([k for k in li.joints
                                               if model.joints[k].compliant_in(mode)],
                                              dtype=int) for li in self.legs]
                              for mode in MODES}
        self.radius = np.array([float(li.limb.end.radius) if li.wheel is not None else 0.0
                                for li in self.legs])
        self.wheel_idx = np.array([-1 if li.wheel is None else li.wheel for li in self.legs])
        self.rolling_sign: tuple[float, ...] = self._rolling_signs(model.q0)
        self._sign = np.array(self.rolling_sign)
        self.n_est = np.tile(E3, (len(self.legs), 1))

    def _rolling_signs(self, q0: np.ndarray) -> tuple[float, ...]:
        self.kin.forward(pin.SE3.Identity(), q0)
        signs = []
        for li in self.legs:
            if li.wheel is None:
                signs.append(1.0)
                continue
            a = self.kin.data.oMf[li.carrier_frame].rotation[:, 2]
            xe = self.kin.data.oMf[li.end_frame].rotation[:, 0]
            signs.append(1.0 if float(cross3(a, E3) @ xe) >= 0.0 else -1.0)
        return tuple(signs)

    def stance(self, legs: list[int], mode: str, source: str) -> Stance:
        """The stance set of legs ``legs`` (indices) in ``mode``, without soft targets.

        Raises:
            ConfigError: A leg without a wheel is in stance while rolling.
        """
        if mode == "rolling":
            for i in legs:
                if self.legs[i].wheel is None:
                    raise ConfigError(f"leg {self.leg_names[i]} has no wheel and cannot be "
                                      "in stance while rolling", source, "stance",
                                      self.leg_names[i])
            fids = [self.legs[i].carrier_frame for i in legs]
        else:
            fids = [self.legs[i].end_frame for i in legs]
        passive = [self.leg_compliant[mode][i] for i in legs]
        return Stance(kind="wheel" if mode == "rolling" else "foot",
                      legs=np.array(legs, dtype=int), fids=fids,
                      radii=self.radius[np.array(legs, dtype=int)], passive=passive,
                      iv=[self.kin.iv[p] for p in passive])

    def snapped(self, R: np.ndarray, p: np.ndarray) -> list[pin.SE3]:
        """Poses ``(R[j], p[j])`` with their origins moved vertically onto the terrain."""
        if not len(p):
            return []
        z = np.asarray(self.terrain.height(p[:, 0], p[:, 1]), dtype=float)
        out = []
        for j in range(len(p)):
            q = p[j].copy()
            q[2] = z[j]
            out.append(pin.SE3(R[j].copy(), q))
        return out

    def disc_contacts(self, hubs: np.ndarray, axles: np.ndarray, radii: np.ndarray,
                      legs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Wheel contact points (k, 3), terrain normals there (k, 3) and heights (k,).

        Fixed point ``c = o - r unit(n - (n.a) a)``, ``n = n(c)``, warm-started from
        :attr:`n_est` for each leg; stops when the normal changes by less than
        :data:`NORMAL_TOL`. ``c`` is extremal along ``n``, so the gap is stationary in the
        rim angle: a normal error ``dn`` changes it by only ``r dn^2 / 2`` (< 1e-13 m).
        """
        c, n, converged = disc_fixed_point(self.terrain, hubs, axles, radii,
                                           self.n_est[legs], self.contact_iter)
        if not converged:  # the point of the last normal
            c = _rim_point(hubs, axles, radii, n)
        h = np.asarray(self.terrain.height(c[:, 0], c[:, 1]), dtype=float)
        if np.isfinite(n).all():
            self.n_est[legs] = n
        return c, n, h

    def targets(self, state: PlantState, st: Stance, mode: str) -> np.ndarray:
        """Fill the soft targets of ``st`` from the previous state; returns the previous
        contact points (k, 3). Applies the mode/stance changes (module docstring).

        The normals at the targets are ``state.normals`` (those of the closure that produced
        ``state``) when it has them and no contact is new; otherwise they are evaluated.
        Rolling: they also extrapolate :attr:`n_est` linearly (``2 n - n.before``).
        """
        legs = st.legs.tolist()
        self.kin.forward(state.T_world_B, state.qj)
        if mode == "walking":
            keep = state.mode == "walking"
            E = self.kin.frames([self.legs[i].end_frame for i in legs])
            new = [j for j, i in enumerate(legs)
                   if not (keep and state.stance[i] and state.footholds[i] is not None)]
            planted = dict(zip(new, self.snapped(E[0][new], E[1][new])))
            F = [planted[j] if j in planted else state.footholds[i] for j, i in enumerate(legs)]
            st.P = np.array([x.translation for x in F])
            st.RF = np.array([x.rotation for x in F])
            if state.normals is not None and not new:
                N = state.normals.at[st.legs]
            else:
                N = surface_normal(*self.terrain.gradient(st.P[:, 0], st.P[:, 1]))
            st.Dirs = tangent_bases(N)
        else:
            Rc, pc = self.kin.frames(st.fids)
            known = state.mode == "rolling"
            P = np.empty((st.k, 3))
            missing = []
            for j, i in enumerate(legs):
                c = state.wheel_contacts[i] if known else None
                if c is None:
                    missing.append(j)
                else:
                    P[j] = c
            if missing:
                c, _, _ = self.disc_contacts(pc[missing], Rc[missing, :, 2],
                                             st.radii[missing], st.legs[missing])
                P[missing] = c
            if state.normals is not None and not missing:
                N = state.normals.at[st.legs]
                pred = 2.0 * N - state.normals.before[st.legs]
                self.n_est[st.legs] = pred / np.linalg.norm(pred, axis=1)[:, None]
            else:
                N = surface_normal(*self.terrain.gradient(P[:, 0], P[:, 1]))
            t = cross3(Rc[:, :, 2], N)
            t *= (self._sign[st.legs] / np.linalg.norm(t, axis=1))[:, None]
            st.P = P
            st.M = np.einsum("kji,kj->ki", Rc, P - pc)
            st.Dirs = np.stack([t, cross3(N, t)], axis=1)
        st.target = True
        return st.P
