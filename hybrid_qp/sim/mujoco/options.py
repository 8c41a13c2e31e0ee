"""The MuJoCo plant's physical parameters: :class:`MujocoOptions` and the ``[plant]`` table.

Units SI: [m], [s], [kg], [rad], torques [N m] (forces [N] for prismatic joints), gains
[N m/rad] and [N m s/rad]. Every value is validated once, when built, through
:class:`hybrid_qp.config.Fields`, so a bad value raises a
:class:`~hybrid_qp.exceptions.ConfigError` naming the field and the value; a scenario's
``[plant]`` table (:func:`plant_from_table`) is read with the same getters, its errors
naming the scenario file and ``plant.<field>``. Nothing here imports ``mujoco``.

The defaults (stated once, here):

* servos (:mod:`~hybrid_qp.sim.mujoco.plant`): active joints ``kp = 10000`` N m/rad,
  ``kv = 100`` N m s/rad (a stiff geared position servo: about 3 mrad of sag under a
  standing knee's 27 N m), tracking the integrated commanded rates with velocity
  feed-forward; wheels a velocity servo ``wheel_kv = 20`` N m s/rad while rolling; a held
  joint (a wheel while walking, a passive joint not compliant in the mode)
  ``lock_kp = 5000``, ``lock_kv = 30``; a compliant passive joint a spring-damper towards
  ``q0`` with ``passive_stiffness = 200`` N m/rad, ``passive_damping = 5`` N m s/rad (a free
  wrist above a disc foot that touches along a line would let the disc fall over: the spring
  holds it, within a few degrees under the wrist's loads); every actuator force clipped at
  ``torque_limit = 300`` N m; a rotor inertia ``armature = 0.01`` kg m^2 on every joint (a
  geared motor's reflected inertia; it also keeps the stiff servos of the light wrist links
  stable at 1 ms);
* contact: ``friction = 1.0`` (sliding; ``condim = 3``, no torsional or rolling friction),
  ``solref = (0.004, 1.0)`` (time constant [s], damping ratio), ``solimp = (0.95, 0.99,
  0.001)``, elliptic friction cones with ``impratio = 10`` and ``noslip_iterations = 10``
  (MuJoCo's no-slip post-solve against the soft contacts' creep; on the flat walking test
  it changes the stance-foot motion by less than 0.1 mm);
* ``substep = 0.001`` s physics step (a control step of ``dt`` takes ``ceil(dt / substep)``
  equal substeps), ``settle_time = 1.0`` s of physics before ``t = 0``;
* a stance leg carries (``PlantState.support``) when its terrain normal force exceeds
  ``force_threshold = 1.0`` N or its disc's clearance is within ``carry_gap = 0.002`` m (the
  validity hover limit; the kinematic plant's ``carry_tol`` is 1 mm): a four-legged stance
  rocks on its diagonals by 1-2 mm through the servos' and contacts' compliance;
* terrain height field sampled every ``hfield_resolution = 0.01`` m (a 20 cm bump spans 20
  samples; its linear interpolation is within 0.25 mm of the shipped bumps) over ``extent``
  (set by the runner from the path); flat terrain is a plane;
* wheel discs are cylinders of the description's radius and half-width
  ``wheel_half_width = 0.002`` m (the kinematic plant's contact is the disc's mid-plane: a
  wider tread touches with its edge when the wheel is cambered, ``w sin(camber)`` lower);
  point feet spheres of ``foot_radius = 0.01`` m.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from hybrid_qp.config import Fields, bare_message
from hybrid_qp.exceptions import ConfigError

__all__ = ["MujocoOptions", "PLANT_KINDS", "PlantConfig", "plant_from_table"]

PLANT_KINDS: tuple[str, ...] = ("kinematic", "mujoco")

# name: (min, max, unit) of every float option; "strict" lower bound for the positive ones
_RANGES: dict[str, tuple[float, float, str]] = {
    "substep": (1e-4, 0.005, "s"),
    "kp": (0.0, 1e6, "N m/rad"),
    "kv": (0.0, 1e5, "N m s/rad"),
    "wheel_kv": (0.0, 1e5, "N m s/rad"),
    "lock_kp": (0.0, 1e6, "N m/rad"),
    "lock_kv": (0.0, 1e5, "N m s/rad"),
    "passive_stiffness": (0.0, 1e5, "N m/rad"),
    "passive_damping": (0.0, 1e4, "N m s/rad"),
    "torque_limit": (0.0, 1e5, "N m"),
    "armature": (0.0, 10.0, "kg m^2"),
    "friction": (0.0, 10.0, ""),
    "settle_time": (0.0, 60.0, "s"),
    "force_threshold": (0.0, 1e4, "N"),
    "carry_gap": (0.0, 0.1, "m"),
    "hfield_resolution": (0.002, 0.5, "m"),
    "wheel_half_width": (0.001, 0.5, "m"),
    "foot_radius": (0.001, 0.5, "m"),
}
_STRICT = {"substep", "kp", "wheel_kv", "lock_kp", "torque_limit", "friction",
           "hfield_resolution", "wheel_half_width", "foot_radius"}


@dataclass(frozen=True)
class MujocoOptions:
    """Parameters of :class:`~hybrid_qp.sim.mujoco.plant.MujocoPlant` (defaults and units:
    module docstring).

    Attributes:
        extent: ``(x_min, x_max, y_min, y_max)`` [m] of the height field (the runner sets
            it around the path).
        solref: ``(time constant [s], damping ratio)`` of every contact (time constant
            ``>= 2 substep``, MuJoCo's stability rule).
        solimp: ``(d0, dwidth, width [m])`` impedance of every contact.

    Raises:
        ConfigError: When a field is malformed (``source="MujocoOptions"``).
    """

    substep: float = 0.001
    kp: float = 10000.0
    kv: float = 100.0
    wheel_kv: float = 20.0
    lock_kp: float = 5000.0
    lock_kv: float = 30.0
    passive_stiffness: float = 200.0
    passive_damping: float = 5.0
    torque_limit: float = 300.0
    armature: float = 0.01
    friction: float = 1.0
    solref: tuple[float, float] = (0.004, 1.0)
    solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    settle_time: float = 1.0
    force_threshold: float = 1.0
    noslip_iterations: int = 10
    carry_gap: float = 0.002
    hfield_resolution: float = 0.01
    wheel_half_width: float = 0.002
    foot_radius: float = 0.01
    extent: tuple[float, float, float, float] = (-5.0, 5.0, -5.0, 5.0)

    def __post_init__(self) -> None:
        fl = Fields({f.name: getattr(self, f.name) for f in fields(self)},
                    source="MujocoOptions")
        _check(fl)

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _check(fl: Fields) -> dict[str, Any]:
    """Validate (and return) every option present in ``fl``."""
    out: dict[str, Any] = {}
    for name, (lo, hi, unit) in _RANGES.items():
        if fl.has(name):
            out[name] = fl.float(name, min=lo, max=hi, strict_min=name in _STRICT, unit=unit)
    if fl.has("noslip_iterations"):
        out["noslip_iterations"] = fl.int("noslip_iterations", min=0, max=1000)
    if fl.has("solref"):
        tc, ratio = fl.vector("solref", length=2, min=0.0)
        if tc <= 0.0 or ratio <= 0.0:
            raise fl.fail("solref", f"time constant and damping ratio must be > 0, got "
                          f"{[tc, ratio]}", fl.data["solref"])
        sub = out.get("substep", fl.data.get("substep", 0.001))
        if tc < 2.0 * sub:
            raise fl.fail("solref", f"time constant {tc!r} s must be >= 2 substep = "
                          f"{2.0 * sub!r} s (MuJoCo's contact stability rule)", tc)
        out["solref"] = (tc, ratio)
    if fl.has("solimp"):
        d0, dw, w = fl.vector("solimp", length=3, min=0.0)
        if not (0.0 < d0 <= dw < 1.0) or w <= 0.0:
            raise fl.fail("solimp", f"needs 0 < d0 <= dwidth < 1 and width > 0, got "
                          f"{[d0, dw, w]}", fl.data["solimp"])
        out["solimp"] = (d0, dw, w)
    if fl.has("extent"):
        x0, x1, y0, y1 = fl.vector("extent", length=4, min=-1e4, max=1e4, unit="m")
        if x1 <= x0 or y1 <= y0:
            raise fl.fail("extent", f"needs x_min < x_max and y_min < y_max, got "
                          f"{[x0, x1, y0, y1]}", fl.data["extent"])
        out["extent"] = (x0, x1, y0, y1)
    return out


@dataclass(frozen=True)
class PlantConfig:
    """A scenario's ``[plant]`` table: which plant, and the MuJoCo options it overrides.

    Attributes:
        kind: ``"kinematic"`` (the default: :class:`hybrid_qp.sim.plant.Plant`) or
            ``"mujoco"`` (:class:`hybrid_qp.sim.mujoco.MujocoPlant`).
        mujoco: The MuJoCo options (defaults overridden by the table), None for kinematic.
    """

    kind: str = "kinematic"
    mujoco: MujocoOptions | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind,
                **({} if self.mujoco is None else {"mujoco": self.mujoco.as_dict()})}


def plant_from_table(fl: Fields) -> PlantConfig:
    """Read a ``[plant]`` table: ``kind`` and, for ``kind = "mujoco"``, any option of
    :class:`MujocoOptions` but ``extent`` (ranges in ``_RANGES``; unknown keys rejected).

    Raises:
        ScenarioError (``fl.error``): naming ``plant.<field>`` and the value.
    """
    kind = fl.str("kind", "kinematic", choices=PLANT_KINDS)
    keys = [*_RANGES, "solref", "solimp", "noslip_iterations"]
    if kind == "kinematic":
        for key in fl.data:
            if key in keys:
                raise fl.fail(key, "a MuJoCo option; only with kind = \"mujoco\"",
                              fl.data[key])
        fl.check_unknown(["kind"])
        return PlantConfig()
    values = _check(fl)
    fl.check_unknown(["kind", *keys])
    try:
        return PlantConfig("mujoco", MujocoOptions(**values))
    except ConfigError as exc:  # re-reported against the scenario's [plant] table
        raise fl.fail(exc.field or "kind", bare_message(exc), exc.value) from None
