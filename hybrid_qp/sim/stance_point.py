"""Where the rows of a stance wheel act while walking: its leg-end origin or its contact.

The leg-end frame ``E_i`` of a wheel is a carrier-fixed point: the nominal contact at
``q0`` (:mod:`hybrid_qp.robot.model`). Walking, a locked wheel is a foot that **rolls on its
rim** when its carrier turns about the axle (``<leg>.end.wy`` unknown in the walking
partitions): the plant keeps the carrier's material point at the disc's lowest point ``c``
from slipping (:mod:`hybrid_qp.sim.plant.contact`), and ``c`` moves along the rim as the
carrier turns. Pinning ``E_i``'s origin ``p`` instead (``end.vx, vy, vz`` known at rate 0)
is right only while ``c = p``: turned by ``theta`` about the axle, ``p`` sits
``r (1 - cos theta)`` above the ground and ``r sin theta`` off the contact, and a rotation
about ``p`` that the controller believes harmless moves the plant's contact. For a robot
whose five-joint legs turn their carriers by tens of degrees while the body shifts
(Centauro: 27 deg on ``centauro_bump``), the four stance rows then disagree with the plant
by centimetres per second and the rigid body rocks onto three feet.

``stance_point = "contact"`` (scenario ``[reference]``) moves the rows of every stance wheel
(walking, radius > 0) to the carrier point at ``c``: with ``d = c - p`` in ``E_i`` axes
(from the controller's terrain map and the measured state), the twist at ``c`` is
``u_c = Ad(d) u_p``, ``Ad(d) = [[I, -[d]x], [0, I]]`` (``v_c = v_p + w x d``), so the leg's
quantities ``<leg>.end.*`` of a stance wheel are then the twist of the carrier point at its contact,
in ``E_i`` axes (``u_p = Ad(-d) u_c`` in the leg's rows, :func:`rows_at_contacts`), whose
velocity is zero for a foot that does not slip and whose height error
is the contact's gap (:mod:`hybrid_qp.sim.reference`, measured at ``c`` already). A rotation
leaves ``w`` unchanged. ``"leg_end"`` (the default) keeps the rows at ``p``; rolling and the
swing leg are never moved (a rolling wheel's ``vx`` is unknown and its height row is
SILO4's, unchanged). Lengths in metres.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from hybrid_qp.partition import PartitionedSystem
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.plant.clearance import disc_lowest_points
from hybrid_qp.sim.terrain import Terrain

__all__ = ["STANCE_POINTS", "contact_offsets", "twist_shift", "rows_at_contacts"]

STANCE_POINTS = ("leg_end", "contact")
"""The values of ``[reference] stance_point`` (module docstring)."""


def twist_shift(d: np.ndarray) -> np.ndarray:
    """(6, 6) ``Ad(d)``: a twist ``(v, w)`` at a point to the twist at the point ``+ d``
    (same axes): ``v' = v + w x d = v - [d]x w``, ``w' = w``."""
    A = np.eye(6)
    A[:3, 3:] = -pin.skew(np.asarray(d, dtype=float))
    return A


def contact_offsets(model: KinematicsModel, terrain: Terrain, qj: np.ndarray,
                    T_world_B: pin.SE3, legs: Sequence[int]) -> dict[int, np.ndarray]:
    """``{leg index: d (3,) [m]}``, the disc's lowest point minus the leg-end origin in
    ``E_i`` axes, for the legs of ``legs`` that have a wheel (radius > 0); others left out."""
    wheel = [i for i in legs if model.legs[i].wheel is not None
             and model.legs[i].limb.end.radius > 0.0]
    if not wheel:
        return {}
    hubs, axles, radii, ends = [], [], [], []
    for i in wheel:
        li = model.legs[i]
        C = model.frame_pose(li.carrier_frame, qj, T_world_B)
        hubs.append(C.translation)
        axles.append(C.rotation[:, 2])
        radii.append(float(li.limb.end.radius))
        ends.append(model.frame_pose(li.end_frame, qj, T_world_B))
    c = disc_lowest_points(terrain, np.array(hubs), np.array(axles), np.array(radii))
    return {i: E.rotation.T @ (c[k] - E.translation) for k, (i, E) in enumerate(zip(wheel,
                                                                                     ends))}


def rows_at_contacts(system: PartitionedSystem, offsets: dict[int, np.ndarray]
                     ) -> PartitionedSystem:
    """``system`` with the quantities of each leg of ``offsets`` moved to its contact
    (module docstring). The leg's rows read ``I u_b' = F_i u_p + G_i q'`` (eq. 8,
    :mod:`hybrid_qp.kinematics`); with ``u_p = Ad(-d) u_c`` its end-twist columns become
    ``M[rows_i, end_i] Ad(-d_i)``; every other column is unchanged."""
    if not offsets:
        return system
    M = np.array(system.M, dtype=float)
    zs = system.z_slices
    for i, d in offsets.items():
        rows, cols = slice(6 * i, 6 * i + 6), zs.end(i)
        M[rows, cols] = M[rows, cols] @ twist_shift(-np.asarray(d, dtype=float))
    return PartitionedSystem.from_matrix(system.part, M, system.T_b, system.joints,
                                         system.legs, None, system.arms)
