"""Quantity sets and the partitioned equation (10)-(11).

The composite equation (6) is rewritten over one vector of named quantity rates

    z = (xi_b, u_e', u_a', q', q_a')      M z = 0,
    M = [[I T_b(phi), -F,  0, -G,  0 ],        (6l rows: the legs, eq. 6)
         [H^W T_b,     0, -I,  0, J^W]]        (6m rows: the arms, eq. 9)

* ``xi_b = (x', y', z', roll', pitch', yaw')``: the body position rate in the **world**
  frame and the **Euler-angle rates** (``R = Rz(yaw) Ry(pitch) Rx(roll)``); names
  ``body.x ... body.yaw``. The body twist in B is ``u_b' = T_b xi_b`` with
  ``T_b = blockdiag(R^T, E_B(roll, pitch))`` and ``w_B = E_B phi'`` (the reading note on
  eq. 4: Euler rates equal the angular velocity only instantaneously, so convert explicitly).
* ``u_ei'``: leg-end twist components in E_i, names ``<leg>.end.vx ... <leg>.end.wz``.
* ``u_ak'``: arm-end twist components, **world-aligned at the arm end** (velocity of the
  arm-end origin and angular velocity, both in world axes; :func:`hybrid_qp.kinematics.
  arm_rows`), names ``<arm>.end.vx ... <arm>.end.wz``.
* ``q'``: the legs' chain joint rates, names ``<leg>.<joint>`` (the wheel spin is not a
  column: it is ``<leg>.end.vx / r``); ``q_a'``: the arms' joint rates, ``<arm>.<joint>``.

Units: [m/s] and [rad/s] (prismatic joints [m/s]).

A partition assigns every name to exactly one of the paper's four sets: actuated X_act,
unknown X_unk, desired Y_des, known Y_kno. Then with ``X = (X_act, X_unk)``,
``Y = (Y_des, Y_kno)``:

    A1 X_act + A2 X_unk = B1 Y_des + B2 Y_kno,   A_k = M[:, set_k],  B_k = -M[:, set_k]   (10)

Partitions are data (TOML), one table per mode with optional phases, e.g.::

    [modes.walking]
    phases = ["leg1", "leg4", "leg2", "leg3", "none"]   # the swing leg, or none
    actuated = ["*.shoulder", "*.hip", "*.knee"]
    desired  = ["{swing}.end.vx", "{swing}.end.vy", "{swing}.end.vz", "body.x", "body.y"]
    unknown  = ["body.z", "body.yaw", "{stance}.ankle", "{stance}.heel", "{stance}.sole"]
    known    = "rest"

Patterns are shell globs over the names; ``{swing}`` expands to the phase's swing leg (to
nothing in phase ``none``), ``{stance}`` to every other leg. At most one set may be
``"rest"``. ``phases`` is a non-empty list of distinct phases (default: the mode name, one
unphased partition). A mode whose phases name swing legs but not ``none`` gets phase
``none`` by default, from the same template (every leg in stance, the ``{swing}`` patterns
matching nothing): the all-feet-down shift of a gait needs it. A simulation checks, before it
starts, that the file has a partition for every mode/phase its gait can reach
(:meth:`Partitions.require`).

Arms. A pattern whose limb part (before the first ``.``) is a glob (``*.end.vx``,
``*.shoulder``) matches **leg** quantities only; arm quantities are named through the arm's
name (``arm.end.*``, ``arm.j?``, ``arm.elbow``; note that ``arm.*`` matches ``arm.end.vx``
too, as ``leg1.*`` matches ``leg1.end.vx``), so that a file written for the legs keeps its
meaning on a robot with an arm. ``rest`` takes leg and body quantities only. An arm
quantity that no pattern names gets the stated default: the arm is carried rigidly, its
joints **known** at rate 0 (held), its end twist **unknown** (estimated by eq. 9). A
typical arm task with joints ``j1 .. j6``: ``actuated += ["arm.j?"]``, ``desired +=
["arm.end.*"]`` (hold or follow a pose in the world, :mod:`hybrid_qp.sim.reference`).
"""

from __future__ import annotations

import argparse
import fnmatch
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from hybrid_qp.config import MAX_NAME_LENGTH, Fields, read_toml
from hybrid_qp.exceptions import PartitionError
from hybrid_qp.kinematics import Composite, arm_rows, composite
from hybrid_qp.robot.model import KinematicsModel

__all__ = [
    "BODY_COORDS",
    "BODY_QUANTITIES",
    "END_COMPONENTS",
    "SETS",
    "PhasePartition",
    "Partitions",
    "PartitionedSystem",
    "ZSlices",
    "body_quantity",
    "end_quantity",
    "joint_quantity",
    "quantity_names",
    "arm_quantities",
    "euler_rate_matrix",
    "body_rate_transform",
    "load_partitions",
    "parse_partitions",
    "partitions_path",
    "analyze",
    "cli_analyze",
]

BODY_COORDS = ("x", "y", "z", "roll", "pitch", "yaw")
END_COMPONENTS = ("vx", "vy", "vz", "wx", "wy", "wz")
SETS = ("actuated", "unknown", "desired", "known")


def body_quantity(coord: str) -> str:
    """Name of a body quantity: ``body.<coord>``, coord one of :data:`BODY_COORDS`."""
    return f"body.{coord}"


def end_quantity(leg: str, component: str) -> str:
    """Name of a leg-end twist component in E_i: ``<leg>.end.<component>`` (END_COMPONENTS)."""
    return f"{leg}.end.{component}"


def joint_quantity(leg: str, joint: str) -> str:
    """Name of a chain joint rate: ``<leg>.<joint>``."""
    return f"{leg}.{joint}"


BODY_QUANTITIES = tuple(body_quantity(c) for c in BODY_COORDS)


def quantity_names(model: KinematicsModel) -> list[str]:
    """Names of the entries of ``z`` in order: body (6), leg-ends (6 per leg), arm-ends (6
    per arm), the legs' chain joints, the arms' chain joints."""
    names = list(BODY_QUANTITIES)
    for li in [*model.legs, *model.arms]:
        names += [end_quantity(li.limb.name, c) for c in END_COMPONENTS]
    for li in [*model.legs, *model.arms]:
        names += [joint_quantity(li.limb.name, model.joints[k].name) for k in li.chain]
    return names


def arm_quantities(model: KinematicsModel) -> tuple[list[str], list[str]]:
    """``(arm-end twist names, arm joint names)`` of every arm (module docstring)."""
    ends = [end_quantity(li.limb.name, c) for li in model.arms for c in END_COMPONENTS]
    joints = [joint_quantity(li.limb.name, model.joints[k].name)
              for li in model.arms for k in li.chain]
    return ends, joints


@dataclass(frozen=True)
class ZSlices:
    """Where each kind of quantity sits in ``z`` (the order of :func:`quantity_names`).

    Attributes:
        n_legs: Number of legs (leg-end blocks of 6, in ``model.legs`` order).
        n_joints: Number of chain joint columns (legs' then arms', ``PartitionedSystem.joints``).
        n_arms: Number of arms (arm-end blocks of 6 after the legs', ``model.arms`` order).
    """

    n_legs: int
    n_joints: int
    n_arms: int = 0

    @property
    def body(self) -> slice:
        """The body rates ``xi_b`` (6, :data:`BODY_COORDS` order)."""
        return slice(0, 6)

    def end(self, leg: int) -> slice:
        """The twist of leg-end ``leg`` (index into ``model.legs``) in E_i (6)."""
        start = 6 + 6 * leg
        return slice(start, start + 6)

    def end_component(self, leg: int, component: str) -> int:
        """Index of one leg-end component (one of :data:`END_COMPONENTS`)."""
        return self.end(leg).start + END_COMPONENTS.index(component)

    def arm_end(self, arm: int) -> slice:
        """The world-aligned twist of arm-end ``arm`` (index into ``model.arms``) (6)."""
        start = 6 + 6 * (self.n_legs + arm)
        return slice(start, start + 6)

    @property
    def joints(self) -> slice:
        """The chain joint rates ``(q', q_a')`` (n_joints, ``PartitionedSystem.joints`` order)."""
        start = 6 + 6 * (self.n_legs + self.n_arms)
        return slice(start, start + self.n_joints)


def euler_rate_matrix(roll: float, pitch: float) -> np.ndarray:
    """``E_B`` (3x3) with ``w_B = E_B (roll', pitch', yaw')`` for ``R = Rz Ry Rx``."""
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    return np.array([[1.0, 0.0, -sp], [0.0, cr, sr * cp], [0.0, -sr, cr * cp]])


def body_rate_transform(R_world_B: np.ndarray) -> np.ndarray:
    """``T_b`` (6x6): body twist in B from (world position rates, Euler rates)."""
    roll, pitch, _ = pin.rpy.matrixToRpy(R_world_B)
    T = np.zeros((6, 6))
    T[:3, :3] = R_world_B.T
    T[3:, 3:] = euler_rate_matrix(roll, pitch)
    return T


@dataclass(frozen=True)
class PhasePartition:
    """The four index sets (into ``z``) of one mode/phase.

    Attributes:
        mode: ``rolling`` / ``walking`` / any mode name of the file.
        phase: Phase key (swing leg name, ``none``, or the mode name when unphased).
        names: All quantity names (order of ``z``).
        act, unk, des, kno: Index arrays into ``z``.
        swing: Swing leg name or None; stance: the other legs.
    """

    mode: str
    phase: str
    names: tuple[str, ...]
    act: np.ndarray
    unk: np.ndarray
    des: np.ndarray
    kno: np.ndarray
    swing: str | None
    stance: tuple[str, ...]

    @property
    def n_a(self) -> int:
        return len(self.act)

    @property
    def n_u(self) -> int:
        return len(self.unk)

    @property
    def n_d(self) -> int:
        return len(self.des)

    @property
    def n_k(self) -> int:
        return len(self.kno)

    @property
    def X(self) -> np.ndarray:
        """Indices of ``X = (X_act, X_unk)`` in ``z``."""
        return np.concatenate([self.act, self.unk])

    @property
    def Y(self) -> np.ndarray:
        """Indices of ``Y = (Y_des, Y_kno)`` in ``z``."""
        return np.concatenate([self.des, self.kno])

    def names_of(self, idx: np.ndarray) -> list[str]:
        return [self.names[i] for i in idx]

    def vector(self, values: dict[str, float], which: str) -> np.ndarray:
        """Stack ``values`` (name -> number, missing = 0) in the order of set ``which``."""
        idx = {"act": self.act, "unk": self.unk, "des": self.des, "kno": self.kno,
               "X": self.X, "Y": self.Y}[which]
        return np.array([values.get(self.names[i], 0.0) for i in idx], dtype=float)


@dataclass
class PartitionedSystem:
    """Eq. (10) at one configuration, handed unchanged to every formulation.

    Attributes:
        part: The phase partition.
        M: (6l + 6m, n_z) coefficient matrix of ``M z = 0`` (legs' rows, then arms').
        A1, A2, B1, B2: The blocks of (10).
        T_b: (6, 6) body rate transform at this attitude.
        joints: (n_q + n_qa,) indices into the model's joint vector of the chain-joint
            columns of ``M`` (``Composite.joints``, then ``ArmRows.joints``).
        legs: The leg names, in block order.
        comp: The composite equation (6) it came from, when the engine made one (the
            Pinocchio engine does; the generated one returns ``M`` only).
        arms: The arm names, in block order (after the legs).
    """

    part: PhasePartition
    M: np.ndarray
    T_b: np.ndarray
    joints: np.ndarray
    legs: tuple[str, ...]
    comp: Composite | None = None
    arms: tuple[str, ...] = ()

    # the blocks of (10), sliced from M on first use (a compiled control step reads none)
    @cached_property
    def A1(self) -> np.ndarray:
        return self.M[:, self.part.act]

    @cached_property
    def A2(self) -> np.ndarray:
        return self.M[:, self.part.unk]

    @cached_property
    def B1(self) -> np.ndarray:
        return -self.M[:, self.part.des]

    @cached_property
    def B2(self) -> np.ndarray:
        return -self.M[:, self.part.kno]

    @cached_property
    def A(self) -> np.ndarray:
        """``(A1 A2)`` (n_eq, n_X)."""
        return np.hstack([self.A1, self.A2])

    @cached_property
    def z_slices(self) -> ZSlices:
        """The layout of ``z`` for this system."""
        return ZSlices(len(self.legs), len(self.joints), len(self.arms))

    def joints_of(self, z_idx: np.ndarray) -> np.ndarray:
        """Model joint indices of the joint quantities ``z_idx`` (indices into ``z``)."""
        return self.joints[np.asarray(z_idx) - self.z_slices.joints.start]

    def is_joint(self, zi: int) -> bool:
        """Whether ``z[zi]`` is a chain joint rate."""
        sl = self.z_slices.joints
        return sl.start <= zi < sl.stop

    @cached_property
    def B(self) -> np.ndarray:
        """``(B1 B2)`` (n_eq, n_d + n_k)."""
        return np.hstack([self.B1, self.B2])

    @classmethod
    def from_matrix(cls, part: PhasePartition, M: np.ndarray, T_b: np.ndarray,
                    joints: np.ndarray, legs: tuple[str, ...],
                    comp: Composite | None = None,
                    arms: tuple[str, ...] = ()) -> PartitionedSystem:
        """Partition ``M`` (6l + 6m, n_z) by ``part`` (``A_k = M[:, set_k]``,
        ``B_k = -M[:, set_k]``)."""
        return cls(part=part, M=M, T_b=T_b, joints=joints, legs=legs, comp=comp, arms=arms)

    @classmethod
    def deferred(cls, part: PhasePartition,
                 evaluate: Callable[[], tuple[np.ndarray, np.ndarray]], joints: np.ndarray,
                 legs: tuple[str, ...], arms: tuple[str, ...] = ()) -> PartitionedSystem:
        """A system whose ``(M, T_b)`` come from ``evaluate()`` on first read of either.

        For an engine whose compiled control step computes its own kinematics: a step that
        never reads ``M`` (or ``A``, ``B``, ``T_b``...) never pays for it.
        """
        return _DeferredSystem(part, evaluate, joints, legs, arms)

    @classmethod
    def build(cls, model: KinematicsModel, part: PhasePartition, qj: np.ndarray,
              R_world_B: np.ndarray) -> PartitionedSystem:
        """Assemble (10) at joint vector ``qj`` and body attitude ``R_world_B`` (Pinocchio)."""
        comp = composite(model, qj)
        T_b = body_rate_transform(R_world_B)
        M = np.hstack([comp.I @ T_b, -comp.F, -comp.G])
        if not model.arms:
            return cls.from_matrix(part, M, T_b, comp.joints, comp.legs, comp)
        ar = arm_rows(model, qj, R_world_B)
        nl, na, nq, nqa = 6 * len(comp.legs), 6 * len(ar.arms), comp.G.shape[1], ar.J.shape[1]
        M = np.block([[comp.I @ T_b, -comp.F, np.zeros((nl, na)), -comp.G, np.zeros((nl, nqa))],
                      [ar.H @ T_b, np.zeros((na, nl)), -np.eye(na), np.zeros((na, nq)), ar.J]])
        return cls.from_matrix(part, M, T_b, np.concatenate([comp.joints, ar.joints]),
                               comp.legs, comp, ar.arms)

    def residual(self, X: np.ndarray, Y: np.ndarray) -> float:
        """``max |A X - B Y|`` (the equality residual of eq. 11)."""
        return float(np.max(np.abs(self.A @ X - self.B @ Y))) if len(X) else 0.0


class _DeferredSystem(PartitionedSystem):
    """:meth:`PartitionedSystem.deferred`: ``M`` and ``T_b`` evaluated on first read."""

    def __init__(self, part: PhasePartition,
                 evaluate: Callable[[], tuple[np.ndarray, np.ndarray]], joints: np.ndarray,
                 legs: tuple[str, ...], arms: tuple[str, ...] = ()) -> None:
        self.part, self.joints, self.legs, self.arms = part, joints, legs, arms
        self._evaluate = evaluate

    def __getattr__(self, name: str) -> Any:
        # called only when the attribute is not set yet: M and T_b before the first read
        if name in ("M", "T_b"):
            self.M, self.T_b = self._evaluate()
            return self.__dict__[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


class Partitions:
    """All phase partitions of a robot, keyed by ``(mode, phase)``."""

    def __init__(self, phases: dict[tuple[str, str], PhasePartition], source: str) -> None:
        self.phases = phases
        self.source = source

    def get(self, mode: str, phase: str | None = None) -> PhasePartition:
        key = (mode, phase if phase is not None else mode)
        if key not in self.phases:
            raise PartitionError(f"no partition for mode {mode!r} phase {key[1]!r}; have: "
                                 + ", ".join(f"{m}/{p}" for m, p in self.phases),
                                 self.source, "modes")
        return self.phases[key]

    def require(self, keys: list[tuple[str, str]], why: str) -> None:
        """Check that every ``(mode, phase)`` of ``keys`` has a partition.

        Args:
            keys: The mode/phase pairs a run can reach.
            why: What reaches them, for the message (e.g. the scenario file).

        Raises:
            PartitionError: naming this file and ``modes.<mode>`` of the first missing pair.
        """
        missing = [k for k in keys if k not in self.phases]
        if missing:
            mode, phase = missing[0]
            raise PartitionError(
                f"no partition for mode {mode!r} phase {phase!r}, which {why} reaches "
                "(missing: " + ", ".join(f"{m}/{p}" for m, p in missing) + "; have: "
                + ", ".join(f"{m}/{p}" for m, p in self.phases) + ")",
                self.source, f"modes.{mode}", phase)

    @property
    def modes(self) -> list[str]:
        return list(dict.fromkeys(m for m, _ in self.phases))

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.phases.values())


def _glob_limb(pattern: str) -> bool:
    """Whether the limb part of ``pattern`` (before the first ``.``) is a glob."""
    return any(ch in pattern.split(".", 1)[0] for ch in "*?[")


def _expand(patterns: list[str], names: list[str], swing: str | None, stance: list[str],
            f: Fields, key: str, arm_names: frozenset[str] = frozenset()) -> list[int]:
    out: list[int] = []
    for k, pat in enumerate(patterns):
        if "{swing}" in pat and swing is None:
            continue
        concrete = [pat.replace("{swing}", swing or "")] if "{stance}" not in pat else \
            [pat.replace("{stance}", s).replace("{swing}", swing or "") for s in stance]
        for c in concrete:
            glob = _glob_limb(c)  # a glob limb part names legs only (module docstring)
            hits = [i for i, n in enumerate(names) if fnmatch.fnmatchcase(n, c)
                    and not (glob and n in arm_names)]
            if not hits:
                raise f.fail(f"{key}[{k}]", f"pattern {pat!r} matches no quantity (expanded "
                             f"{c!r}); quantities look like body.x, leg1.end.vz, leg1.hip"
                             + (", arm.end.wz, arm.<joint> (an arm by its name)"
                                if arm_names else ""), pat)
            out += hits
    return out


def parse_partitions(data: dict[str, Any], model: KinematicsModel,
                     source: str | Path = "<dict>") -> Partitions:
    """Validate a partitions table against ``model``.

    Raises:
        PartitionError: unknown quantity, a quantity in two sets, a non-active actuated
            joint, several ``rest`` sets, or dimensions that make (10) meaningless.
    """
    root = Fields(data, source, "", PartitionError)
    modes = root.table("modes")
    root.text("notes")
    root.str("robot", "", max_length=MAX_NAME_LENGTH)  # the robot the file was written for
    root.check_unknown(["modes", "notes", "robot"])
    names = quantity_names(model)
    legs = [li.limb.name for li in model.legs]
    joint_role = {joint_quantity(li.limb.name, model.joints[k].name): model.joints[k].role
                  for li in [*model.legs, *model.arms] for k in li.chain}
    arm_ends, arm_joints = arm_quantities(model)
    arm_names = frozenset(arm_ends + arm_joints)
    phases: dict[tuple[str, str], PhasePartition] = {}
    if not modes.data:
        raise root.fail("modes", "no modes defined", {})
    for mode in modes.data:
        mf = modes.table(mode)
        phase_keys = mf.str_list("phases", [mode])
        if not phase_keys:
            raise mf.fail("phases", "the list is empty (omit it for an unphased mode)", [])
        for k, ph in enumerate(phase_keys):
            if ph != mode and ph != "none" and ph not in legs:
                raise mf.fail(f"phases[{k}]", f"phase {ph!r} is not a leg name, 'none' or the "
                              f"mode name; legs: " + ", ".join(legs), ph)
            if ph in phase_keys[:k]:
                raise mf.fail(f"phases[{k}]", f"phase {ph!r} is listed twice", ph)
        if "none" not in phase_keys and any(ph in legs for ph in phase_keys):
            # the stated default: a gait's all-feet-down shift needs phase "none"; it comes
            # from the same template (module docstring)
            phase_keys = [*phase_keys, "none"]
        raw: dict[str, Any] = {}
        for s in SETS:
            v = mf.data.get(s)
            if v is None:
                raise mf.fail(s, "missing required field (a list of quantity patterns or \"rest\")")
            if not (v == "rest" or (isinstance(v, list) and all(isinstance(x, str) for x in v))):
                raise mf.fail(s, f"expected a list of quantity patterns or \"rest\", got {v!r}", v)
            raw[s] = v
        mf.check_unknown(["phases", *SETS])
        rest_sets = [s for s in SETS if raw[s] == "rest"]
        if len(rest_sets) > 1:
            raise mf.fail(rest_sets[1], "only one set may be \"rest\"", "rest")
        for ph in phase_keys:
            swing = ph if ph in legs else None
            stance = [lg for lg in legs if lg != swing]
            owner: dict[int, str] = {}
            sets: dict[str, list[int]] = {}
            for s in SETS:
                if raw[s] == "rest":
                    continue
                idx = _expand(raw[s], names, swing, stance, mf, s, arm_names)
                for i in idx:
                    if i in owner:
                        where = "twice in " + s if owner[i] == s else f"in both {owner[i]} and {s}"
                        raise mf.fail(s, f"quantity {names[i]!r} used {where} (phase {ph})",
                                      names[i])
                    owner[i] = s
                sets[s] = idx
            default = {i: ("unknown" if n in arm_ends else "known")  # an arm no pattern
                       for i, n in enumerate(names)                 # names (docstring)
                       if n in arm_names and i not in owner}
            for s in rest_sets:
                sets[s] = [i for i in range(len(names))
                           if (i not in owner and i not in default) or default.get(i) == s]
            for i, s in default.items():
                if s not in rest_sets:
                    sets.setdefault(s, []).append(i)
                owner[i] = s
            missing = [names[i] for i in range(len(names))
                       if i not in owner and not rest_sets]
            if missing:
                raise mf.fail("known", "quantities in no set (use \"rest\" for one set): "
                              + ", ".join(missing[:6]) + (" ..." if len(missing) > 6 else ""),
                              missing[0])
            for i in sets["actuated"]:
                if names[i] not in joint_role:
                    raise mf.fail("actuated", f"{names[i]!r} is not a joint; only active joints "
                                  "can be actuated", names[i])
                if joint_role[names[i]] != "active":
                    raise mf.fail("actuated", f"{names[i]!r} is a {joint_role[names[i]]} "
                                  "joint; only active joints can be actuated", names[i])
            if not sets["actuated"]:
                raise mf.fail("actuated", f"phase {ph}: no actuated quantity", [])
            phases[(mode, ph)] = PhasePartition(
                mode=mode, phase=ph, names=tuple(names),
                act=np.array(sets["actuated"], dtype=int), unk=np.array(sets["unknown"], dtype=int),
                des=np.array(sets["desired"], dtype=int), kno=np.array(sets["known"], dtype=int),
                swing=swing, stance=tuple(stance))
    return Partitions(phases, str(source))


def partitions_path(robot: str) -> Path:
    """The partitions file shipped beside a robot description (``<robot>.partitions.toml``)."""
    from hybrid_qp.robot.description import robot_path

    p = robot_path(robot)
    return p.with_name(p.stem + ".partitions.toml")


def load_partitions(path: str | Path, model: KinematicsModel) -> Partitions:
    """Load and validate a partitions TOML file against a model."""
    return parse_partitions(read_toml(path, PartitionError), model, path)


def analyze(model: KinematicsModel, partitions: Partitions, qj: np.ndarray | None = None,
            R_world_B: np.ndarray | None = None) -> list[dict[str, Any]]:
    """Dimensions, ranks, null space and conditioning of (11) for every phase.

    Returns one dict per phase with ``n_a, n_u, n_d, n_k, rows, rank_A, rank_AB, nullity,
    cond_A`` and ``kind`` (under-determined: rank_A < n_X; over-determined: the system is
    inconsistent in general, rank_AB > rank_A; exactly determined otherwise).
    """
    qj = model.q0 if qj is None else qj
    R = np.eye(3) if R_world_B is None else R_world_B
    out = []
    for part in partitions:
        sys = PartitionedSystem.build(model, part, qj, R)
        A, B = sys.A, sys.B
        sv = np.linalg.svd(A, compute_uv=False)
        tol = max(A.shape) * np.finfo(float).eps * (sv[0] if len(sv) else 1.0)
        rank_A = int(np.sum(sv > tol))
        rank_AB = int(np.linalg.matrix_rank(np.hstack([A, B])))
        n_X = A.shape[1]
        nullity = n_X - rank_A
        cond = float(sv[0] / sv[rank_A - 1]) if rank_A else float("inf")
        if rank_AB > rank_A:
            kind = "over-determined (inconsistent in general: least squares)"
        elif nullity > 0:
            kind = "under-determined"
        else:
            kind = "exactly determined"
        if rank_AB > rank_A and nullity > 0:
            kind = "over- and under-determined (least squares + null space)"
        out.append(dict(mode=part.mode, phase=part.phase, n_a=part.n_a, n_u=part.n_u,
                        n_d=part.n_d, n_k=part.n_k, rows=A.shape[0], rank_A=rank_A,
                        rank_AB=rank_AB, nullity=nullity, cond_A=cond, kind=kind))
    return out


def format_analysis(rows: list[dict[str, Any]]) -> str:
    head = (f"{'mode':<10}{'phase':<9}{'n_a':>4}{'n_u':>4}{'n_d':>4}{'n_k':>4}{'rows':>5}"
            f"{'rk(A)':>6}{'rk(AB)':>7}{'null':>5}{'cond(A)':>10}  kind")
    lines = [head]
    for r in rows:
        lines.append(f"{r['mode']:<10}{r['phase']:<9}{r['n_a']:>4}{r['n_u']:>4}{r['n_d']:>4}"
                     f"{r['n_k']:>4}{r['rows']:>5}{r['rank_A']:>6}{r['rank_AB']:>7}"
                     f"{r['nullity']:>5}{r['cond_A']:>10.3g}  {r['kind']}")
    return "\n".join(lines)


def cli_analyze(args: argparse.Namespace) -> int:
    """``hybrid-qp analyze``: print the analysis of every mode/phase at the nominal pose."""
    from hybrid_qp.robot.description import load_description

    model = KinematicsModel(load_description(args.robot))
    if args.partitions:
        files = [Path(args.partitions)]
    else:  # <robot>.partitions.toml and its variants <robot>.<variant>.partitions.toml
        default = partitions_path(args.robot)
        stem = default.name[:-len(".partitions.toml")]
        files = sorted({*default.parent.glob(f"{stem}.partitions.toml"),
                        *default.parent.glob(f"{stem}.*.partitions.toml")})
    if not files:
        raise PartitionError("no partitions file found", str(partitions_path(args.robot)))
    for path in files:
        parts = load_partitions(path, model)
        print(f"# {path.name} at the nominal configuration q0, body level")
        print(format_analysis(analyze(model, parts)))
        print()
    return 0
