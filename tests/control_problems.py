"""Shared builders of control problems on SILO4 for the controller tests."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pinocchio as pin

from hybrid_qp.control.base import ControlProblem
from hybrid_qp.control.formulation import FormulationConfig, load_formulation
from hybrid_qp.control.solvers import backend_spec
from hybrid_qp.partition import PartitionedSystem, Partitions, load_partitions, partitions_path
from hybrid_qp.robot.model import KinematicsModel

PHASES = [("rolling", "rolling"), ("walking", "leg1"), ("walking", "leg4"),
          ("walking", "leg2"), ("walking", "leg3"), ("walking", "none")]


def silo4_partitions(model: KinematicsModel) -> Partitions:
    return load_partitions(partitions_path("silo4"), model)


def random_problem(model: KinematicsModel, parts: Partitions, rng: np.random.Generator,
                   mode: str, phase: str, spread: float = 0.35, rate: float = 0.05,
                   dt: float = 0.01) -> ControlProblem:
    """A control problem at a random configuration around q0 (within the limits)."""
    q = model.q0 + rng.uniform(-spread, spread, model.n_joints) * (model.upper - model.lower
                                                                    ).clip(max=1.0) * 0.5
    q = np.clip(q, model.lower, model.upper)
    q = np.where(np.isfinite(q), q, 0.0)
    R = pin.rpy.rpyToMatrix(*rng.uniform(-0.25, 0.25, 3))
    part = parts.get(mode, phase)
    sys = PartitionedSystem.build(model, part, q, R)
    n_y = part.n_d + part.n_k
    legs = [k for k, li in enumerate(model.legs) if li.limb.name != part.swing]
    return ControlProblem(system=sys, Y_rate=rng.normal(size=n_y) * rate,
                          E=rng.normal(size=n_y) * 0.2 * rate, qj=q, R_world_B=R,
                          contact_legs=legs, dt=dt)


def qp_config(solver: str, *, inequalities: bool, slack: bool,
              base: str = "qp_equality_only") -> FormulationConfig:
    """A QP formulation with the given backend and rows switched on or off."""
    cfg = load_formulation(base)
    qp = dataclasses.replace(cfg.qp, desired_slack=slack, position_limits=inequalities,
                             velocity_limits=inequalities, passive_limits=inequalities,
                             tip_over=inequalities)
    return dataclasses.replace(cfg, qp=qp, solver=solver, solver_options=tight_options(solver))


def tight_options(solver: str) -> dict:
    """Options that let ``solver`` reach 1e-9-level accuracy (its spec's, a fresh copy)."""
    return copy.deepcopy(dict(backend_spec(solver).accuracy.tight_options))
