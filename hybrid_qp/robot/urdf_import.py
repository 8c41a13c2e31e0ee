"""Import a URDF as a robot description (D-H rows), the inverse of :mod:`hybrid_qp.robot.urdf`.

``hybrid-qp import-urdf FILE --out DESC.toml [--mapping MAP.toml]`` writes a description
TOML of the schema of :mod:`hybrid_qp.robot.description`, which the rest of the project uses
unchanged.

Choice (stated here once): **D-H rows**, not a URDF-style joint form. Every limb of the
target robots fits standard D-H rows exactly: each joint's D-H frame is built from the common
normal between consecutive joint axes (below), so the import is exact, not a fit. What the
D-H schema cannot hold, and the importer therefore drops: URDF link names (the description
has joint names, which are kept; link ``k`` of a limb is the link moved by joint ``k``) and
rotational inertias (the description has a point mass per link; the model gives every link
``1e-4 * mass`` kg m^2). Masses and centres of mass are exact: each link's mass is lumped
with the links fixed to it (fixed joints, locked joints) into the joint that moves it, its
CoM the mass-weighted mean, so the whole robot's mass and CoM agree at every configuration.

Frames and conventions:

* **B** is the URDF base link's frame (``mapping.base``, default the root link). Its
  orientation is the URDF's (x forward, z up for the robots shipped).
* The **rigid body** is the base link and every link reached from it through ``fixed`` or
  **locked** joints (at their ``q0``); its mass and CoM become ``[body]``; ``body.size`` is
  the base link's collision box if it has one, else the box through the limbs' mounts (at
  least :data:`MIN_BODY_SIZE` a side).
* A **limb** is the chain of joints from a rigid-body link to its end link. Its frame 0
  (mount) has z on the first joint's axis, origin at that joint's URDF origin, x the
  projection of the base x (else y) on the plane normal to z.
* D-H frame ``k`` (``k < n``): z along joint ``k+1``'s URDF axis (same direction, so the
  joint variable and its sign are the URDF's), x along the common normal from axis ``k`` to
  axis ``k+1`` (for intersecting axes ``z_{k-1} x z_k``; for parallel axes the normal
  through the origin of frame ``k-1``, ``d = 0``; for coincident axes ``x_k = x_{k-1}``),
  origin where that normal meets axis ``k+1``. Frame ``n`` of the last joint is frame ``n-1``
  moved by the joint (row ``[0, 0, 0, 0]``).
* Link ``k`` of the URDF (the child of joint ``k``) equals the exported link ``L__J__link``
  times a constant transform: the round trip keeps every frame (checked by
  ``tests/test_urdf_import.py`` against Pinocchio at random configurations).
* **Wheels**: the last joint of a chain when it is ``continuous``, or ``revolute`` with no
  ``lower``/``upper`` (Centauro's wheels: Pinocchio reads them as ``[0, 0]``; here they are
  continuous), or named in ``mapping.wheels``. The radius is the wheel link's collision
  cylinder (its axis must be the joint axis) or sphere, or ``radius`` of the limb in the
  mapping. The leg-end frame is the nominal contact point at ``q0`` on the carrier (the
  frame before the wheel): y along the wheel axis, z the component of the body's z normal to
  it, x = y x z (so a positive wheel rate rolls towards +x), origin ``radius`` below the
  wheel centre along -z.
* **Feet**: the leg-end origin is the end link's origin (ANYmal's and Solo12's foot links
  sit at the foot sphere's centre), its orientation that of B at ``q0`` (z up).
  **Hands** (arms): the end frame is the end link's frame.
* **Trees**: a moving joint shared by two chains (Centauro's ``torso_yaw`` carries both arms
  and the head) is **locked** at its ``q0`` by default (the importer prints it and writes it
  in ``[notes]``); the chains hanging from it then mount on the rigid body.
* **Leg or arm** (when the mapping does not say): a chain ending in a wheel is a leg; else a
  leg when its end at ``q0`` is within :data:`LEG_END_BAND` of the lowest chain end.
* ``q0`` comes from ``mapping.q0``, else the SRDF ``group_state`` ``mapping.srdf_state`` of
  ``mapping.srdf`` (paths relative to the URDF), else the middle of the joint's limits.
* Limits beyond the description's ranges (a velocity over 10 turns/s, a limit over two
  turns) are clamped to the range and the clamp is written in ``[notes]``: never silently.

Mapping TOML (every field optional)::

    name = "centauro"                 # robot name (default: the URDF's)
    base = "pelvis"                   # base link (default: the root link)
    lock = ["torso_yaw"]              # joints held at q0 (plus the tree joints found)
    passive = []                      # joints of role passive (default: active)
    wheels = ["j_wheel_1"]            # wheel joints (default: inferred as above)
    srdf = "../srdf/centauro.srdf"    # q0 from this SRDF's group_state srdf_state
    srdf_state = "homing_nominal"
    gait_order = ["leg1", "leg4", "leg2", "leg3"]
    [q0]                              # joint = value [rad or m], overrides the SRDF
    [[limbs]]                         # when given, exactly these limbs (else inferred)
    name = "leg1"                     # limb name (default: the end link's name)
    kind = "leg"                      # or "arm" (default: inferred)
    end = "wheel_1"                   # the limb's end link
    start = "pelvis"                  # optional: the rigid-body link it hangs from (checked)
    radius = 0.124                    # optional wheel radius [m]
    end_kind = "lockable_wheel"       # optional: a wheel held still to walk on
"""

from __future__ import annotations

import argparse
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_qp.atomic import write_text_atomic
from hybrid_qp.config import Fields, read_text, read_toml
from hybrid_qp.exceptions import DescriptionError
from hybrid_qp.output import check_new_file, starts_with
from hybrid_qp.robot.description import (
    MAX_LENGTH,
    MAX_LINK_MASS,
    MAX_PRISMATIC,
    MAX_TURNS,
    MAX_TURNS_PER_S,
    parse_description,
)

__all__ = [
    "UrdfJoint",
    "UrdfLink",
    "UrdfTree",
    "LimbSpec",
    "ImportMapping",
    "ImportedLimb",
    "ImportResult",
    "read_urdf",
    "read_srdf_state",
    "load_mapping",
    "parse_mapping",
    "import_urdf",
    "description_toml",
    "write_description",
    "cli_import_urdf",
    "IMPORT_MARKER",
    "LEG_END_BAND",
    "MIN_BODY_SIZE",
]

IMPORT_MARKER = "generated by hybrid_qp.robot.urdf_import"
"""First-line comment of every description this module writes."""
LEG_END_BAND = 0.05
"""[m] a chain whose end at q0 lies within this of the lowest chain end is a leg."""
MIN_BODY_SIZE = 0.05
"""[m] least side of a body box derived from the limbs' mounts (a box needs a thickness)."""
_MOVING = ("revolute", "continuous", "prismatic")
_PARALLEL = 1e-9   # |z_a x z_b| below this: parallel axes
_MEET = 1e-9       # [m] closest-point distance below this: intersecting / coincident
_EXACT = 1e-10     # [m] the importer's own check of its D-H rows against the URDF


# --------------------------------------------------------------------------- URDF reading
@dataclass(frozen=True)
class UrdfJoint:
    """A URDF joint.

    Attributes:
        name, type: As in the file (``fixed``, ``revolute``, ``continuous``, ``prismatic``).
        parent, child: Link names.
        origin: 4x4 pose of the joint frame in the parent link frame [m].
        axis: Unit axis in the joint frame.
        lower, upper: Limits [rad or m]; ``None`` when the file gives none.
        velocity: Velocity limit [rad/s or m/s], ``None`` when absent.
    """

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float | None
    upper: float | None
    velocity: float | None

    @property
    def moving(self) -> bool:
        return self.type in _MOVING

    @property
    def unbounded(self) -> bool:
        """Continuous, or revolute without limits (Centauro's wheels)."""
        return self.type == "continuous" or (
            self.type == "revolute" and self.lower is None and self.upper is None)


@dataclass(frozen=True)
class UrdfLink:
    """A URDF link: ``mass`` [kg], ``com`` [m] in the link frame, collision shapes as
    ``(kind, size, origin)`` with kind ``cylinder`` (size (radius, length)), ``sphere``
    ((radius,)) or ``box`` ((x, y, z)) and origin a 4x4 pose in the link frame."""

    name: str
    mass: float
    com: np.ndarray
    collisions: tuple[tuple[str, tuple[float, ...], np.ndarray], ...]


@dataclass(frozen=True)
class UrdfTree:
    """A URDF's links and joints, with the tree's parent/children maps."""

    name: str
    source: str
    links: dict[str, UrdfLink]
    joints: dict[str, UrdfJoint]
    root: str
    parent_joint: dict[str, str]              # child link -> joint
    child_joints: dict[str, tuple[str, ...]]  # link -> joints, in file order


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """``Rz(y) Ry(p) Rx(r)`` (the URDF's and the description's rpy)."""
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """Inverse of :func:`_rpy_matrix` (pitch in [-pi/2, pi/2])."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.cos(pitch) > 1e-12:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put the whole rotation about z in yaw
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return (roll, pitch, yaw)


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _inv(T: np.ndarray) -> np.ndarray:
    R, p = T[:3, :3], T[:3, 3]
    return _pose(R.T, -R.T @ p)


def _floats(text: str | None, n: int, what: str, source: str) -> np.ndarray:
    if text is None:
        return np.zeros(n)
    try:
        v = np.array([float(s) for s in text.split()])
    except ValueError:
        raise DescriptionError(f"{what}: not {n} numbers: {text!r}", source, what,
                               text) from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise DescriptionError(f"{what}: expected {n} finite numbers, got {text!r}", source,
                               what, text)
    return v


def _origin(el: ET.Element | None, what: str, source: str) -> np.ndarray:
    if el is None:
        return np.eye(4)
    xyz = _floats(el.get("xyz"), 3, f"{what}.origin.xyz", source)
    rpy = _floats(el.get("rpy"), 3, f"{what}.origin.rpy", source)
    return _pose(_rpy_matrix(*rpy), xyz)


def _opt_float(el: ET.Element | None, key: str, what: str, source: str) -> float | None:
    if el is None or el.get(key) is None:
        return None
    return float(_floats(el.get(key), 1, f"{what}.{key}", source)[0])


def read_urdf(path: str | Path) -> UrdfTree:
    """Read a URDF's kinematic tree, inertials and collision shapes (meshes are ignored).

    Raises:
        DescriptionError: unreadable XML, a joint type other than fixed / revolute /
            continuous / prismatic, a mimic joint, a link with two parents, no single root,
            naming the joint or link.
    """
    src = str(path)
    text = read_text(path, DescriptionError)
    try:
        root_el = ET.fromstring(text)
    except ET.ParseError as exc:
        raise DescriptionError(f"not a readable URDF (XML error: {exc})", src) from None
    if root_el.tag != "robot":
        raise DescriptionError(f"not a URDF: the root element is <{root_el.tag}>, not <robot>",
                               src)
    links: dict[str, UrdfLink] = {}
    for el in root_el.findall("link"):
        name = el.get("name") or ""
        if not name or name in links:
            raise DescriptionError(f"link name {name!r} empty or given twice", src, "link", name)
        mass, com = 0.0, np.zeros(3)
        inertial = el.find("inertial")
        if inertial is not None:
            m = inertial.find("mass")
            mass = _opt_float(m, "value", f"link[{name}].inertial.mass", src) or 0.0
            if mass < 0.0:
                raise DescriptionError(f"negative mass {mass}", src,
                                       f"link[{name}].inertial.mass", mass)
            com = _origin(inertial.find("origin"), f"link[{name}].inertial", src)[:3, 3]
        shapes = []
        for col in el.findall("collision"):
            geo = col.find("geometry")
            if geo is None:
                continue
            T = _origin(col.find("origin"), f"link[{name}].collision", src)
            for kind, keys in (("cylinder", ("radius", "length")), ("sphere", ("radius",))):
                g = geo.find(kind)
                if g is not None:
                    vals = tuple(_opt_float(g, k, f"link[{name}].collision.{kind}", src) or 0.0
                                 for k in keys)
                    shapes.append((kind, vals, T))
            g = geo.find("box")
            if g is not None:
                size = _floats(g.get("size"), 3, f"link[{name}].collision.box.size", src)
                shapes.append(("box", tuple(float(s) for s in size), T))
        links[name] = UrdfLink(name, mass, com, tuple(shapes))
    joints: dict[str, UrdfJoint] = {}
    parent_joint: dict[str, str] = {}
    children: dict[str, list[str]] = {name: [] for name in links}
    for el in root_el.findall("joint"):
        name = el.get("name") or ""
        jtype = el.get("type") or ""
        what = f"joint[{name}]"
        if not name or name in joints:
            raise DescriptionError(f"joint name {name!r} empty or given twice", src, "joint",
                                   name)
        if jtype not in ("fixed", *_MOVING):
            raise DescriptionError(f"joint type {jtype!r} is not supported (fixed, revolute, "
                                   "continuous, prismatic)", src, f"{what}.type", jtype)
        if el.find("mimic") is not None:
            raise DescriptionError("mimic joints are not supported", src, f"{what}.mimic",
                                   name)
        pe, ce = el.find("parent"), el.find("child")
        parent = pe.get("link") if pe is not None else None
        child = ce.get("link") if ce is not None else None
        for key, link in (("parent", parent), ("child", child)):
            if link not in links:
                raise DescriptionError(f"{key} link {link!r} is not a link of the file", src,
                                       f"{what}.{key}", link)
        assert parent is not None and child is not None
        if child in parent_joint:
            raise DescriptionError(f"link {child!r} has two parent joints "
                                   f"({parent_joint[child]!r}, {name!r}): not a tree", src,
                                   f"{what}.child", child)
        axis = np.array([1.0, 0.0, 0.0])
        if jtype != "fixed":
            ax = el.find("axis")
            if ax is not None:
                axis = _floats(ax.get("xyz"), 3, f"{what}.axis.xyz", src)
            norm = float(np.linalg.norm(axis))
            if norm < 1e-12:
                raise DescriptionError("zero joint axis", src, f"{what}.axis.xyz",
                                       ax.get("xyz") if ax is not None else None)
            axis = axis / norm
        lim = el.find("limit")
        joint = UrdfJoint(name, jtype, parent, child, _origin(el.find("origin"), what, src),
                          axis, _opt_float(lim, "lower", f"{what}.limit", src),
                          _opt_float(lim, "upper", f"{what}.limit", src),
                          _opt_float(lim, "velocity", f"{what}.limit", src))
        joints[name] = joint
        parent_joint[child] = name
        children[parent].append(name)
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        raise DescriptionError(f"a URDF needs exactly one root link, found {roots}", src,
                               "link", roots)
    return UrdfTree(root_el.get("name") or "robot", src, links, joints, roots[0],
                    parent_joint, {k: tuple(v) for k, v in children.items()})


def read_srdf_state(path: str | Path, state: str) -> dict[str, float]:
    """The one-value joints of ``<group_state name=state>`` of an SRDF [rad or m].

    Raises:
        DescriptionError: unreadable file, or no such state (naming the states there are).
    """
    text = read_text(path, DescriptionError)
    try:
        root_el = ET.fromstring(text)
    except ET.ParseError as exc:
        raise DescriptionError(f"not a readable SRDF (XML error: {exc})", path) from None
    states = root_el.findall("group_state")
    for st in states:
        if st.get("name") == state:
            out: dict[str, float] = {}
            for j in st.findall("joint"):
                vals = (j.get("value") or "").split()
                if len(vals) == 1:  # a free-flyer's 7 numbers are not a joint of a limb
                    out[j.get("name") or ""] = float(vals[0])
            return out
    raise DescriptionError(f"no group_state {state!r}; states: "
                           + ", ".join(sorted({s.get('name') or '' for s in states})),
                           path, "srdf_state", state)


# --------------------------------------------------------------------------- mapping
@dataclass(frozen=True)
class LimbSpec:
    """One limb of a mapping: its name, kind (``None``: inferred), end link, optional start
    link, wheel radius [m] and end kind (``lockable_wheel`` for a wheel that is held to walk
    on; default ``wheel``, ``foot`` or ``hand``)."""

    name: str | None
    kind: str | None
    end: str
    start: str | None = None
    radius: float | None = None
    end_kind: str | None = None


@dataclass(frozen=True)
class ImportMapping:
    """What the URDF does not say (see the module docstring for each field)."""

    name: str | None = None
    base: str | None = None
    lock: tuple[str, ...] = ()
    passive: tuple[str, ...] = ()
    wheels: tuple[str, ...] | None = None
    srdf: str | None = None
    srdf_state: str | None = None
    q0: dict[str, float] = field(default_factory=dict)
    limbs: tuple[LimbSpec, ...] | None = None
    gait_order: tuple[str, ...] | None = None
    source: str = "<dict>"


def parse_mapping(data: dict[str, Any], source: str | Path = "<dict>") -> ImportMapping:
    """Validate a mapping table.

    Raises:
        DescriptionError: naming the field of the first problem.
    """
    f = Fields(data, source, "", DescriptionError)
    qf = f.table("q0", {})
    q0 = {key: qf.float(key) for key in qf.data}
    limbs: tuple[LimbSpec, ...] | None = None
    if f.has("limbs"):
        specs: list[LimbSpec] = []
        for lf in f.tables("limbs"):
            kind = lf.str("kind", None, choices=("leg", "arm")) if lf.has("kind") else None
            radius = (lf.float("radius", min=0.0, strict_min=True, max=MAX_LENGTH, unit="m")
                      if lf.has("radius") else None)
            end_kind = (lf.str("end_kind", None, choices=("wheel", "lockable_wheel"))
                        if lf.has("end_kind") else None)
            specs.append(LimbSpec(lf.name("name") if lf.has("name") else None, kind,
                                  lf.str("end"),
                                  lf.str("start") if lf.has("start") else None, radius,
                                  end_kind))
            lf.check_unknown(["name", "kind", "end", "start", "radius", "end_kind"])
        limbs = tuple(specs)
    mapping = ImportMapping(
        name=f.name("name") if f.has("name") else None,
        base=f.str("base") if f.has("base") else None,
        lock=tuple(f.str_list("lock", [])),
        passive=tuple(f.str_list("passive", [])),
        wheels=tuple(f.str_list("wheels")) if f.has("wheels") else None,
        srdf=f.str("srdf") if f.has("srdf") else None,
        srdf_state=f.str("srdf_state") if f.has("srdf_state") else None,
        q0=q0, limbs=limbs,
        gait_order=tuple(f.str_list("gait_order")) if f.has("gait_order") else None,
        source=str(source))
    if (mapping.srdf is None) != (mapping.srdf_state is None):
        raise f.fail("srdf_state" if mapping.srdf else "srdf",
                     "give srdf and srdf_state together")
    f.check_unknown(["name", "base", "lock", "passive", "wheels", "srdf", "srdf_state", "q0",
                     "limbs", "gait_order"])
    return mapping


def load_mapping(path: str | Path) -> ImportMapping:
    """Read and validate a mapping TOML."""
    return parse_mapping(read_toml(path, DescriptionError), path)


# --------------------------------------------------------------------------- import
@dataclass(frozen=True)
class ImportedLimb:
    """How one limb of the description maps onto the URDF (what the round-trip test uses).

    Attributes:
        name, kind: The description's limb.
        joints: The URDF joint names, in row order (the description's joint names).
        end_link: The URDF end link (the wheel link for a wheel).
        end_parent: The URDF link the leg-end frame is fixed to (the carrier for a wheel,
            else the last joint's child link).
        end_offset: 4x4 pose of the leg-end frame in ``end_parent``'s frame.
    """

    name: str
    kind: str
    joints: tuple[str, ...]
    end_link: str
    end_parent: str
    end_offset: np.ndarray


@dataclass(frozen=True)
class ImportResult:
    """A description table (TOML-ready, validated) and how it maps onto the URDF.

    Attributes:
        data: The description table (radians, metres).
        limbs: One :class:`ImportedLimb` per limb, in file order.
        locked: URDF joints held at ``q0`` in the rigid body, with their values.
        q0: Every moving URDF joint's ``q0`` [rad or m].
        notes: What the importer decided (also in ``data["notes"]``).
    """

    data: dict[str, Any]
    limbs: tuple[ImportedLimb, ...]
    locked: dict[str, float]
    q0: dict[str, float]
    notes: dict[str, str]


def _joint_motion(j: UrdfJoint, q: float) -> np.ndarray:
    """4x4 motion of joint ``j`` by ``q`` in its own frame."""
    if j.type == "prismatic":
        return _pose(np.eye(3), j.axis * q)
    if j.type == "fixed" or q == 0.0:
        return np.eye(4)
    a = j.axis
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    R = np.eye(3) + math.sin(q) * K + (1.0 - math.cos(q)) * (K @ K)
    return _pose(R, np.zeros(3))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _closest(p1: np.ndarray, u1: np.ndarray, p2: np.ndarray, u2: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of the non-parallel lines ``p1 + s u1`` and ``p2 + t u2``."""
    w = p1 - p2
    b = float(u1 @ u2)
    d, e = float(u1 @ w), float(u2 @ w)
    den = 1.0 - b * b
    s = (b * e - d) / den
    t = (e - b * d) / den
    return p1 + s * u1, p2 + t * u2


def _dh_frames(axes: list[tuple[np.ndarray, np.ndarray]], x_hint: np.ndarray
               ) -> tuple[list[np.ndarray], list[tuple[float, float, float, float]]]:
    """D-H frames ``F_0 .. F_n`` (4x4 in B) and rows ``[theta, d, a, alpha]`` of a chain
    whose joint ``k`` (1-based) has axis line ``axes[k-1] = (point, unit direction)`` in B
    (at the URDF's zero configuration)."""
    p1, z = axes[0]
    x = x_hint - (x_hint @ z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 1.0, 0.0]) - z[1] * z
    x = _unit(x)
    frames = [_pose(np.column_stack([x, np.cross(z, x), z]), p1)]
    rows = []
    for k in range(1, len(axes)):
        F = frames[-1]
        o, x0, z0 = F[:3, 3], F[:3, 0], F[:3, 2]
        p, u = axes[k]
        c = np.cross(z0, u)
        if np.linalg.norm(c) > _PARALLEL:
            c1, c2 = _closest(o, z0, p, u)
            if np.linalg.norm(c2 - c1) > _MEET:
                xk = _unit(c2 - c1)
            else:
                xk = _unit(c)
                c2 = c1
        else:
            c1 = o
            c2 = p + ((o - p) @ u) * u
            xk = _unit(c2 - c1) if np.linalg.norm(c2 - c1) > _MEET else x0
        zk = u
        Rk = np.column_stack([xk, np.cross(zk, xk), zk])
        frames.append(_pose(Rk, c2))
        theta = math.atan2(float(np.cross(x0, xk) @ z0), float(x0 @ xk))
        d = float((c1 - o) @ z0)
        a = float((c2 - c1) @ xk)
        alpha = math.atan2(float(np.cross(z0, zk) @ xk), float(z0 @ zk))
        rows.append((theta, d, a, alpha))
    frames.append(frames[-1].copy())
    rows.append((0.0, 0.0, 0.0, 0.0))
    return frames, rows


def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]])


class _Importer:
    """One import: the URDF, the mapping, and the poses at the zero / q0 configuration."""

    def __init__(self, tree: UrdfTree, mapping: ImportMapping) -> None:
        self.tree, self.m = tree, mapping
        self.src = tree.source
        self.notes: dict[str, str] = {}
        base = mapping.base or tree.root
        if base not in tree.links:
            raise DescriptionError(f"base link {base!r} is not a link of {self.src}",
                                   mapping.source, "base", base)
        if base != tree.root:
            raise DescriptionError(f"base link {base!r} is not the URDF's root link "
                                   f"{tree.root!r} (re-rooting is not supported)",
                                   mapping.source, "base", base)
        self.base = base
        for key, names in (("lock", mapping.lock), ("passive", mapping.passive),
                           ("wheels", mapping.wheels or ()), ("q0", tuple(mapping.q0))):
            for k, name in enumerate(names):
                if name not in tree.joints or not tree.joints[name].moving:
                    raise DescriptionError(f"{name!r} is not a moving joint of {self.src}",
                                           mapping.source, f"{key}[{k}]" if key != "q0"
                                           else f"q0.{name}", name)
        self.q0 = self._q0()

    # ------------------------------------------------------------------ q0 and poses
    def _q0(self) -> dict[str, float]:
        values: dict[str, float] = {}
        m = self.m
        if m.srdf is not None:
            assert m.srdf_state is not None
            srdf = Path(m.srdf)
            if not srdf.is_absolute():
                srdf = Path(self.src).parent / srdf
            values.update(read_srdf_state(srdf, m.srdf_state))
            self.notes["q0"] = f"q0 from the SRDF group_state {m.srdf_state!r} of {m.srdf}"
        values.update(m.q0)
        out = {}
        for name, j in self.tree.joints.items():
            if not j.moving:
                continue
            if name in values:
                out[name] = float(values[name])
            elif j.lower is not None and j.upper is not None:
                out[name] = 0.5 * (j.lower + j.upper)
            else:
                out[name] = 0.0
        return out

    def pose(self, link: str, q: dict[str, float] | None = None) -> np.ndarray:
        """4x4 pose of ``link`` in B at the configuration ``q`` (missing joints: 0)."""
        q = q or {}
        T = np.eye(4)
        while link != self.base:
            j = self.tree.joints[self.tree.parent_joint[link]]
            T = j.origin @ _joint_motion(j, q.get(j.name, 0.0)) @ T
            link = j.parent
        return T

    def path(self, link: str) -> list[str]:
        """The joints from the base to ``link``, base first."""
        out = []
        while link != self.base:
            name = self.tree.parent_joint[link]
            out.append(name)
            link = self.tree.joints[name].parent
        return out[::-1]

    # ------------------------------------------------------------------ structure
    def rigid(self, locked: set[str]) -> set[str]:
        """Links reached from the base through fixed and locked joints."""
        out, todo = {self.base}, [self.base]
        while todo:
            link = todo.pop()
            for name in self.tree.child_joints[link]:
                j = self.tree.joints[name]
                if (not j.moving or name in locked) and j.child not in out:
                    out.add(j.child)
                    todo.append(j.child)
        return out

    def chain(self, end: str, rigid: set[str]) -> tuple[str, list[str]]:
        """(start link in the rigid body, the joints from it to ``end``)."""
        joints: list[str] = []
        link = end
        while link not in rigid:
            name = self.tree.parent_joint[link]
            joints.append(name)
            link = self.tree.joints[name].parent
        return link, joints[::-1]

    def infer_ends(self, locked: set[str]) -> list[str]:
        """One end link per maximal chain, locking tree joints (joints shared by chains)."""
        tree = self.tree
        while True:
            rigid = self.rigid(locked)
            leaves = [ln for ln in tree.links if not tree.child_joints[ln] and ln not in rigid]
            moving: dict[str, tuple[str, ...]] = {}
            for leaf in leaves:
                _, js = self.chain(leaf, rigid)
                moving[leaf] = tuple(j for j in js if tree.joints[j].moving)
            sets = {leaf: set(v) for leaf, v in moving.items()}
            maximal = [lf for lf in leaves if moving[lf]
                       and not any(sets[lf] < sets[o] for o in leaves if o != lf)]
            groups: dict[tuple[str, ...], list[str]] = {}
            for lf in maximal:
                groups.setdefault(moving[lf], []).append(lf)
            shared = sorted({j for a in groups for b in groups if a != b
                             for j in set(a) & set(b)})
            if not shared:
                break
            roots = [j for j in shared if tree.joints[j].parent in rigid]
            for j in roots:
                locked.add(j)
            self.notes[f"tree_{'_'.join(roots)}"] = (
                f"joint(s) {', '.join(roots)} carry several chains (a tree): locked at q0, "
                "the chains hanging from them mount on the body")
        ends = []
        for chain_joints, lfs in groups.items():
            last = tree.joints[chain_joints[-1]]
            if len(lfs) == 1:
                ends.append(lfs[0])
            elif last.unbounded or (self.m.wheels and last.name in self.m.wheels):
                ends.append(last.child)
            else:
                raise DescriptionError(
                    f"the chain ending at joint {last.name!r} has several end links "
                    f"({', '.join(sorted(lfs))}): name the limb's end link in a mapping "
                    "([[limbs]] end = ...)", self.m.source, "limbs", sorted(lfs))
        return ends

    # ------------------------------------------------------------------ the import
    def run(self) -> ImportResult:
        tree, m = self.tree, self.m
        locked = set(m.lock)
        if m.limbs is None:
            ends = self.infer_ends(locked)
            specs = [LimbSpec(None, None, e) for e in ends]
        else:
            specs = list(m.limbs)
            for k, s in enumerate(specs):
                if s.end not in tree.links:
                    raise DescriptionError(f"end link {s.end!r} is not a link of {self.src}",
                                           m.source, f"limbs[{k}].end", s.end)
        rigid = self.rigid(locked)
        qlock = {j: self.q0[j] for j in locked}
        used: dict[str, str] = {}
        chains = []
        for k, s in enumerate(specs):
            if s.end in rigid:
                raise DescriptionError(f"end link {s.end!r} is fixed to the body (through "
                                       "fixed or locked joints)", m.source, f"limbs[{k}].end",
                                       s.end)
            start, js = self.chain(s.end, rigid)
            if s.start is not None and s.start != start:
                raise DescriptionError(f"limb ends at {s.end!r} starts at the body link "
                                       f"{start!r}, not {s.start!r}", m.source,
                                       f"limbs[{k}].start", s.start)
            for j in js:
                if tree.joints[j].moving and j in used:
                    raise DescriptionError(
                        f"joint {j!r} is on the limbs ending at {used[j]!r} and {s.end!r} (a "
                        "tree): lock it (mapping lock = [...])", m.source, f"limbs[{k}].end",
                        s.end)
                used[j] = s.end
            chains.append((k, s, start, js))
        loose = sorted(j for j, jt in tree.joints.items()
                       if jt.moving and j not in used and j not in locked)
        if loose:
            raise DescriptionError(f"moving joint(s) {', '.join(loose)} are on no limb and not "
                                   "locked: add them to the mapping's lock list or name the "
                                   "limb that ends past them", m.source, "lock", loose)
        limbs_data, imported = [], []
        lows = {s.end: self.pose(s.end, self.q0)[2, 3] for _, s, _, _ in chains}
        lowest = min(lows.values()) if lows else 0.0
        names: set[str] = set()
        for k, s, start, js in chains:
            moving = [j for j in js if tree.joints[j].moving]
            if not moving:
                raise DescriptionError(f"limb ending at {s.end!r} has no moving joint",
                                       m.source, f"limbs[{k}].end", s.end)
            last = tree.joints[moving[-1]]
            wheel = (last.name in m.wheels if m.wheels is not None else last.unbounded)
            kind = s.kind or ("leg" if wheel or lows[s.end] <= lowest + LEG_END_BAND
                              else "arm")
            if wheel and kind != "leg":
                raise DescriptionError(f"limb ending at {s.end!r} has a wheel but kind "
                                       f"{kind!r}", m.source, f"limbs[{k}].kind", kind)
            name = s.name or s.end
            if name in names:
                raise DescriptionError(f"duplicate limb name {name!r}", m.source,
                                       f"limbs[{k}].name", name)
            names.add(name)
            data, imp = self.limb(k, name, kind, start, moving, wheel, s, qlock)
            limbs_data.append(data)
            imported.append(imp)
        body = self.body(rigid, qlock, imported)
        desc: dict[str, Any] = {"name": m.name or tree.name, "angle_unit": "rad",
                                "dh_convention": "standard", "body": body}
        legs = [d["name"] for d in limbs_data if d["kind"] == "leg"]
        if m.gait_order is not None:
            desc["gait_order"] = list(m.gait_order)
        desc["limbs"] = limbs_data
        if locked:
            self.notes["locked"] = ("held at q0 in the body: " + ", ".join(
                f"{j} = {qlock[j]:.6g}" for j in sorted(locked)))
        self.notes["source"] = (f"imported from {Path(self.src).name} by "
                                "hybrid_qp.robot.urdf_import (D-H rows; rotational inertias "
                                "dropped, masses and CoMs lumped per joint link)")
        desc["notes"] = dict(sorted(self.notes.items()))
        if not legs:
            raise DescriptionError("no limb is a leg: name the legs in a mapping ([[limbs]] "
                                   "kind = \"leg\")", m.source, "limbs")
        parse_description(desc, f"<import of {self.src}>")  # the schema's own validation
        return ImportResult(desc, tuple(imported), qlock, dict(self.q0), dict(self.notes))

    def _limits(self, j: UrdfJoint, role: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        rev = j.type != "prismatic"
        travel = MAX_TURNS * 2.0 * math.pi if rev else MAX_PRISMATIC
        speed = MAX_TURNS_PER_S * 2.0 * math.pi if rev else MAX_PRISMATIC
        if role != "wheel":
            if j.unbounded:
                lo, hi = -travel, travel
                self.notes[f"limits_{j.name}"] = (f"{j.name} has no position limits: "
                                                  f"[-{travel:.6g}, {travel:.6g}] used")
            else:
                lo = j.lower if j.lower is not None else -travel
                hi = j.upper if j.upper is not None else travel
                if lo < -travel or hi > travel:
                    self.notes[f"limits_{j.name}"] = (
                        f"{j.name} limits [{lo:g}, {hi:g}] clamped to [-{travel:.6g}, "
                        f"{travel:.6g}] (the description's range)")
                    lo, hi = max(lo, -travel), min(hi, travel)
            out["lower"], out["upper"] = lo, hi
        vel = j.velocity
        if vel is None or vel <= 0.0:
            vel = speed
            self.notes[f"velocity_{j.name}"] = (f"{j.name} has no velocity limit: "
                                                f"{speed:.6g} used")
        elif vel > speed:
            self.notes[f"velocity_{j.name}"] = (f"{j.name} velocity {vel:g} clamped to "
                                                f"{speed:.6g} (10 turns/s, the description's "
                                                "range)")
            vel = speed
        out["velocity"] = vel
        return out

    def _lump(self, link: str, stop: set[str], q: dict[str, float]
              ) -> tuple[float, np.ndarray]:
        """Mass [kg] and CoM (in B at the configuration ``q``) of ``link`` and of every
        descendant not past a joint of ``stop``."""
        mass, moment = 0.0, np.zeros(3)
        todo = [link]
        while todo:
            ln = todo.pop()
            L = self.tree.links[ln]
            if L.mass > 0.0:
                T = self.pose(ln, q)
                mass += L.mass
                moment += L.mass * (T[:3, :3] @ L.com + T[:3, 3])
            for name in self.tree.child_joints[ln]:
                if name not in stop:
                    todo.append(self.tree.joints[name].child)
        return mass, (moment / mass if mass > 0.0 else np.zeros(3))

    def limb(self, k: int, name: str, kind: str, start: str, moving: list[str], wheel: bool,
             spec: LimbSpec, qlock: dict[str, float]
             ) -> tuple[dict[str, Any], ImportedLimb]:
        tree, m = self.tree, self.m
        # the URDF's zero configuration, the body's locked joints at q0 (a locked joint of
        # this limb is a row like the others: its q0 is the description's)
        zero = {j: v for j, v in qlock.items() if j not in moving}
        axes = []
        for jn in moving:
            j = tree.joints[jn]
            T = self.pose(j.parent, zero) @ j.origin
            axes.append((T[:3, 3].copy(), _unit(T[:3, :3] @ j.axis)))
        frames, rows = _dh_frames(axes, np.array([1.0, 0.0, 0.0]))
        # the importer's own check: the D-H chain reproduces every joint's axis line
        for i, jn in enumerate(moving):
            F = frames[0]
            for r in rows[:i]:
                F = F @ _dh(*r)
            p, u = axes[i]
            if (np.linalg.norm(np.cross(F[:3, 3] - p, u)) > _EXACT
                    or np.linalg.norm(F[:3, 2] - u) > _EXACT):
                raise DescriptionError(f"internal: the D-H frame of {jn!r} misses its axis",
                                       self.src, "joint", jn)
        stop = set(moving)
        joints = []
        for i, jn in enumerate(moving):
            j = tree.joints[jn]
            role = ("wheel" if wheel and i == len(moving) - 1 else
                    "locked" if jn in m.lock else
                    "passive" if jn in m.passive else "active")
            mass, com_b = self._lump(j.child, stop, zero)
            Fk = frames[i + 1]
            com = (_inv(Fk) @ np.append(com_b, 1.0))[:3]
            if mass > MAX_LINK_MASS:
                raise DescriptionError(f"link of {jn!r} weighs {mass} kg > {MAX_LINK_MASS}",
                                       self.src, "joint", jn)
            row = rows[i]
            jd: dict[str, Any] = {"name": jn, "type": "prismatic" if j.type == "prismatic"
                                  else "revolute", "role": role,
                                  "dh": [row[0], row[1], row[2], row[3]]}
            jd.update(self._limits(j, role))
            if role != "wheel":
                q0 = min(max(self.q0[jn], jd["lower"]), jd["upper"])
                if q0 != self.q0[jn]:
                    self.notes[f"q0_{jn}"] = (f"{jn} q0 {self.q0[jn]:g} outside its limits: "
                                              f"{q0:g} used")
                    self.q0[jn] = q0
                jd["q0"] = q0
            jd["mass"] = mass
            jd["com"] = [float(c) for c in com]
            joints.append(jd)
        # the end
        mount = frames[0]
        carrier_index = len(moving) - 1 if wheel else len(moving)
        q0pose = dict(self.q0)
        q0pose.update(qlock)
        if wheel:
            wj = tree.joints[moving[-1]]
            radius, centre = self._wheel(k, wj, spec)
            # at q0: wheel axis and centre in B, contact frame on the carrier
            Tw = self.pose(wj.parent, q0pose) @ wj.origin
            u = _unit(Tw[:3, :3] @ wj.axis)
            c = Tw[:3, :3] @ centre + Tw[:3, 3]
            zb = np.array([0.0, 0.0, 1.0])
            n = zb - (zb @ u) * u
            if np.linalg.norm(n) < 1e-6:
                raise DescriptionError(f"wheel {wj.name!r} has a vertical axis at q0: no "
                                       "contact point", self.src, "joint", wj.name)
            n = _unit(n)
            E_b = _pose(np.column_stack([np.cross(u, n), u, n]), c - radius * n)
            end_kind = spec.end_kind or "wheel"
            end_link = wj.child
            end_parent = wj.parent
        else:
            if spec.end_kind is not None:
                raise DescriptionError(f"end_kind {spec.end_kind!r} needs a wheel; the limb "
                                       f"ending at {spec.end!r} has none", m.source,
                                       f"limbs[{k}].end_kind", spec.end_kind)
            radius = 0.0
            Te = self.pose(spec.end, q0pose)
            if kind == "leg":
                E_b = _pose(np.eye(3), Te[:3, 3])
                end_kind = "foot"
            else:
                E_b = Te
                end_kind = "hand"
            end_link = spec.end
            end_parent = tree.joints[moving[-1]].child
        # the carrier D-H frame at q0 (B): mount and rows with the q0 joint values
        Fc = mount.copy()
        for i in range(carrier_index):
            jn = moving[i]
            r = rows[i]
            qv = q0pose[jn]
            if tree.joints[jn].type == "prismatic":
                Fc = Fc @ _dh(r[0], r[1] + qv, r[2], r[3])
            else:
                Fc = Fc @ _dh(r[0] + qv, r[1], r[2], r[3])
        E_c = _inv(Fc) @ E_b
        end_data: dict[str, Any] = {"kind": end_kind}
        if wheel:
            end_data["radius"] = radius
        end_data["xyz"] = [float(v) for v in E_c[:3, 3]]
        end_data["rpy"] = list(_matrix_rpy(E_c[:3, :3]))
        # the end frame in end_parent's frame (for the round-trip test)
        E_p = _inv(self.pose(end_parent, q0pose)) @ E_b
        data = {"name": name, "kind": kind,
                "mount": {"xyz": [float(v) for v in mount[:3, 3]],
                          "rpy": list(_matrix_rpy(mount[:3, :3]))},
                "joints": joints, "end": end_data}
        return data, ImportedLimb(name, kind, tuple(moving), end_link, end_parent, E_p)

    def _wheel(self, k: int, wj: UrdfJoint, spec: LimbSpec) -> tuple[float, np.ndarray]:
        """(radius [m], wheel centre in the wheel joint's frame)."""
        link = self.tree.links[wj.child]
        for kind, size, T in link.collisions:
            if kind == "cylinder":
                if np.linalg.norm(np.cross(T[:3, 2], wj.axis)) > 1e-6:
                    continue
            elif kind != "sphere":
                continue
            c = T[:3, 3]
            centre = (c @ wj.axis) * wj.axis  # on the axis, in the joint frame (= link frame)
            radius = spec.radius if spec.radius is not None else size[0]
            if spec.radius is None:
                self.notes[f"radius_{wj.child}"] = (f"wheel radius {radius:g} m from the "
                                                    f"collision {kind} of {wj.child}")
            return radius, centre
        if spec.radius is None:
            raise DescriptionError(
                f"wheel joint {wj.name!r} (the chain's last joint, {wj.type}"
                + (" without limits" if wj.type == "revolute" else "") + f"): its link "
                f"{wj.child!r} has no collision cylinder along its axis nor sphere: give the "
                "limb's radius in a mapping, or list the wheels there (wheels = [] if it is "
                "not a wheel)", self.m.source, f"limbs[{k}].radius")
        return spec.radius, np.zeros(3)

    def body(self, rigid: set[str], qlock: dict[str, float],
             limbs: list[ImportedLimb]) -> dict[str, Any]:
        stop = {j for j in self.tree.joints if self.tree.joints[j].moving and j not in qlock}
        mass, com = self._lump(self.base, stop, qlock)
        if mass <= 0.0:
            raise DescriptionError(f"the body (links {sorted(rigid)}) has no mass", self.src,
                                   "link", self.base)
        size = None
        for kind, dims, _T in self.tree.links[self.base].collisions:
            if kind == "box":
                size = [float(v) for v in dims]
                break
        if size is None:
            pts = np.array([self.pose(self.tree.joints[lb.joints[0]].parent, qlock)[:3, 3]
                            + (self.pose(self.tree.joints[lb.joints[0]].parent, qlock)[:3, :3]
                               @ self.tree.joints[lb.joints[0]].origin[:3, 3])
                            for lb in limbs])
            size = [max(float(v), MIN_BODY_SIZE) for v in 2.0 * np.max(np.abs(pts), axis=0)]
            self.notes["body_size"] = ("body size: the box through the limbs' mounts (at "
                                       f"least {MIN_BODY_SIZE:g} m a side)")
        return {"mass": mass, "com": [float(c) for c in com], "size": size}


def import_urdf(path: str | Path, mapping: ImportMapping | None = None) -> ImportResult:
    """Import ``path`` as a description table (see the module docstring).

    Raises:
        DescriptionError: a URDF or mapping problem, naming the file, field and value.
    """
    tree = read_urdf(path)
    # without a mapping, an inference's error names the URDF (its mapping is the defaults)
    return _Importer(tree, mapping or ImportMapping(source=f"{path} (no mapping)")).run()


# --------------------------------------------------------------------------- TOML output
def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v + 0.0)  # repr: exact round trip; + 0.0 turns -0.0 into 0.0
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def description_toml(data: dict[str, Any], header: str = "") -> str:
    """The TOML text of a description table written by :func:`import_urdf` (floats written
    with ``repr``, so reading it back gives the same numbers)."""
    lines = [f"# {IMPORT_MARKER}"]
    lines += [f"# {h}" if h else "#" for h in header.splitlines()]
    for key in ("name", "angle_unit", "dh_convention", "gait_order"):
        if key in data:
            lines.append(f"{key} = {_value(data[key])}")
    for table in ("notes", "body"):
        if table in data:
            lines += ["", f"[{table}]"]
            lines += [f"{k} = {_value(v)}" for k, v in data[table].items()]
    for limb in data["limbs"]:
        lines += ["", "[[limbs]]"]
        lines += [f"{k} = {_value(limb[k])}" for k in ("name", "kind", "mount")]
        for j in limb["joints"]:
            lines += ["[[limbs.joints]]"]
            lines += [f"{k} = {_value(v)}" for k, v in j.items()]
        lines += ["[limbs.end]"]
        lines += [f"{k} = {_value(v)}" for k, v in limb["end"].items()]
    return "\n".join(lines) + "\n"


def write_description(result: ImportResult, path: str | Path, *, header: str = "",
                      force: bool = False) -> Path:
    """Write ``result`` as TOML at ``path`` (atomically; an existing file is replaced only
    when this module wrote it and ``force`` is given)."""
    p = check_new_file(path, "write the description", force=force,
                       ours=starts_with(IMPORT_MARKER))
    p.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(p, description_toml(result.data, header))
    return p


def cli_import_urdf(args: argparse.Namespace) -> int:
    """``hybrid-qp import-urdf FILE --out DESC.toml [--mapping MAP.toml] [--force]``."""
    mapping = load_mapping(args.mapping) if args.mapping else None
    result = import_urdf(args.file, mapping)
    header = f"from {Path(args.file).name}" + (
        f" with the mapping {Path(args.mapping).name}" if args.mapping else "")
    path = write_description(result, args.out, header=header,
                             force=getattr(args, "force", False))
    legs = [lb.name for lb in result.limbs if lb.kind == "leg"]
    arms = [lb.name for lb in result.limbs if lb.kind == "arm"]
    print(f"wrote {path}: {len(legs)} legs ({', '.join(legs)}), {len(arms)} arms"
          + (f" ({', '.join(arms)})" if arms else ""))
    for key, note in result.notes.items():
        if key != "source":
            print(f"  {note}")
    return 0
