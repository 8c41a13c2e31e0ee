"""Kinematics engines: who evaluates eq. (10) and the tip-over rates at a measured state.

A formulation file picks one with ``engine = "pinocchio" | "generated"``:

* ``pinocchio`` (default, the reference): :meth:`PartitionedSystem.build` and
  :func:`hybrid_qp.stability.stability_rates` over the Pinocchio model.
* ``generated``: the same quantities from the robot's symbolic twin, compiled to C
  (:mod:`hybrid_qp.engine.generated`). Tests hold the two equal to 1e-12.

Both give :class:`KinematicsEngine`'s two calls; the runner builds (10) with the engine the
controller uses, so one formulation never mixes them. :func:`make_engine` caches one engine
per model and name (the compiled functions are built once per process and model).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from hybrid_qp.exceptions import FormulationError
from hybrid_qp.partition import PartitionedSystem, PhasePartition
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.stability import StabilityRates, stability_rates

__all__ = ["ENGINES", "KinematicsEngine", "PinocchioEngine", "make_engine"]

ENGINES = ("pinocchio", "generated")
"""The engine names a formulation's ``engine`` accepts."""


class KinematicsEngine(Protocol):
    """Evaluates (10) and the tip-over rates (shapes and frames as in the Pinocchio path)."""

    name: str

    def system(self, part: PhasePartition, qj: np.ndarray,
               R_world_B: np.ndarray) -> PartitionedSystem: ...

    def stability_rates(self, qj: np.ndarray, R_world_B: np.ndarray,
                        contact_legs: Sequence[int]) -> StabilityRates: ...


class PinocchioEngine:
    """The reference engine: Pinocchio kinematics and the numpy tip-over gradients."""

    name = "pinocchio"

    def __init__(self, model: KinematicsModel) -> None:
        self.model = model

    def system(self, part: PhasePartition, qj: np.ndarray,
               R_world_B: np.ndarray) -> PartitionedSystem:
        return PartitionedSystem.build(self.model, part, qj, R_world_B)

    def stability_rates(self, qj: np.ndarray, R_world_B: np.ndarray,
                        contact_legs: Sequence[int]) -> StabilityRates:
        return stability_rates(self.model, qj, R_world_B, contact_legs)


def make_engine(model: KinematicsModel, name: str = "pinocchio") -> KinematicsEngine:
    """The engine ``name`` (one of :data:`ENGINES`) of ``model``, one instance per model.

    Raises:
        FormulationError: an unknown name (field ``engine``).
    """
    cache: dict[str, KinematicsEngine] = model.__dict__.setdefault("_hybrid_qp_engines", {})
    if name not in cache:
        if name == "pinocchio":
            cache[name] = PinocchioEngine(model)
        elif name == "generated":
            from hybrid_qp.engine.generated import GeneratedEngine

            cache[name] = GeneratedEngine(model)
        else:
            raise FormulationError(f"unknown engine {name!r}; expected one of: "
                                   + ", ".join(ENGINES), "<call>", "engine", name)
    return cache[name]
