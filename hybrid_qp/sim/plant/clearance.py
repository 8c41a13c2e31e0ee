"""Clearance of the leg ends above the true terrain: the measure of penetration and hover.

For a leg with a wheel the point measured is the lowest point of its disc (hub ``o`` at the
origin of ``"<leg>/carrier"``, axle ``a`` = that frame's z axis, radius ``r``) in the
sense of the vertical gap ``z - h(x, y)``: the rim point extremal along the terrain's
upward normal ``n = unit(-dh/dx, -dh/dy, 1)`` there,

    c = o - r * unit(n - (n.a) a),      n = n(c_x, c_y)

(the plant's :func:`~hybrid_qp.sim.plant.contact.disc_fixed_point`, here started from ``e_z`` on
every call, so it does not touch the plant's own warm starts): the point the plant's wheel
contacts touch with in both modes (a locked wheel too). For a leg without a wheel the point
is the leg-end origin, a point foot's contact. The clearance is ``c_z - h(c_x, c_y)`` [m]: positive
above the terrain, negative inside it (penetration); ``terrain_z`` is ``h(c_x, c_y)`` [m].
Points are in the world frame W; per-leg arrays follow ``model.legs``.

Speed. Each fixed-point pass is one batched terrain query (``terrain.gradient`` on the
``k`` points) and one call of a compiled function (:func:`disc_pass_function`,
:mod:`hybrid_qp.engine.compiled`; the SX virtual machine without a compiler) that turns the
gradients into normals, their change since the last pass and the next rim points, with the
arithmetic of the numpy expressions of :func:`~.contact.disc_fixed_point` term by term (the
same IEEE operations in the same order), so the points are bit-identical to it
(``tests/test_clearance.py``).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from hybrid_qp.engine.compiled import Buffered, compile_function
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.plant.contact import E3, NORMAL_TOL
from hybrid_qp.sim.terrain import Terrain

__all__ = ["Clearance", "CLEARANCE_ITER", "disc_lowest_points", "disc_pass_function",
           "leg_clearance"]

CLEARANCE_ITER = 20  # fixed-point passes for a disc's lowest point


@dataclass(frozen=True)
class Clearance:
    """Per leg: the measured point, its clearance and the terrain height under it.

    Attributes:
        point: (L, 3) the disc's lowest point (wheel legs) or the leg-end origin [m].
        clearance: (L,) ``point_z - h(point_xy)`` [m] (< 0: penetration).
        terrain_z: (L,) ``h(point_xy)`` [m].
    """

    point: np.ndarray
    clearance: np.ndarray
    terrain_z: np.ndarray


def disc_pass_function(k: int) -> ca.Function:
    """SX function of one fixed-point pass for ``k`` discs.

    Inputs ``(n (k, 3), gx (k,), gy (k,), hubs (k, 3), axles (k, 3), radii (k,), one
    (1,))``: the last normals, the terrain gradient at the last rim points, the discs, and
    the number 1 (a symbol: CasADi would turn ``(1 / s) * x`` into ``x / s``, which rounds
    differently). Outputs
    ``(nn (k, 3), change (1,), c (k, 3))``: the normals ``unit(-gx, -gy, 1)``,
    ``max |nn - n|`` and the rim points extremal along ``nn``. The operations are those of
    :func:`~hybrid_qp.sim.terrain.surface_normal` and ``contact._rim_point`` in their
    order (``einsum("ij,ij->i")`` of three terms sums ``(x0 + x2) + x1``).
    """
    n = ca.SX.sym("n", k, 3)
    gx, gy = ca.SX.sym("gx", k), ca.SX.sym("gy", k)
    o, a = ca.SX.sym("hubs", k, 3), ca.SX.sym("axles", k, 3)
    r = ca.SX.sym("radii", k)
    one = ca.SX.sym("one")
    nn = ca.SX(k, 3)
    c = ca.SX(k, 3)
    change = ca.SX(0.0)
    for i in range(k):
        s = ca.sqrt(one + gx[i] * gx[i] + gy[i] * gy[i])
        row = [-gx[i] / s, -gy[i] / s, one / s]
        for j in range(3):
            nn[i, j] = row[j]
            change = ca.fmax(change, ca.fabs(row[j] - n[i, j]))
        d = (row[0] * a[i, 0] + row[2] * a[i, 2]) + row[1] * a[i, 1]
        p = [row[j] - d * a[i, j] for j in range(3)]
        f = r[i] / ca.sqrt((p[0] * p[0] + p[2] * p[2]) + p[1] * p[1])
        for j in range(3):
            c[i, j] = o[i, j] - f * p[j]
    return ca.Function(f"disc_pass_{k}", [n, gx, gy, o, a, r, one], [nn, change, c],
                       ["n", "gx", "gy", "hubs", "axles", "radii", "one"],
                       ["nn", "change", "c"])


class _DiscPass:
    """The compiled pass of ``k`` discs (:func:`disc_pass_function`) on buffers of its own:
    the discs are written in once per fixed point, each pass's gradients straight from the
    terrain query, the normals fed back in place (column-major ``(k, 3)`` views)."""

    def __init__(self, k: int) -> None:
        self.k = k
        self.fn = Buffered(compile_function(disc_pass_function(k),
                                            f"disc lowest points ({k} discs)"))
        self._eval = self.fn.evaluate
        self.n, self.gx, self.gy, o, a, self.radii, one = self.fn.inputs
        one[0] = 1.0
        self.hubs, self.axles = (v.reshape((k, 3), order="F") for v in (o, a))
        self.nn, self.change, self.c = self.fn.outputs

    def lowest_points(self, terrain: Terrain, hubs: np.ndarray, axles: np.ndarray,
                      radii: np.ndarray) -> np.ndarray:
        """:func:`disc_lowest_points` of these ``k`` discs."""
        k = self.k
        self.hubs[:] = hubs
        self.axles[:] = axles
        self.radii[:] = radii
        self.n.reshape((k, 3), order="F")[:] = E3
        self.gx[:] = 0.0
        self.gy[:] = 0.0
        self._eval()  # zero gradients: normals e_z, the first rim points
        c = self.c.copy()
        for it in range(CLEARANCE_ITER):
            self.gx[:], self.gy[:] = terrain.gradient(c[:k], c[k:2 * k])
            self._eval()
            if self.change[0] < NORMAL_TOL or it == CLEARANCE_ITER - 1:
                break
            self.n[:] = self.nn
            c = self.c.copy()  # the next pass overwrites its outputs
        return c.reshape((k, 3), order="F")


_PASSES: dict[int, _DiscPass] = {}


def _disc_pass(k: int) -> _DiscPass:
    fn = _PASSES.get(k)
    if fn is None:
        fn = _PASSES[k] = _DiscPass(k)
    return fn


def disc_lowest_points(terrain: Terrain, hubs: np.ndarray, axles: np.ndarray,
                       radii: np.ndarray) -> np.ndarray:
    """(k, 3) lowest points of discs (module docstring) with hubs (k, 3), unit axles (k, 3)
    and radii (k,) [m], started from ``e_z`` (:func:`.contact.disc_fixed_point`)."""
    return _disc_pass(len(hubs)).lowest_points(terrain, np.asarray(hubs, dtype=float),
                                               np.asarray(axles, dtype=float),
                                               np.asarray(radii, dtype=float))


@dataclass(frozen=True)
class _Legs:
    """A model's legs as :func:`leg_clearance` measures them (wheel legs: disc; others: end)."""

    wheel: list[int]
    carrier: list[int]
    radii: np.ndarray
    foot: list[int]
    end: list[int]


_LEGS: weakref.WeakKeyDictionary[KinematicsModel, _Legs] = weakref.WeakKeyDictionary()


def _legs(model: KinematicsModel) -> _Legs:
    legs = _LEGS.get(model)
    if legs is None:
        disc = [i for i, li in enumerate(model.legs)
                if li.wheel is not None and li.limb.end.radius > 0.0]
        foot = [i for i in range(len(model.legs)) if i not in disc]
        legs = _LEGS[model] = _Legs(
            disc, [model.legs[i].carrier_frame for i in disc],
            np.array([float(model.legs[i].limb.end.radius) for i in disc]), foot,
            [model.legs[i].end_frame for i in foot])
    return legs


def leg_clearance(model: KinematicsModel, terrain: Terrain, qj: np.ndarray,
                  T_world_B: pin.SE3) -> Clearance:
    """The clearance of every leg of ``model`` at ``(T_world_B, qj)`` above ``terrain``."""
    lg = _legs(model)
    pts = np.empty((len(model.legs), 3))
    for i, fid in zip(lg.foot, lg.end):
        pts[i] = model.frame_pose(fid, qj, T_world_B).translation
    if lg.wheel:
        hubs = np.empty((len(lg.wheel), 3))
        axles = np.empty((len(lg.wheel), 3))
        for k, fid in enumerate(lg.carrier):
            C = model.frame_pose(fid, qj, T_world_B)
            hubs[k] = C.translation
            axles[k] = C.rotation[:, 2]
        pts[lg.wheel] = disc_lowest_points(terrain, hubs, axles, lg.radii)
    h = np.asarray(terrain.height(pts[:, 0], pts[:, 1]), dtype=float)
    return Clearance(pts, pts[:, 2] - h, h)
