"""The monitoring's list arithmetic (:func:`tip_margins`, :func:`support_margins`, the
support order) against a numpy transcription of eqs. (14)-(16) and the force angle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hybrid_qp.sim.runner import _norm3
from hybrid_qp.stability import (
    StabilityError,
    checked_support_order,
    checked_up_in_body,
    force_angle,
    support_margins,
    tip_margins,
    tip_over,
    up_in_body,
)

MASS = 30.0


def reference(P: np.ndarray, c: np.ndarray, up: np.ndarray, mass: float, g: float = 9.81
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(order, lambdas, betas)`` straight from the module docstring, vectorised."""
    u = up / np.linalg.norm(up)
    e1 = np.cross(u, [0.0, 0.0, 1.0] if abs(u[2]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    d = P - P.mean(axis=0)
    order = np.lexsort((np.arange(len(P)), np.arctan2(d @ e2, d @ e1)))
    order = np.roll(order, -int(np.argmin(order)))
    Q = P[order]
    Qn = np.roll(Q, -1, axis=0)
    v = (Q - c) / np.linalg.norm(Q - c, axis=1)[:, None]
    w = np.cross(v, np.roll(v, -1, axis=0))
    lam = (w / np.linalg.norm(w, axis=1)[:, None]) @ u
    a = (Qn - Q) / np.linalg.norm(Qn - Q, axis=1)[:, None]
    proj = np.eye(3)[None] - a[:, :, None] * a[:, None, :]
    f = -mass * g * u
    ell = np.einsum("ijk,ik->ij", proj, Qn - c)
    ell /= np.linalg.norm(ell, axis=1)[:, None]
    f_i = proj @ f
    theta = np.arctan2(np.einsum("ij,ij->i", np.cross(ell, f_i), a),
                       np.einsum("ij,ij->i", f_i, ell))
    return order, lam, theta * np.linalg.norm(f)


def random_support(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """3-6 contacts in convex position (shuffled), a CoM above them, a tilted up."""
    m = int(rng.integers(3, 7))
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, m))
    r = rng.uniform(0.2, 0.5, m)
    P = np.column_stack([r * np.cos(ang), r * np.sin(ang), rng.uniform(-0.45, -0.3, m)])
    P = P[rng.permutation(m)]
    c = np.array([*rng.uniform(-0.1, 0.1, 2), rng.uniform(-0.05, 0.05)])
    up = np.array([*rng.normal(0.0, 0.3, 2), 1.0]) * rng.uniform(0.5, 2.0)
    return P, c, up


def test_monitoring_matches_the_numpy_reference() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        P, c, up = random_support(rng)
        order, lam, betas = reference(P, c, up, MASS)
        tip = tip_over(P, c, up)
        fa = force_angle(P, c, up, MASS)
        u = up / np.linalg.norm(up)
        np.testing.assert_array_equal(checked_support_order(P, u), order)
        np.testing.assert_array_equal(tip.order, order)
        np.testing.assert_array_equal(fa.order, order)
        np.testing.assert_allclose(tip.lambdas, lam, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fa.betas, betas, rtol=1e-12, atol=1e-12)
        assert tip.Lambda_to == pytest.approx(1.0 - np.prod(lam), abs=1e-12)
        # the fast paths share tip_over's and force_angle's arithmetic: equal to the bit
        assert tip_margins(P, c, up) == (tip.margin, tip.Lambda_to)
        assert support_margins(P, c, up, MASS) == (tip.margin, tip.Lambda_to, fa.margin)


def test_checked_up_in_body_is_up_in_body() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_array_equal(checked_up_in_body(R), up_in_body(R))


def test_norm3_is_numpy_norm() -> None:
    rng = np.random.default_rng(5)
    for v in rng.normal(size=(2000, 3)) * rng.uniform(1e-9, 1e3, (2000, 1)):
        assert _norm3(v.tolist()) == float(np.linalg.norm(v))


_P = np.array([[0.3, 0.3, -0.4], [-0.3, 0.3, -0.4], [-0.3, -0.3, -0.4], [0.3, -0.3, -0.4]])
_UP = np.array([0.0, 0.0, 1.0])


@pytest.mark.parametrize(("args", "argument"), [
    ((np.where(np.eye(4, 3, dtype=bool), np.nan, _P), np.zeros(3), _UP), "contacts_B"),
    ((_P, np.array([0.0, np.inf, 0.0]), _UP), "com_B"),
    ((_P, np.zeros(3), np.zeros(3)), "up_B"),
    ((_P, np.zeros(3), np.array([np.nan, 0.0, 1.0])), "up_B"),
    ((_P, _P[1].copy(), _UP), "contacts_B[1]"),
    ((_P, np.array([0.3, 0.0, -0.4]), _UP), "com_B"),  # on the line of an edge
])
def test_fast_paths_raise_the_checked_errors(args: tuple[np.ndarray, ...], argument: str
                                             ) -> None:
    for call in (lambda: tip_margins(*args), lambda: support_margins(*args, MASS)):
        with pytest.raises(StabilityError) as info:
            call()
        assert info.value.argument == argument


@pytest.mark.parametrize(("mass", "g", "argument"), [(0.0, 9.81, "mass"),
                                                     (math.nan, 9.81, "mass"),
                                                     (MASS, -1.0, "g"), (MASS, 0.0, "g")])
def test_support_margins_checks_mass_and_gravity(mass: float, g: float, argument: str) -> None:
    with pytest.raises(StabilityError) as info:
        support_margins(_P, np.zeros(3), _UP, mass, g)
    assert info.value.argument == argument
