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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.plant.contact import E3, disc_fixed_point
from hybrid_qp.sim.terrain import Terrain

__all__ = ["Clearance", "CLEARANCE_ITER", "disc_lowest_points", "leg_clearance"]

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


def disc_lowest_points(terrain: Terrain, hubs: np.ndarray, axles: np.ndarray,
                       radii: np.ndarray) -> np.ndarray:
    """(k, 3) lowest points of discs (module docstring) with hubs (k, 3), unit axles (k, 3)
    and radii (k,) [m], started from ``e_z`` (:func:`.contact.disc_fixed_point`)."""
    return disc_fixed_point(terrain, hubs, axles, radii, np.tile(E3, (len(hubs), 1)),
                            CLEARANCE_ITER)[0]


def leg_clearance(model: KinematicsModel, terrain: Terrain, qj: np.ndarray,
                  T_world_B: pin.SE3) -> Clearance:
    """The clearance of every leg of ``model`` at ``(T_world_B, qj)`` above ``terrain``."""
    pts = np.empty((len(model.legs), 3))
    wheel = []
    hubs, axles, radii = [], [], []
    for i, li in enumerate(model.legs):
        if li.wheel is not None and li.limb.end.radius > 0.0:
            C = model.frame_pose(li.carrier_frame, qj, T_world_B)
            wheel.append(i)
            hubs.append(C.translation)
            axles.append(C.rotation[:, 2])
            radii.append(float(li.limb.end.radius))
        else:
            pts[i] = model.frame_pose(li.end_frame, qj, T_world_B).translation
    if wheel:
        pts[wheel] = disc_lowest_points(terrain, np.array(hubs), np.array(axles),
                                        np.array(radii))
    h = np.asarray(terrain.height(pts[:, 0], pts[:, 1]), dtype=float)
    return Clearance(pts, pts[:, 2] - h, h)
