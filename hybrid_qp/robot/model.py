"""The kinematics model: one Pinocchio model built from a :class:`RobotDescription`.

Frames and conventions:

* The Pinocchio root joint is a free-flyer whose frame is the body frame **B**. Its
  velocity ``v_B = (v, w)`` is the body twist expressed in B (Pinocchio ``LOCAL``), the
  instantaneous-coincident (ICC) body motion of the paper: ``u_b' = v_B``.
* Every leg-end/arm-end has an operational frame ``"<limb>/end"``; its ``LOCAL`` twist
  ``u_ei'`` is the leg-end motion relative to the world expressed in ``E_i``. For a stance
  foot ``u_ei' = 0``; for a rolling wheel ``u_ei'[0] = r * wheel_rate`` (no slip).
* The joint vector ``qj`` (shape ``(n_joints,)``) stacks the limbs' joints in file order;
  it excludes the free-flyer. A full configuration is ``(T_world_B, qj)``.
* Every D-H distal frame gets a frame ``"<limb>/<joint>"`` (useful for plots and URDF).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hybrid_qp.robot.description import Joint, Limb, RobotDescription

__all__ = ["KinematicsModel", "LimbIndex", "dh_transform", "rpy_se3"]


def rpy_se3(xyz: tuple[float, float, float] | np.ndarray,
            rpy: tuple[float, float, float] | np.ndarray) -> pin.SE3:
    """``SE3`` with rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` and translation ``xyz``."""
    return pin.SE3(pin.rpy.rpyToMatrix(*np.asarray(rpy, dtype=float)),
                   np.asarray(xyz, dtype=float))


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard D-H transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` as a 4x4 array."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def _distal(j: Joint) -> pin.SE3:
    """The constant part of a D-H row that follows the joint motion about/along z."""
    return pin.SE3(dh_transform(j.dh.theta, j.dh.d, j.dh.a, j.dh.alpha))


@dataclass(frozen=True)
class LimbIndex:
    """Where a limb lives in the joint vector and the Pinocchio model.

    Attributes:
        limb: The description.
        joints: Indices into ``qj`` of all the limb's joints (wheel included), in order.
        chain: Indices into ``qj`` of the joints that move the leg-end frame (no wheel).
        wheel: Index into ``qj`` of the wheel joint, or ``None``.
        end_frame: Pinocchio frame id of ``"<limb>/end"``.
        carrier_frame: Frame id of the wheel's carrier (the distal frame before the wheel).
    """

    limb: Limb
    joints: tuple[int, ...]
    chain: tuple[int, ...]
    wheel: int | None
    end_frame: int
    carrier_frame: int


class KinematicsModel:
    """Pinocchio-backed kinematics of a hybrid robot.

    Args:
        description: The robot.

    Attributes:
        description: The robot description.
        model, data: The Pinocchio model (free-flyer root) and its data.
        limbs: One :class:`LimbIndex` per limb, in file order.
        joints: All joints in ``qj`` order.
        joint_names: ``"<limb>/<joint>"`` in ``qj`` order.
    """

    def __init__(self, description: RobotDescription) -> None:
        self.description = description
        m = pin.Model()
        m.name = description.name
        root = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
        b = description.body
        lx, ly, lz = b.size
        box = pin.Inertia.FromBox(b.mass, lx, ly, lz)  # about the body origin
        body_inertia = pin.Inertia(b.mass, np.asarray(b.com), box.inertia)
        m.appendBodyToJoint(root, body_inertia, pin.SE3.Identity())
        m.addFrame(pin.Frame("B", root, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        self.joints: list[Joint] = []
        self.joint_names: list[str] = []
        self._jids: list[int] = []
        limbs: list[LimbIndex] = []
        for limb in description.limbs:
            parent = root
            placement = rpy_se3(limb.mount_xyz, limb.mount_rpy)
            m.addFrame(pin.Frame(f"{limb.name}/mount", root, 0, placement,
                                 pin.FrameType.OP_FRAME))
            idx: list[int] = []
            chain: list[int] = []
            wheel = None
            carrier: tuple[int, pin.SE3] | None = None  # the wheel's carrier: joint, placement
            for j in limb.joints:
                jm = pin.JointModelRZ() if j.type == "revolute" else pin.JointModelPZ()
                lo = np.array([j.lower]) if np.isfinite(j.lower) else np.array([-1e10])
                hi = np.array([j.upper]) if np.isfinite(j.upper) else np.array([1e10])
                if j.role == "wheel":
                    carrier = (parent, placement)
                jid = m.addJoint(parent, jm, placement, f"{limb.name}/{j.name}",
                                 np.array([1e3]), np.array([j.velocity]), lo, hi)
                distal = _distal(j)
                com = distal.act(np.asarray(j.com, dtype=float))
                inertia = pin.Inertia(j.mass, com, np.eye(3) * max(j.mass, 1e-9) * 1e-4)
                m.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
                m.addFrame(pin.Frame(f"{limb.name}/{j.name}", jid, 0, distal,
                                     pin.FrameType.OP_FRAME))
                k = len(self.joints)
                self.joints.append(j)
                self.joint_names.append(f"{limb.name}/{j.name}")
                self._jids.append(jid)
                idx.append(k)
                if j.role == "wheel":
                    wheel = k
                else:
                    chain.append(k)
                parent, placement = jid, distal
            # without a wheel, the leg-end rides on the last joint's distal frame
            carrier_joint, carrier_place = carrier if carrier is not None else (parent, placement)
            end_place = carrier_place * rpy_se3(limb.end.xyz, limb.end.rpy)
            cf = m.addFrame(pin.Frame(f"{limb.name}/carrier", carrier_joint, 0, carrier_place,
                                      pin.FrameType.OP_FRAME))
            ef = m.addFrame(pin.Frame(f"{limb.name}/end", carrier_joint, 0, end_place,
                                      pin.FrameType.OP_FRAME))
            limbs.append(LimbIndex(limb, tuple(idx), tuple(chain), wheel, ef, cf))
        self.model = m
        self.data = m.createData()
        self.limbs = limbs
        self.legs = [li for li in limbs if li.limb.kind == "leg"]
        self.arms = [li for li in limbs if li.limb.kind == "arm"]
        self.n_joints = len(self.joints)
        self._iq = np.array([m.joints[j].idx_q for j in self._jids], dtype=int)
        self._iv = np.array([m.joints[j].idx_v for j in self._jids], dtype=int)
        self.lower = np.array([j.lower for j in self.joints])
        self.upper = np.array([j.upper for j in self.joints])
        self.velocity = np.array([j.velocity for j in self.joints])
        self.q0 = np.array([j.q0 for j in self.joints])
        self.mid = np.array([j.mid for j in self.joints])
        self.roles = [j.role for j in self.joints]
        self.total_mass = float(sum(inert.mass for inert in m.inertias))
        self._last_key: bytes | None = None
        self._com_key: bytes | None = None
        self._q = pin.neutral(m)
        self._data_com = m.createData()
        self._dB = m.createData()
        self._jac_cache: dict[int, np.ndarray] = {}

    # ------------------------------------------------------------------ configuration
    def limb_index(self, name: str) -> LimbIndex:
        """The :class:`LimbIndex` of the limb called ``name``.

        Raises:
            DescriptionError: no limb of that name (the message lists the limbs).
        """
        limb = self.description.limb(name)
        return next(li for li in self.limbs if li.limb is limb)

    def full_q(self, qj: np.ndarray, T_world_B: pin.SE3 | None = None) -> np.ndarray:
        """Pinocchio configuration ``(7 + n_joints,)`` from a joint vector and a base pose."""
        q = np.zeros(self.model.nq)
        T = pin.SE3.Identity() if T_world_B is None else T_world_B
        q[:7] = pin.SE3ToXYZQUAT(T)
        q[self._iq] = qj
        return q

    def full_v(self, v_B: np.ndarray, qj_dot: np.ndarray) -> np.ndarray:
        """Pinocchio velocity ``(6 + n_joints,)`` from a body twist (in B) and joint rates."""
        v = np.zeros(self.model.nv)
        v[:6] = v_B
        v[self._iv] = qj_dot
        return v

    def split_v(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`full_v`: ``(v_B (6,), qj_dot (n_joints,))``."""
        return v[:6].copy(), v[self._iv].copy()

    def update(self, qj: np.ndarray, T_world_B: pin.SE3 | None = None) -> None:
        """Fill :attr:`data` with forward kinematics and joint Jacobians at ``(qj, T_world_B)``.

        For callers that read ``data.oMf`` (world placements) directly. The query methods
        below do not depend on it: they use a private Data evaluated with the base at B,
        cached per joint vector, and compose with ``T_world_B`` (LOCAL Jacobians do not
        depend on the base pose), so one kinematics pass serves every query at one ``qj``.
        """
        q = self.full_q(np.asarray(qj, dtype=float), T_world_B)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def _update_B(self, qj: np.ndarray) -> None:
        qj = np.asarray(qj, dtype=float)
        key = qj.tobytes()
        if key == self._last_key:
            return
        self._q[self._iq] = qj
        pin.computeJointJacobians(self.model, self._dB, self._q)
        pin.updateFramePlacements(self.model, self._dB)
        self._last_key = key
        self._jac_cache.clear()

    # ------------------------------------------------------------------ poses
    def frame_pose(self, frame: int | str, qj: np.ndarray,
                   T_world_B: pin.SE3 | None = None) -> pin.SE3:
        """Pose of a frame in the world (in B when ``T_world_B`` is None)."""
        fid = self.model.getFrameId(frame) if isinstance(frame, str) else frame
        self._update_B(qj)
        T_B_F = self._dB.oMf[fid]
        return pin.SE3(T_B_F) if T_world_B is None else T_world_B * T_B_F

    def frame_positions(self, frames: list[int], qj: np.ndarray,
                        T_world_B: pin.SE3 | None = None) -> list[np.ndarray]:
        """Origins ``(3,)`` [m] of frames (ids) in the world (in B when ``T_world_B`` is
        None): ``frame_pose(f, qj, T_world_B).translation`` of each, with one kinematics
        check and no intermediate poses (the closed loop's leg ends)."""
        self._update_B(qj)
        oMf = self._dB.oMf
        if T_world_B is None:  # copies: the cached data's own arrays change with qj
            return [oMf[f].translation.copy() for f in frames]
        return [T_world_B.act(oMf[f].translation) for f in frames]

    def T_B_E(self, limb: int | str, qj: np.ndarray) -> pin.SE3:
        """Leg-end pose ``T_B_Ei(q_i)`` in the body frame."""
        li = self.limbs[limb] if isinstance(limb, int) else self.limb_index(limb)
        return self.frame_pose(li.end_frame, qj)

    # ------------------------------------------------------------------ Jacobians
    def end_jacobian(self, limb: int | str, qj: np.ndarray) -> np.ndarray:
        """LOCAL Jacobian of ``"<limb>/end"``: ``(6, 6 + n_joints)``, columns ``(v_B, qj_dot)``.

        The twist of E_i relative to the world, in E_i, is ``J @ (v_B, qj_dot)`` with the
        body columns first and the joint columns in ``qj`` order. It does not depend on the
        base pose.
        """
        li = self.limbs[limb] if isinstance(limb, int) else self.limb_index(limb)
        return self.frame_jacobian(li.end_frame, qj)

    def frame_jacobian(self, frame: int | str, qj: np.ndarray,
                       T_world_B: pin.SE3 | None = None,
                       reference: pin.ReferenceFrame = pin.LOCAL) -> np.ndarray:
        """Jacobian of any frame, columns ``(v_B, qj_dot)``; ``reference`` as in Pinocchio.

        ``LOCAL`` does not depend on ``T_world_B``; ``WORLD`` and ``LOCAL_WORLD_ALIGNED``
        use it (identity when None).
        """
        fid = self.model.getFrameId(frame) if isinstance(frame, str) else frame
        self._update_B(qj)
        J = self._jac_cache.get(fid)
        if J is None:  # one evaluation per frame and joint vector (several modules ask)
            Jp = pin.getFrameJacobian(self.model, self._dB, fid, pin.LOCAL)
            J = np.hstack([Jp[:, :6], Jp[:, self._iv]])
            J.flags.writeable = False
            self._jac_cache[fid] = J
        if reference == pin.LOCAL:
            return J.copy()
        T_W_F = self.frame_pose(fid, qj, T_world_B)
        R = T_W_F.rotation
        if reference == pin.LOCAL_WORLD_ALIGNED:
            return np.vstack([R @ J[:3], R @ J[3:]])
        return T_W_F.toActionMatrix() @ J

    # ------------------------------------------------------------------ centre of mass
    def _update_com(self, qj: np.ndarray) -> None:
        qj = np.asarray(qj, dtype=float)
        key = qj.tobytes()
        if key == self._com_key:
            return
        q = self._q.copy()
        q[self._iq] = qj
        # the Jacobian pass also gives the CoM (centerOfMass alone rounds differently);
        # its (v_B, qj_dot) columns are assembled when asked for (com_jacobian)
        self._Jc = pin.jacobianCenterOfMass(self.model, self._data_com, q, False)
        self._com_B = np.array(self._data_com.com[0])
        self._Jcom_B: np.ndarray | None = None
        self._com_key = key

    def com(self, qj: np.ndarray, T_world_B: pin.SE3 | None = None) -> np.ndarray:
        """Whole-robot centre of mass ``(3,)`` in the world (in B when no base pose)."""
        self._update_com(qj)
        c = self._com_B.copy()
        return c if T_world_B is None else T_world_B.act(c)

    def com_jacobian(self, qj: np.ndarray, T_world_B: pin.SE3 | None = None) -> np.ndarray:
        """``d com_world / d (v_B, qj_dot)``: ``(3, 6 + n_joints)`` (``com_B`` when no pose)."""
        self._update_com(qj)
        if self._Jcom_B is None:
            self._Jcom_B = np.hstack([self._Jc[:, :6], self._Jc[:, self._iv]])
        J = self._Jcom_B.copy()
        return J if T_world_B is None else T_world_B.rotation @ J

    # ------------------------------------------------------------------ integration
    def integrate_base(self, T_world_B: pin.SE3, v_B: np.ndarray, dt: float) -> pin.SE3:
        """Integrate a body twist (in B) over ``dt`` on SE(3): ``T * exp(v_B dt)``."""
        return T_world_B * pin.exp6(pin.Motion(np.asarray(v_B, dtype=float) * dt))

    def summary(self) -> str:
        """Human-readable summary of the model (limbs, joints, roles, limits)."""
        d = self.description
        lines = [f"robot {d.name}: {len(self.legs)} legs, {len(self.arms)} arms, "
                 f"{self.n_joints} joints, total mass {self.total_mass:.2f} kg"]
        T_B = [self.T_B_E(i, self.q0) for i in range(len(self.limbs))]
        for li, T in zip(self.limbs, T_B):
            lb = li.limb
            roles = ", ".join(f"{j.name}({j.role})" for j in lb.joints)
            p = T.translation
            lines.append(f"  {lb.kind} {lb.name} [{lb.end.kind}"
                         + (f" r={lb.end.radius:.3f} m" if lb.end.radius else "")
                         + f"]: {roles}; end at q0 in B = "
                         f"({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m")
        c = self.com(self.q0)
        lines.append(f"  CoM at q0 in B = ({c[0]:+.3f}, {c[1]:+.3f}, {c[2]:+.3f}) m")
        return "\n".join(lines)
