"""Checks of the arguments of the plant's public methods.

Each check returns the argument in the form the plant uses (a tuple of bools, a float
array, a pose copy) or raises a :class:`~hybrid_qp.exceptions.ConfigError` whose ``source``
is the method (e.g. ``"Plant.step"``), whose ``field`` is the argument (``"qj[3]"`` for one
entry) and whose message names the value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from hybrid_qp.exceptions import ConfigError
from hybrid_qp.sim.plant.state import MODES, PlantState

__all__ = ["check_dt", "check_joint_vector", "check_mode", "check_pose", "check_stance",
           "check_state"]


def check_state(state: Any, source: str) -> PlantState:
    """``state`` if it is a :class:`PlantState`."""
    if not isinstance(state, PlantState):
        raise ConfigError(f"expected a PlantState, got {type(state).__name__}", source,
                          "state", state)
    return state


def check_mode(mode: Any, source: str) -> str:
    """``mode`` if it is one of :data:`MODES`."""
    if mode not in MODES:
        raise ConfigError("expected one of " + ", ".join(MODES) + f", got {mode!r}", source,
                          "mode", mode)
    return str(mode)


def check_stance(legs: Any, leg_names: Sequence[str], source: str) -> tuple[bool, ...]:
    """One boolean per leg (``leg_names`` order)."""
    n = len(leg_names)
    if isinstance(legs, (str, bytes)) or not hasattr(legs, "__len__") or len(legs) != n:
        raise ConfigError(f"expected {n} booleans (one per leg: " + ", ".join(leg_names)
                          + f"), got {legs!r}", source, "stance", legs)
    if not all(isinstance(v, (bool, np.bool_)) for v in legs):
        raise ConfigError(f"expected booleans, got {legs!r}", source, "stance", legs)
    return tuple(bool(v) for v in legs)


def check_joint_vector(v: Any, name: str, joint_names: Sequence[str],
                       source: str) -> np.ndarray:
    """A finite (n_joints,) float array (``joint_names`` order), as a new array."""
    n = len(joint_names)
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"expected {n} numbers, got {v!r}", source, name, v) from None
    if a.shape != (n,):
        raise ConfigError(f"expected shape ({n},), got {a.shape}", source, name, v)
    if not np.isfinite(a).all():
        k = int(np.flatnonzero(~np.isfinite(a))[0])
        raise ConfigError(f"non-finite value for joint {joint_names[k]}", source,
                          f"{name}[{k}]", float(a[k]))
    return a


def check_pose(T: Any, source: str) -> pin.SE3:
    """A copy of ``T`` if it is a finite ``pinocchio.SE3`` (field ``T_world_B``)."""
    if not isinstance(T, pin.SE3):
        raise ConfigError(f"expected a pinocchio.SE3, got {T!r}", source, "T_world_B", T)
    if not (np.isfinite(T.rotation).all() and np.isfinite(T.translation).all()):
        raise ConfigError("non-finite pose", source, "T_world_B", T)
    return pin.SE3(T)


def check_dt(dt: Any, source: str) -> float:
    """``dt`` if it is a finite time step > 0 [s]."""
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) \
            or dt <= 0.0:
        raise ConfigError(f"expected a finite time step > 0 [s], got {dt!r}", source, "dt",
                          dt)
    return dt
