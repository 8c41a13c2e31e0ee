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
normal error ``dn`` moves it by only ``r dn^2 / 2``; on a terrain with a local view,
:meth:`~hybrid_qp.sim.terrain.TerrainBase.local`, it is iterated on Python floats with the
array path's roundings). Its **gap** is ``c_z - h(c_x, c_y)``.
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
A leg **with a wheel** (radius > 0) keeps touching with its disc: its contact point, normal
and gap are those of rolling (the disc point ``c`` lowest along ``n``, gap
``c_z - h(c_x, c_y)``), its wheel joint locked, so its frame is the carrier. Its soft
target is rolling's with zero advance: the carrier-fixed material point ``m`` at the
previous contact ``c_old`` stays put along an orthonormal tangent basis ``B`` there (two
rows), and the carrier keeps its previous orientation ``R_F`` (three rows
``w_rot * log3(R_F^T R)``). Why this and not the leg-end pose of the point foot: the locked
disc touches only at ``c``, which is a rim point that moves on the disc when the carrier
turns about its axle (the coaxial passive joint, or a slope); pinning the leg-end origin
(a fixed rim point) while the gap is measured at ``c`` would make the tangential rows drag
the rim across the ground, whereas a material point that does not slip lets a pitching
leg roll on its rim, which is what a locked wheel does. The orientation rows (weighted by
``w_rot``) keep the body determined (the compliant wrist would otherwise let the carrier
turn freely about the contact) and make turning on the rim cost what it costs a foot. At
the previous configuration both kinds of rows are zero, and the contact geometry is the
same in both modes, so a mode switch with no command does not move the body.

A leg **without a wheel** is a point foot: a stance leg has a **foothold** ``F`` (world
pose of its leg-end frame while planted); the contact point is the leg-end origin ``p``,
its gap ``p_z - h(p_x, p_y)``. The soft target of a carrying foot is its foothold:
position along an orthonormal basis ``B`` of the tangent plane there (``m = 0``: the frame
origin), and orientation.

Footholds (``PlantState.footholds``, walking stance legs): the leg-end pose where it is
planted. For a point foot its origin is snapped vertically onto the terrain (``z = h(x,
y)``); for a wheel leg it is the leg-end pose itself, unsnapped (the rim touches, not the
leg-end origin), and its contact point is ``PlantState.wheel_contacts`` as in rolling.

Mode and stance changes (at the start of a step, at the previous configuration)
--------------------------------------------------------------------------------
rolling -> walking locks the wheels; a wheel leg keeps its contact point (the rim point of
the rolling state) and plants its current leg-end pose as its foothold. walking -> rolling
unlocks the wheels, locks the passive joints not compliant in rolling where they are
and drops the footholds; a wheel leg again keeps its contact point (the joint locks are the
plant's integration, :mod:`~hybrid_qp.sim.plant.plant`). In walking a leg leaving stance
releases its foothold; a leg entering stance plants one at its current leg-end pose (a
point foot's snapped onto the terrain; a wheel leg's contact is its current lowest disc
point): a foot or disc above the ground stays lifted until it touches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hybrid_qp.exceptions import ConfigError
from hybrid_qp.geometry import cross3
from hybrid_qp.robot.model import KinematicsModel, LimbIndex
from hybrid_qp.sim.plant.kinematics import PlantKinematics
from hybrid_qp.sim.plant.state import MODES, PlantState
from hybrid_qp.sim.terrain import Terrain, surface_normal
from hybrid_qp.sim.terrain.base import LocalTerrain

__all__ = ["E3", "NORMAL_TOL", "Contacts", "Stance", "disc_fixed_point", "tangent_bases"]

E3 = np.array([0.0, 0.0, 1.0])
NORMAL_TOL = 1e-6  # wheel contact fixed point: normal change [-] at which it stops


@dataclass
class Stance:
    """The stance legs of one closure problem, stacked (``k`` legs).

    ``kind`` is the mode's contact kind: ``"wheel"`` (rolling: wheels free, no-slip rows
    with a commanded advance) or ``"foot"`` (walking: wheels locked, tangential and
    orientation rows, passive joints of carrying legs free). ``rim`` (k,) bool: the contact
    is the disc point of the carrier frame (``fids`` = carrier, every rolling contact and a
    walking leg with a wheel) rather than the origin of the leg-end frame (``fids`` =
    leg-end, a walking leg without a wheel). Soft targets (``target``; none in
    ``Plant.settle``): ``M`` (k, 3) frame-fixed points at the previous contacts (frame
    coordinates; 0 for a point foot), ``P`` (k, 3) those contacts (a point foot: its
    foothold position), ``Dirs`` (k, 2, 3) rolling: the rolling and lateral directions
    there, walking: tangent bases there; rolling: ``adv`` (k, 2) rows ``(r dtheta (1 -
    slip), 0)`` [m]; walking: ``RF`` (k, 3, 3) target rotations of the frames (carrier: its
    previous rotation; point foot: the foothold's). ``passive`` (per leg, indices in
    ``qj``): its passive joints compliant in this mode, ``iv`` their velocity indices in the
    Pinocchio model. ``anchor`` (settle only): body ``(x,
    y, yaw)`` to stay at, three extra soft rows after the contact rows. ``dq_guess``
    (n_joints,): warm-start increments of the passive unknowns (their rates over the
    previous step times dt).
    """

    kind: str
    legs: np.ndarray
    fids: list[int]
    radii: np.ndarray
    passive: list[np.ndarray]
    iv: list[np.ndarray]
    rim: np.ndarray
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
    fast = _FloatDiscs.make(terrain, hubs, axles, radii, n0)
    done = None if fast is None else fast.fixed_point(iterations)
    if fast is not None and done is not None:
        return fast.points(), fast.normals(), done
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


class _FloatDiscs:
    """:func:`disc_fixed_point` on Python floats, for a terrain with a
    :meth:`~hybrid_qp.sim.terrain.TerrainBase.local` view within each disc's radius of its
    hub (a rim point is that close).

    Every operation is the array path's, in its order: ``einsum`` sums a contiguous row's
    three products as ``(x0 + x2) + x1`` and a strided one's in order (``axles`` is often a
    column view of rotations), :func:`~hybrid_qp.sim.terrain.surface_normal` divides each
    component by ``sqrt((1 + gx^2) + gy^2)``. A degenerate disc (``n`` along its axle) is
    left to the array path.
    """

    def __init__(self, local: LocalTerrain, hubs: list[list[float]], axles: list[list[float]],
                 radii: list[float], n0: list[list[float]], paired: bool) -> None:
        self.local = local
        self.paired = paired  # axles' rows contiguous: einsum pairs x0 with x2
        self.O, self.A, self.r = hubs, axles, radii
        self.N: list[list[float]] | list[tuple[float, float, float]] = n0
        self.C: list[tuple[float, float, float]] = []

    @staticmethod
    def make(terrain: Terrain, hubs: np.ndarray, axles: np.ndarray, radii: np.ndarray,
             n0: np.ndarray) -> _FloatDiscs | None:
        """The float evaluation, or None (no local view, non-finite inputs, no discs)."""
        view = getattr(terrain, "local", None)
        if view is None or not len(hubs):
            return None
        O, A, N = hubs.tolist(), axles.tolist(), n0.tolist()
        # any inf or NaN makes the sum non-finite (so may an overflow: then the arrays)
        if not math.isfinite(sum(map(sum, O)) + sum(map(sum, A)) + sum(map(sum, N))):
            return None
        local = view(hubs[:, 0], hubs[:, 1], radii)
        return None if local is None else _FloatDiscs(local, O, A, radii.tolist(), N,
                                                      axles.strides[1] == axles.itemsize)

    def rim(self) -> bool:
        """``C`` = each disc's rim point extremal along ``N`` (False: degenerate)."""
        C = []
        for (o0, o1, o2), (a0, a1, a2), rj, (m0, m1, m2) in zip(self.O, self.A, self.r,
                                                                 self.N):
            d = (m0 * a0 + m2 * a2) + m1 * a1 if self.paired else (m0 * a0 + m1 * a1) + m2 * a2
            p0, p1, p2 = m0 - d * a0, m1 - d * a1, m2 - d * a2
            s = (p0 * p0 + p2 * p2) + p1 * p1
            if not s > 0.0:
                return False
            f = rj / math.sqrt(s)
            C.append((o0 - f * p0, o1 - f * p1, o2 - f * p2))
        self.C = C
        return True

    def fixed_point(self, iterations: int) -> bool | None:
        """Run the passes: converged (the normals), or None for a degenerate disc."""
        grad = self.local.gradient
        for _ in range(iterations):
            if not self.rim():
                return None
            NN = []
            done = True
            for j, ((c0, c1, _c2), (m0, m1, m2)) in enumerate(zip(self.C, self.N)):
                gx, gy = grad(j, c0, c1)
                q = math.sqrt(1.0 + gx * gx + gy * gy)
                nn = (-gx / q, -gy / q, 1.0 / q)
                done = done and abs(nn[0] - m0) < NORMAL_TOL \
                    and abs(nn[1] - m1) < NORMAL_TOL and abs(nn[2] - m2) < NORMAL_TOL
                NN.append(nn)
            self.N = NN
            if done:
                return True
        return False

    def points(self) -> np.ndarray:
        return np.array(self.C, dtype=float).reshape(-1, 3)

    def normals(self) -> np.ndarray:
        return np.array(self.N, dtype=float).reshape(-1, 3)


def _rim_point(hubs: np.ndarray, axles: np.ndarray, radii: np.ndarray,
               n: np.ndarray) -> np.ndarray:
    """``o - r unit(n - (n.a) a)``: each disc's rim point extremal along ``n``."""
    Pn = n - np.einsum("ij,ij->i", n, axles)[:, None] * axles
    return hubs - (radii / np.sqrt(np.einsum("ij,ij->i", Pn, Pn)))[:, None] * Pn


def _row_norms(a: np.ndarray) -> np.ndarray:
    """(k,) Euclidean norms of the rows of ``a`` (k, 3): ``np.linalg.norm(a, axis=1)``'s
    arithmetic without its argument handling."""
    return np.sqrt((a * a).sum(axis=1))


def tangent_bases(N: np.ndarray) -> np.ndarray:
    """(k, 2, 3) orthonormal tangent bases of the planes with unit normals ``N`` (k, 3)."""
    ref = np.zeros_like(N)
    use_x = np.abs(N[:, 0]) < 0.9
    ref[use_x, 0] = 1.0
    ref[~use_x, 1] = 1.0
    t1 = ref - np.sum(ref * N, axis=1)[:, None] * N
    t1 /= _row_norms(t1)[:, None]
    B = np.empty((len(N), 2, 3))
    B[:, 0] = t1
    B[:, 1] = cross3(N, t1)
    return B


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
        has_rim: (n_legs,) bool: the leg touches with its wheel's disc in walking too (it
            has a wheel of radius > 0); otherwise it is a point foot there.
        end_in_carrier: Per leg the constant pose of the leg-end frame in the carrier frame
            (both ride on the same joint).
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
        # their velocity indices in the Pinocchio model (shared by every Stance: read only)
        self._compliant_iv = {mode: [kinematics.iv[p] for p in per_leg]
                              for mode, per_leg in self.leg_compliant.items()}
        self.radius = np.array([float(li.limb.end.radius) if li.wheel is not None else 0.0
                                for li in self.legs])
        self.wheel_idx = np.array([-1 if li.wheel is None else li.wheel for li in self.legs])
        self.has_rim = self.radius > 0.0
        frames = model.model.frames
        self.end_in_carrier: list[pin.SE3] = [
            frames[li.carrier_frame].placement.actInv(frames[li.end_frame].placement)
            for li in self.legs]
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

        Rolling: every contact is a disc (``rim``); walking: the legs of :attr:`has_rim`
        touch with their disc, the others with their leg-end origin.

        Raises:
            ConfigError: A leg without a wheel is in stance while rolling.
        """
        idx = np.array(legs, dtype=int)
        if mode == "rolling":
            for i in legs:
                if self.legs[i].wheel is None:
                    raise ConfigError(f"leg {self.leg_names[i]} has no wheel and cannot be "
                                      "in stance while rolling", source, "stance",
                                      self.leg_names[i])
            rim = np.ones(len(legs), dtype=bool)
        else:
            rim = self.has_rim[idx]
        fids = [self.legs[i].carrier_frame if r else self.legs[i].end_frame
                for i, r in zip(legs, rim.tolist())]
        return Stance(kind="wheel" if mode == "rolling" else "foot", legs=idx, fids=fids,
                      radii=self.radius[idx],
                      passive=[self.leg_compliant[mode][i] for i in legs],
                      iv=[self._compliant_iv[mode][i] for i in legs], rim=rim)

    def end_poses(self, R: np.ndarray, p: np.ndarray, st: Stance) -> list[pin.SE3]:
        """World leg-end poses of ``st``'s legs from the poses ``(R[j], p[j])`` of their
        contact frames (carrier for a ``rim`` contact, else already the leg-end)."""
        out = []
        for j, i in enumerate(st.legs.tolist()):
            F = pin.SE3(R[j], p[j])  # (SE3 copies its arguments)
            out.append(F * self.end_in_carrier[i] if st.rim[j] else F)
        return out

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
        n0 = self.n_est[legs]
        fast = _FloatDiscs.make(self.terrain, hubs, axles, radii, n0)
        done = None if fast is None else fast.fixed_point(self.contact_iter)
        if fast is not None and done is not None and (done or fast.rim()):
            # (not converged: the point of the last normal)
            c, n = fast.points(), fast.normals()
            h = np.array(fast.local.heights(fast.C), dtype=float)
        else:
            c, n, converged = disc_fixed_point(self.terrain, hubs, axles, radii, n0,
                                               self.contact_iter)
            if not converged:  # the point of the last normal
                c = _rim_point(hubs, axles, radii, n)
            h = np.asarray(self.terrain.height(c[:, 0], c[:, 1]), dtype=float)
        if np.isfinite(n).all():
            self.n_est[legs] = n
        return c, n, h

    def targets(self, state: PlantState, st: Stance, mode: str) -> np.ndarray:
        """Fill the soft targets of ``st`` from the previous state; returns the previous
        contact points (k, 3). Applies the mode/stance changes (module docstring).

        A disc contact's previous point is ``state.wheel_contacts`` (kept across a mode
        switch) when the leg has one, else the disc point at the previous configuration. The
        normals at the targets are ``state.normals`` (those of the closure that produced
        ``state``) when it has them and no contact is new; otherwise they are evaluated.
        Rolling: they also extrapolate :attr:`n_est` linearly (``2 n - n.before``).
        """
        legs = st.legs.tolist()
        self.kin.forward(state.T_world_B, state.qj)
        R, p = self.kin.frames(st.fids)
        rim = st.rim
        P = np.empty((st.k, 3))
        missing = []  # disc contacts without a previous point
        new = []      # point feet without a foothold
        keep = state.mode == "walking"
        for j, i in enumerate(legs):
            if rim[j]:
                c = state.wheel_contacts[i]
                if c is None:
                    missing.append(j)
                else:
                    P[j] = c
            elif keep and state.stance[i] and state.footholds[i] is not None:
                P[j] = state.footholds[i].translation
            else:
                new.append(j)
        if missing:
            c, _, _ = self.disc_contacts(p[missing], R[missing, :, 2], st.radii[missing],
                                         st.legs[missing])
            P[missing] = c
        planted = dict(zip(new, self.snapped(R[new], p[new]))) if new else {}
        for j in new:
            P[j] = planted[j].translation
        if state.normals is not None and not missing and not new:
            N = state.normals.at[st.legs]
            if mode == "rolling":
                pred = 2.0 * N - state.normals.before[st.legs]
                self.n_est[st.legs] = pred / _row_norms(pred)[:, None]
        else:
            N = surface_normal(*self.terrain.gradient(P[:, 0], P[:, 1]))
        if st.k and rim.all():
            st.M = np.einsum("kji,kj->ki", R, P - p)
        else:
            st.M = np.zeros((st.k, 3))
            st.M[rim] = np.einsum("kji,kj->ki", R[rim], P[rim] - p[rim])
        st.P = P
        if mode == "walking":
            st.RF = np.array([planted[j].rotation if j in planted
                              else (R[j] if rim[j] else state.footholds[i].rotation)
                              for j, i in enumerate(legs)])
            st.Dirs = tangent_bases(N)
        else:
            t = cross3(R[:, :, 2], N)
            t *= (self._sign[st.legs] / _row_norms(t))[:, None]
            st.Dirs = np.empty((st.k, 2, 3))
            st.Dirs[:, 0] = t
            st.Dirs[:, 1] = cross3(N, t)
        st.target = True
        return st.P
