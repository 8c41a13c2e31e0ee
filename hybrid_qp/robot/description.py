"""Robot descriptions: body, limbs, D-H rows, joints with roles and limits, leg-ends.

Conventions (owned here, used everywhere):

* **D-H convention: standard (distal)**. Row ``[theta, d, a, alpha]`` of joint ``k`` gives
  ``T_{k-1,k} = Rz(theta + q_k) Tz(d) Tx(a) Rx(alpha)`` for a revolute joint and
  ``Rz(theta) Tz(d + q_k) Tx(a) Rx(alpha)`` for a prismatic one: joint ``k`` moves about /
  along the z axis of frame ``k-1``. Frame 0 of a limb is its **mount frame**, placed on the
  body by ``mount.xyz`` [m] and ``mount.rpy`` [rad, or deg with ``angle_unit = "deg"``].
* ``rpy`` everywhere means ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (fixed-axis X-Y-Z).
* Body frame **B**: x forward, y left, z up, origin at the body's geometric centre.
* Units: SI (m, kg, s), angles in radians inside the package. A file may declare
  ``angle_unit = "deg"`` once at the top; its angles (``dh`` theta/alpha, revolute
  limits and velocities, ``rpy``, ``q0``) are converted on load.
* Joint roles: ``active`` (actuated, commanded by a controller), ``passive`` (never
  commanded; compliant or held, per mode, see ``compliant`` below), ``wheel`` (the spin of a
  leg-end wheel; it does not move the leg-end frame, whose origin is the contact point on the
  wheel's carrier), ``locked`` (held at ``q0``).
* ``compliant`` (passive joints only): the locomotion modes (:data:`LOCOMOTION_MODES`,
  ``"rolling"``, ``"walking"``) in which the joint is free to conform to the terrain; in the
  other modes it is held where it is. Default :data:`DEFAULT_COMPLIANT` = ``["walking"]``
  (SILO4's wrists: compliant while walking, locked while rolling). A rover's suspension
  joints declare ``compliant = ["rolling", "walking"]``. A mode that is not a locomotion
  mode, a mode given twice, or ``compliant`` on a joint of another role is rejected naming
  the field. The plant (:mod:`hybrid_qp.sim.plant`) is what reads it.
* Leg-end frame **E_i**: placed by ``end.xyz``/``end.rpy`` relative to the frame of the last
  non-wheel row (the wheel's carrier). For wheels it sits at the nominal contact point with
  x along the rolling direction, y along the axle, z along the contact normal.

A limb may name a ``template``: a table under ``[templates.NAME]`` holding ``joints`` and
``end``, so that identical legs are written once.

Ranges (in the file's units; one turn is 360 deg or 2 pi rad; a value outside is rejected
naming the file, the field, the value and the range):

* ``name`` (robot, limbs, joints): a name, letters, digits, ``_``, ``-``, ``.``; at most
  128 characters;
* lengths (``dh`` d and a, every ``xyz``, ``com``, ``body.size``, ``end.radius``):
  ``|x| <= MAX_LENGTH = 10`` m (sizes and radii >= 0, wheel radii > 0);
* angles (``dh`` theta and alpha, every ``rpy``): within one turn of 0;
* joint ``lower``, ``upper``, ``q0``: within two turns of 0 (revolute) or ``|x| <= 10`` m
  (prismatic); ``velocity``: (0, 10 turns/s] (revolute) or (0, 10] m/s (prismatic);
* ``mass``: [0, MAX_LINK_MASS = 1e3] kg per link, body (0, MAX_BODY_MASS = 1e4] kg;
* ``[notes]``: texts of at most 10000 characters.

Robot-level choices that generic code would otherwise hard-code (all optional):

* ``gait_order``: the legs in crawl swing order, the default of a scenario's ``gait.order``
  (absent: None, and a scenario takes the wave gait of the legs' nominal positions,
  :func:`hybrid_qp.sim.gait.wave_order`). Distinct leg names.
* ``com_shift`` [0, 1] and ``body_height`` (0, 10] m: the defaults of a scenario's
  ``gait.com_shift`` and ``reference.body_height`` (absent: derived from the geometry by
  the scenario, :mod:`hybrid_qp.sim.scenario`).
* ``[figures]``: the legs the report draws (:mod:`hybrid_qp.report.plots`): ``cycle_leg``
  (Fig. 4, active joints over the first walking cycle) and ``joints_leg`` (Fig. 6, active
  joints over the whole run); each defaults to the last leg.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

from hybrid_qp.config import Fields, check_name, range_violation, read_toml, resolve_named_file
from hybrid_qp.exceptions import DescriptionError
from hybrid_qp.shipped import ROBOTS_DIR

__all__ = [
    "DHRow",
    "Joint",
    "LegEnd",
    "Limb",
    "Body",
    "FigureLegs",
    "RobotDescription",
    "load_description",
    "parse_description",
    "read_gait_order",
    "robot_path",
    "shipped_robots",
    "DEFAULT_COMPLIANT",
    "JOINT_ROLES",
    "JOINT_TYPES",
    "LOCOMOTION_MODES",
    "END_KINDS",
]

JointType = Literal["revolute", "prismatic"]
JointRole = Literal["active", "passive", "wheel", "locked"]
EndKind = Literal["wheel", "foot", "lockable_wheel", "hand"]
JOINT_TYPES: tuple[str, ...] = ("revolute", "prismatic")
JOINT_ROLES: tuple[str, ...] = ("active", "passive", "wheel", "locked")
END_KINDS: tuple[str, ...] = ("wheel", "foot", "lockable_wheel", "hand")
LOCOMOTION_MODES: tuple[str, ...] = ("rolling", "walking")
"""The modes a passive joint may be ``compliant`` in (the plant's modes)."""
DEFAULT_COMPLIANT: tuple[str, ...] = ("walking",)
"""The modes a passive joint is compliant in when its ``compliant`` field is absent."""

MAX_LENGTH = 10.0
"""Largest length or offset in a description [m]."""
MAX_LINK_MASS = 1e3
"""Largest mass of one link [kg]."""
MAX_BODY_MASS = 1e4
"""Largest body mass [kg]."""
MAX_PRISMATIC = 10.0
"""Largest ``|lower|``, ``|upper|``, ``|q0|`` [m] and velocity [m/s] of a prismatic joint."""
MAX_TURNS, MAX_TURNS_PER_S = 2.0, 10.0
"""Largest revolute limit or ``q0`` [turns], and velocity [turns/s]."""


@dataclass(frozen=True)
class DHRow:
    """One standard D-H row: ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` ([rad], [m], [m], [rad])."""

    theta: float
    d: float
    a: float
    alpha: float


@dataclass(frozen=True)
class Joint:
    """A joint of a limb.

    Attributes:
        name: Unique within the limb.
        type: ``revolute`` or ``prismatic``.
        role: ``active``, ``passive``, ``wheel`` or ``locked``.
        dh: Its D-H row (the joint variable adds to ``theta`` or ``d``).
        lower, upper: Position limits [rad or m] (``-inf``/``inf`` allowed for wheels).
        velocity: Velocity limit [rad/s or m/s], > 0.
        q0: Nominal value [rad or m] (standing pose; the locked value for ``locked``).
        mass: Mass of the link the joint moves [kg], >= 0.
        com: That link's CoM in the joint's distal D-H frame [m].
        compliant: The modes (of :data:`LOCOMOTION_MODES`, in that order) in which the joint
            conforms to the terrain; ``None`` (the default) means :data:`DEFAULT_COMPLIANT`
            for a passive joint and ``()`` for the others (normalised on construction).
    """

    name: str
    type: JointType
    role: JointRole
    dh: DHRow
    lower: float
    upper: float
    velocity: float
    q0: float
    mass: float
    com: tuple[float, float, float]
    compliant: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.compliant is None:
            modes = DEFAULT_COMPLIANT if self.role == "passive" else ()
            object.__setattr__(self, "compliant", modes)

    def compliant_in(self, mode: str) -> bool:
        """Whether the joint conforms to the terrain in ``mode`` (always False unless
        passive)."""
        return self.role == "passive" and mode in (self.compliant or ())

    @property
    def mid(self) -> float:
        """Mid value of the position range (``q0`` for unbounded joints)."""
        if math.isfinite(self.lower) and math.isfinite(self.upper):
            return 0.5 * (self.lower + self.upper)
        return self.q0


@dataclass(frozen=True)
class LegEnd:
    """The end of a limb: wheel, foot, lockable wheel (legs) or hand (arms).

    Attributes:
        kind: One of :data:`END_KINDS`.
        radius: Wheel radius [m] (0 for feet and hands).
        xyz, rpy: Pose of the leg-end frame in the carrier frame [m], [rad].
    """

    kind: EndKind
    radius: float
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]


@dataclass(frozen=True)
class Limb:
    """A leg or an arm mounted on the body.

    Attributes:
        name: Unique limb name.
        kind: ``leg`` (its end touches the ground) or ``arm``.
        mount_xyz, mount_rpy: Pose of the limb's frame 0 in the body frame B [m], [rad].
        joints: Joints from the body outwards.
        end: The leg-end.
    """

    name: str
    kind: Literal["leg", "arm"]
    mount_xyz: tuple[float, float, float]
    mount_rpy: tuple[float, float, float]
    joints: tuple[Joint, ...]
    end: LegEnd

    def joints_with_role(self, *roles: str) -> list[Joint]:
        return [j for j in self.joints if j.role in roles]


@dataclass(frozen=True)
class Body:
    """The main body: mass [kg], CoM in B [m], box size (length, width, height) [m]."""

    mass: float
    com: tuple[float, float, float]
    size: tuple[float, float, float]


@dataclass(frozen=True)
class FigureLegs:
    """The legs the report's figures draw.

    Attributes:
        cycle_leg: Fig. 4: its active joints over the first walking cycle.
        joints_leg: Fig. 6: its active joints over the whole run.
    """

    cycle_leg: str
    joints_leg: str


@dataclass(frozen=True)
class RobotDescription:
    """A whole robot: body and limbs. Legs come first in :attr:`legs` order of the file.

    Attributes:
        gait_order: Leg names in crawl swing order (a scenario's default ``gait.order``;
            None when the file does not give it).
        figures: The legs the report's figures draw.
        com_shift: The robot's default gait CoM shift [-] (None: from the geometry).
        body_height: The robot's default body height above its contacts [m] (None: the
            nominal height at q0).
    """

    name: str
    body: Body
    limbs: tuple[Limb, ...]
    gait_order: tuple[str, ...] | None
    figures: FigureLegs
    source: str = "<dict>"
    notes: dict[str, Any] = field(default_factory=dict, compare=False)
    com_shift: float | None = None
    body_height: float | None = None

    @property
    def legs(self) -> list[Limb]:
        return [lb for lb in self.limbs if lb.kind == "leg"]

    @property
    def can_roll(self) -> bool:
        """Whether every leg ends in a wheel (``wheel`` or ``lockable_wheel``): a robot with
        a point foot cannot be in rolling mode."""
        return all(lb.end.kind in ("wheel", "lockable_wheel") for lb in self.legs)

    @property
    def arms(self) -> list[Limb]:
        return [lb for lb in self.limbs if lb.kind == "arm"]

    def limb(self, name: str) -> Limb:
        for lb in self.limbs:
            if lb.name == name:
                return lb
        raise DescriptionError(f"no limb named {name!r}; limbs: "
                               + ", ".join(lb.name for lb in self.limbs), self.source, "limbs",
                               name)

    @property
    def total_mass(self) -> float:
        return self.body.mass + sum(j.mass for lb in self.limbs for j in lb.joints)


# --------------------------------------------------------------------------- parsing
_NAME_RE = re.compile(r"[A-Za-z0-9_.\-]+")


def _check_name(f: Fields, name: str) -> None:
    """Limb and joint names become ``"<limb>/<joint>"`` frame names, URDF and C names."""
    if not name:
        raise f.fail("name", "must not be empty", name)
    check_name(name, f.source, f._f("name"), f.error)
    if not _NAME_RE.fullmatch(name):
        raise f.fail("name", f"invalid name {name!r}: use only letters, digits, '_', '-' "
                     "and '.' (no '/' or spaces)", name)


def _turn(scale: float) -> float:
    """One turn in the file's angle unit (``scale``: radians per unit)."""
    return 360.0 if scale != 1.0 else 2.0 * math.pi


def _unit(scale: float) -> str:
    return "deg" if scale != 1.0 else "rad"


def _dh_row(f: Fields, scale: float) -> DHRow:
    """``dh = [theta, d, a, alpha]``: angles within one turn, lengths within MAX_LENGTH."""
    row = f.vector("dh", length=4)
    for k, bound, unit in ((0, _turn(scale), _unit(scale)), (1, MAX_LENGTH, "m"),
                           (2, MAX_LENGTH, "m"), (3, _turn(scale), _unit(scale))):
        bad = range_violation(row[k], -bound, bound, unit=unit)
        if bad:
            raise f.fail(f"dh[{k}]", bad, row[k])
    return DHRow(theta=row[0] * scale, d=row[1], a=row[2], alpha=row[3] * scale)


def _lengths(f: Fields, key: str, default: list[float] | None = None
             ) -> tuple[float, float, float]:
    """A 3-vector of lengths in [-MAX_LENGTH, MAX_LENGTH] m."""
    v = f.vector(key, default, length=3, min=-MAX_LENGTH, max=MAX_LENGTH, unit="m")
    return (v[0], v[1], v[2])


def _angles(f: Fields, key: str, scale: float) -> tuple[float, float, float]:
    """An ``rpy`` 3-vector within one turn, converted to [rad]."""
    t = _turn(scale)
    v = f.vector(key, [0.0, 0.0, 0.0], length=3, min=-t, max=t, unit=_unit(scale))
    return (v[0] * scale, v[1] * scale, v[2] * scale)


def _parse_joint(f: Fields, scale: float, names: set[str]) -> Joint:
    name = f.str("name")
    _check_name(f, name)
    if name in names:
        raise f.fail("name", f"duplicate joint name {name!r} in this limb", name)
    names.add(name)
    jtype = f.str("type", "revolute", choices=JOINT_TYPES)
    role = f.str("role", choices=JOINT_ROLES)
    dh = _dh_row(f, scale)
    lin_scale = scale if jtype == "revolute" else 1.0
    travel = MAX_TURNS * _turn(scale) if jtype == "revolute" else MAX_PRISMATIC
    speed = MAX_TURNS_PER_S * _turn(scale) if jtype == "revolute" else MAX_PRISMATIC
    unit = _unit(scale) if jtype == "revolute" else "m"
    unbounded = role == "wheel"
    if unbounded and not f.has("lower") and not f.has("upper"):
        lower, upper = -math.inf, math.inf
    else:
        lower = f.float("lower", min=-travel, max=travel, unit=unit) * lin_scale
        upper = f.float("upper", min=-travel, max=travel, unit=unit) * lin_scale
    def in_file_unit(v: float) -> str:  # messages quote values as written in the file
        return f"{v / lin_scale:g}"

    if lower > upper:
        raise f.fail("lower", f"lower limit {in_file_unit(lower)} > upper limit "
                     f"{in_file_unit(upper)}", f.data["lower"])
    velocity = f.float("velocity", min=0.0, strict_min=True, max=speed,
                       unit=f"{unit}/s") * lin_scale
    default_q0 = 0.5 * (lower + upper) if math.isfinite(lower) and math.isfinite(upper) else 0.0
    q0 = (f.float("q0", min=-travel, max=travel, unit=unit) * lin_scale if f.has("q0")
          else default_q0)
    if not lower <= q0 <= upper:
        raise f.fail("q0", f"nominal value {in_file_unit(q0)} outside [{in_file_unit(lower)}, "
                     f"{in_file_unit(upper)}]", f.data.get("q0"))
    mass = f.float("mass", 0.0, min=0.0, max=MAX_LINK_MASS, unit="kg")
    com = _lengths(f, "com", [0.0, 0.0, 0.0])
    compliant = _compliant(f, role)
    f.check_unknown(["name", "type", "role", "dh", "lower", "upper", "velocity", "q0",
                     "mass", "com", "compliant"])
    return Joint(name, jtype, role, dh, lower, upper, velocity, q0, mass, com,  # type: ignore[arg-type]
                 compliant)


def _compliant(f: Fields, role: str) -> tuple[str, ...]:
    """``compliant``: distinct modes of LOCOMOTION_MODES, for passive joints only; returned
    in LOCOMOTION_MODES order."""
    if role != "passive":
        if f.has("compliant"):
            raise f.fail("compliant", f"only a passive joint can be compliant; this joint's "
                         f"role is {role!r}", f.data["compliant"])
        return ()
    modes = f.str_list("compliant", list(DEFAULT_COMPLIANT))
    for k, mode in enumerate(modes):
        if mode not in LOCOMOTION_MODES:
            raise f.fail(f"compliant[{k}]", f"unknown mode {mode!r}; modes: "
                         + ", ".join(LOCOMOTION_MODES), mode)
    if len(set(modes)) != len(modes):
        raise f.fail("compliant", f"a mode appears twice in {modes}", modes)
    return tuple(m for m in LOCOMOTION_MODES if m in modes)


def _parse_end(f: Fields, scale: float, limb_kind: str) -> LegEnd:
    kinds = ("hand",) if limb_kind == "arm" else ("wheel", "foot", "lockable_wheel")
    kind = f.str("kind", choices=kinds)
    if kind in ("wheel", "lockable_wheel"):
        radius = f.float("radius", min=0.0, strict_min=True, max=MAX_LENGTH, unit="m")
    else:
        radius = f.float("radius", 0.0, min=0.0, max=MAX_LENGTH, unit="m")
    xyz = _lengths(f, "xyz", [0.0, 0.0, 0.0])
    rpy = _angles(f, "rpy", scale)
    f.check_unknown(["kind", "radius", "xyz", "rpy"])
    return LegEnd(kind, radius, xyz, rpy)  # type: ignore[arg-type]


def _parse_limb(f: Fields, scale: float, templates: dict[str, Any], names: set[str]) -> Limb:
    name = f.str("name")
    _check_name(f, name)
    if name in names:
        raise f.fail("name", f"duplicate limb name {name!r}", name)
    names.add(name)
    kind = f.str("kind", choices=("leg", "arm"))
    mount = f.table("mount", {})
    mount_xyz = _lengths(mount, "xyz")
    mount_rpy = _angles(mount, "rpy", scale)
    mount.check_unknown(["xyz", "rpy"])
    src: Fields = f
    if f.has("template"):
        tname = f.str("template")
        if tname not in templates:
            raise f.fail("template", f"unknown template {tname!r}; templates: "
                         + (", ".join(templates) or "(none)"), tname)
        src = Fields(templates[tname], f.source, f"templates.{tname}", f.error)
        for key in ("joints", "end"):
            if f.has(key):
                raise f.fail(key, "give either a template or joints/end, not both")
    jnames: set[str] = set()
    joints = tuple(_parse_joint(jf, scale, jnames) for jf in src.tables("joints"))
    if not joints:
        raise src.fail("joints", "a limb needs at least one joint", [])
    wheel_idx = [k for k, j in enumerate(joints) if j.role == "wheel"]
    end = _parse_end(src.table("end"), scale, kind)
    if wheel_idx:
        if end.kind not in ("wheel", "lockable_wheel"):
            raise src.fail("end.kind", f"a limb with a wheel joint must end in a wheel, got "
                           f"{end.kind!r}", end.kind)
        if wheel_idx != [len(joints) - 1]:
            raise src.fail(f"joints[{wheel_idx[0]}].role",
                           "a wheel joint must be the last joint of its limb, and only one",
                           "wheel")
        if joints[-1].type != "revolute":
            raise src.fail(f"joints[{len(joints) - 1}].type", "a wheel joint must be revolute",
                           joints[-1].type)
    elif end.kind in ("wheel", "lockable_wheel"):
        raise src.fail("end.kind", f"end kind {end.kind!r} needs a last joint with role 'wheel'",
                       end.kind)
    if src is not f:
        src.check_unknown(["joints", "end"])
    f.check_unknown(["name", "kind", "mount", "template", "joints", "end"])
    return Limb(name, kind, mount_xyz, mount_rpy, joints, end)  # type: ignore[arg-type]


def parse_description(data: dict[str, Any], source: str | Path = "<dict>") -> RobotDescription:
    """Validate a description table (as read from TOML) into a :class:`RobotDescription`.

    Raises:
        DescriptionError: naming the file and field of the first problem found.
    """
    f = Fields(data, source, "", DescriptionError)
    name = f.name("name")
    unit = f.str("angle_unit", "rad", choices=("rad", "deg"))
    scale = math.pi / 180.0 if unit == "deg" else 1.0
    f.str("dh_convention", "standard", choices=("standard",))  # validated; only one exists
    b = f.table("body")
    body = Body(mass=b.float("mass", min=0.0, strict_min=True, max=MAX_BODY_MASS, unit="kg"),
                com=_lengths(b, "com", [0.0, 0.0, 0.0]),
                size=tuple(b.vector("size", length=3, min=0.0, max=MAX_LENGTH,  # type: ignore[arg-type]
                                    unit="m")))
    b.check_unknown(["mass", "com", "size"])
    templates = f.table("templates", {}).data
    lnames: set[str] = set()
    limbs = tuple(_parse_limb(lf, scale, templates, lnames) for lf in f.tables("limbs"))
    legs = [lb.name for lb in limbs if lb.kind == "leg"]
    if not legs:
        raise f.fail("limbs", "a robot needs at least one leg", None)
    gait_order = read_gait_order(f, "gait_order", legs, legs) if f.has("gait_order") else None
    com_shift = f.float("com_shift", min=0.0, max=1.0) if f.has("com_shift") else None
    body_height = (f.float("body_height", min=0.0, strict_min=True, max=MAX_LENGTH, unit="m")
                   if f.has("body_height") else None)
    fig = f.table("figures", {})
    keys = [k.name for k in fields(FigureLegs)]
    figures = FigureLegs(**{key: _check_leg(fig, key, fig.str(key, legs[-1]), legs)
                            for key in keys})
    fig.check_unknown(keys)
    nf = f.table("notes", {})
    notes = {key: nf.text(key) for key in nf.data}
    f.check_unknown(["name", "angle_unit", "dh_convention", "body", "templates", "limbs",
                     "gait_order", "figures", "notes", "com_shift", "body_height"])
    return RobotDescription(name, body, limbs, gait_order, figures, str(source), dict(notes),
                            com_shift, body_height)



def read_gait_order(f: Fields, key: str, default: Sequence[str] | None,
                    legs: Sequence[str] | None = None) -> tuple[str, ...]:
    """A gait order: a non-empty list of distinct leg names (of ``legs`` when given).

    ``default`` None makes the field required.

    Raises:
        ConfigError (``f.error``): naming ``key`` (or ``key[k]`` for a name not in ``legs``).
    """
    order = tuple(f.str_list(key, default))
    if not order:
        raise f.fail(key, "the gait order is empty", [])
    if legs is not None:
        for k, leg in enumerate(order):
            _check_leg(f, f"{key}[{k}]", leg, legs)
    if len(set(order)) != len(order):
        raise f.fail(key, f"a leg appears twice in the gait order {list(order)}", list(order))
    return order


def _check_leg(f: Fields, key: str, name: str, legs: Sequence[str]) -> str:
    """``name`` if it is one of ``legs``, else the error for ``key`` listing them."""
    if name not in legs:
        raise f.fail(key, f"{name!r} is not a leg; legs: " + ", ".join(legs), name)
    return name


def shipped_robots() -> list[str]:
    """Names of the robot descriptions shipped with the package."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.toml") if "." not in p.stem)


def robot_path(name_or_path: str | Path) -> Path:
    """Resolve a shipped robot name (``silo4``) or a path to a description file."""
    return resolve_named_file(name_or_path, [ROBOTS_DIR], "robot", shipped_robots(),
                              DescriptionError, listing="shipped robots")


def load_description(name_or_path: str | Path) -> RobotDescription:
    """Load and validate a robot description from a shipped name or a TOML path."""
    path = robot_path(name_or_path)
    return parse_description(read_toml(path, DescriptionError), path)
