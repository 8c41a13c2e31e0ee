"""Shared fixtures: the shipped robots' kinematics models (built once per session)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import settings

from hybrid_qp.robot import KinematicsModel, load_description

RandomQ = Callable[..., np.ndarray]

# With CI set, every property test runs derandomized (a fixed example sequence per test, as
# the loader fuzz tests already do): a clean-clone CI run is reproducible, and an example that
# a local, randomized run finds is then fixed or made a precondition, not met by chance on CI.
if os.environ.get("CI"):
    settings.register_profile("ci", derandomize=True)
    settings.load_profile("ci")


def pytest_configure(config: pytest.Config) -> None:
    """Generated-engine libraries go to a scratch cache, never the user's ~/.cache; and the
    generated functions run in CasADi's SX VM (HYBRID_QP_NO_COMPILE=1): the same values,
    without one gcc build per function, mode/phase and support (seconds each) in every test
    session. The tests that check the compiled libraries (VM == compiled, the cache, a
    failing compiler) unset it themselves."""
    if "HYBRID_QP_CACHE" not in os.environ:
        os.environ["HYBRID_QP_CACHE"] = tempfile.mkdtemp(prefix="hybrid_qp_test_cache_")
    os.environ.setdefault("HYBRID_QP_NO_COMPILE", "1")


def _random_configuration(model: KinematicsModel, rng: np.random.Generator,
                          n: int | None = None, wheel_range: float = np.pi) -> np.ndarray:
    """Uniform joint vectors within the limits; unbounded (wheel) joints in ``+-wheel_range``.

    Returns ``(n_joints,)`` when ``n`` is None, else ``(n, n_joints)`` [rad or m].
    """
    lo = np.where(np.isfinite(model.lower), model.lower, -wheel_range)
    hi = np.where(np.isfinite(model.upper), model.upper, wheel_range)
    size = None if n is None else (n, model.n_joints)
    return rng.uniform(lo, hi, size=size)


@pytest.fixture(scope="session")
def random_q() -> RandomQ:
    """``random_q(model, rng, n=None)``: random joint vector(s) within the joint limits."""
    return _random_configuration


@pytest.fixture(scope="session")
def silo4_model() -> KinematicsModel:
    """KinematicsModel of the shipped SILO4 description."""
    return KinematicsModel(load_description("silo4"))


@pytest.fixture(scope="session")
def rover_model() -> KinematicsModel:
    """KinematicsModel of the shipped six-wheel rover with its arm."""
    return KinematicsModel(load_description("rover"))


@pytest.fixture(scope="session")
def mm_model() -> KinematicsModel:
    """KinematicsModel of the shipped mobile manipulator (four wheel legs, a 6-DOF arm)."""
    return KinematicsModel(load_description("mobile_manipulator"))


@pytest.fixture(scope="session")
def hexapod_model() -> KinematicsModel:
    """KinematicsModel of the shipped six-legged walker (point feet)."""
    return KinematicsModel(load_description("hexapod"))
