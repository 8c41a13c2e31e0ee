"""The reference (hybrid_qp/sim/reference.py): its scalar path against the array methods,
and the kept poses of the last state."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from hybrid_qp.control.formulation import load_formulation
from hybrid_qp.sim.gait import GaitPhase
from hybrid_qp.sim.path import CirclePath, PathFrame
from hybrid_qp.sim.reference import build_reference, leg_end_poses
from hybrid_qp.sim.runner import Simulation
from hybrid_qp.sim.scenario import load_scenario


class ArrayCircle:
    """A circle answering ``frame`` / ``side_point_xy`` / ``track`` through its array
    methods (the values the reference had before its closed forms)."""

    def __init__(self, circle: CirclePath) -> None:
        self.c = circle
        self.speed = circle.speed

    def frame(self, t: float) -> PathFrame:
        ta = np.asarray(t)
        c = self.c
        (x, y), (tx, ty), (lx, ly), (vx, vy) = (c.point(ta), c.tangent(ta), c.left(ta),
                                                c.velocity(ta))
        return PathFrame(float(x), float(y), float(c.heading(ta)), float(tx), float(ty),
                         float(lx), float(ly), float(vx), float(vy),
                         float(c.heading_rate(ta)))

    def side_point_xy(self, t: float, lat: float, lon: float = 0.0) -> tuple[float, float]:
        ta = np.asarray(t)
        x, y = self.c.closest_point(self.c.offset_point(ta, lat, lon), lat)
        return float(x), float(y)

    def track(self, point: np.ndarray, lat: float, t_near: float) -> tuple[float, float]:
        return self.c.track(point, lat, t_near)


@pytest.fixture(scope="module")
def sim() -> Simulation:
    return Simulation(load_scenario("short_bump"), load_formulation("paper_pinv"))


def _state(sim: Simulation, seed: int) -> tuple[pin.SE3, np.ndarray]:
    rng = np.random.default_rng(seed)
    x, y, yaw = sim.scenario.path.body_pose(3.0)
    R = pin.rpy.rpyToMatrix(*rng.normal(0.0, 0.03, 2), float(yaw))
    T = pin.SE3(R, np.array([x, y, 0.45]) + rng.normal(0.0, 0.01, 3))
    return T, sim.model.q0 + rng.normal(0.0, 0.02, sim.model.q0.size)


@pytest.mark.parametrize("mode", ["rolling", "walking"])
def test_reference_equals_the_array_methods(sim: Simulation, mode: str) -> None:
    m = sim.model
    phase = "rolling" if mode == "rolling" else "leg1"
    part = sim.partitions.get(mode, phase)
    arrays = dataclasses.replace(sim.ctx, path=ArrayCircle(sim.scenario.path))
    for seed in range(5):
        T, qj = _state(sim, seed)
        system = sim.engine.system(part, qj, T.rotation)
        rpy = pin.rpy.matrixToRpy(T.rotation)
        gait = None
        if mode == "walking":
            p = leg_end_poses(m, qj, T)[0].translation
            gait = GaitPhase("leg1", "leg1", p + [0.01, 0.0, 0.02], np.array([0.02, 0.0, 0.05]),
                             np.array([0.1, -2.4]), np.array([0.01, 0.0]), False, 0, 0)
        got = build_reference(m, system, sim.ctx, 3.0, T, rpy, qj, mode, gait)
        want = build_reference(m, system, arrays, 3.0, T, rpy, qj, mode, gait)
        for a, b in zip(got[:2], want[:2]):
            assert np.array_equal(a, b)
        assert all(np.array_equal(got[2][k], want[2][k]) for k in want[2])
        assert np.count_nonzero(got[1]) > 0


def test_kept_poses_follow_the_state(sim: Simulation) -> None:
    m = sim.model
    for seed in range(3):
        T, qj = _state(sim, seed)
        for _ in range(2):  # a second call at the same state gives the same poses
            poses = leg_end_poses(m, qj, T)
            for li, P in zip(m.legs, poses):
                assert np.array_equal(P.homogeneous,
                                      m.frame_pose(li.end_frame, qj, T).homogeneous)
