"""The swing trajectory (hybrid_qp.sim.swing): ends, velocity (finite differences), peak
speed, vertical final descent, and that it never dips below the terrain it was planned on."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_qp.sim.swing import PEAK, SwingTrajectory, highest_under, plan_swing, smooth_step
from hybrid_qp.sim.terrain import Bump, BumpTerrain, FlatTerrain

KW = dict(clearance=0.04, lift=0.03, extent=0.0, peak_speed=0.25, min_duration=0.4,
          descent_speed=0.05, max_descent=0.08)


def _plan(p0, p1, terrain, **kw):
    return plan_swing(np.array(p0, float), np.array(p1, float), terrain, **{**KW, **kw})


def test_ends_velocity_and_peak_speed():
    terrain = BumpTerrain([Bump(0.1, 0.0, 0.12, 0.3)])
    tr = _plan([0.0, 0.0, 0.0], [0.15, 0.02, float(terrain.height(0.15, 0.02))], terrain)
    np.testing.assert_allclose(tr.at(0.0)[0], tr.p0, atol=1e-15)
    np.testing.assert_allclose(tr.at(tr.duration - 1e-12)[0], tr.p1, atol=1e-9)
    h = 1e-6
    for tau in np.linspace(0.01, tr.duration - 0.01, 37):
        p, v = tr.at(tau)
        fd = (tr.at(tau + h)[0] - tr.at(tau - h)[0]) / (2 * h)
        np.testing.assert_allclose(v, fd, atol=1e-6)
    speeds = [np.linalg.norm(tr.at(tau)[1]) for tau in np.linspace(0, tr.duration, 2001)]
    assert max(speeds) == pytest.approx(0.25, rel=1e-3)
    # each segment's duration is PEAK * length / peak_speed
    T_up, T_ac, T_dn = tr.durations
    assert T_up == pytest.approx(PEAK * (tr.z_top - tr.p0[2]) / 0.25)
    assert T_ac == pytest.approx(PEAK * np.linalg.norm((tr.p1 - tr.p0)[:2]) / 0.25)
    assert T_dn == pytest.approx(PEAK * (tr.z_top - tr.p1[2]) / 0.25)


def test_apex_clears_the_highest_point_under_the_step_and_descent_is_vertical():
    terrain = BumpTerrain([Bump(0.08, 0.0, 0.15, 0.2)])  # a bump between the two ends
    tr = _plan([0.0, 0.0, 0.0], [0.16, 0.0, 0.0], terrain)
    assert tr.z_top == pytest.approx(highest_under(terrain, tr.p0, tr.p1, 0.0) + 0.04)
    assert tr.z_top > 0.15 + 0.04 - 1e-3
    T_up, T_ac, T_dn = tr.durations
    for tau in np.linspace(T_up + T_ac, tr.duration, 11):
        p, v = tr.at(tau)
        np.testing.assert_allclose(p[:2], tr.p1[:2], atol=1e-15)
        assert abs(v[0]) == 0.0 and abs(v[1]) == 0.0
    # a short step is stretched to min_duration
    flat = _plan([0.0, 0.0, 0.0], [0.01, 0.0, 0.0], FlatTerrain(), min_duration=2.0)
    assert flat.duration == pytest.approx(2.0)


def test_past_the_plan_the_foot_keeps_descending_then_stops():
    tr = _plan([0.0, 0.0, 0.0], [0.1, 0.0, 0.0], FlatTerrain())
    p, v = tr.at(tr.duration + 0.4)
    assert p[2] == pytest.approx(-0.02) and v[2] == pytest.approx(-0.05)
    p, v = tr.at(tr.descent_exhausted_at + 1.0)
    assert p[2] == pytest.approx(-0.08) and np.all(v == 0.0)


@settings(max_examples=60, deadline=None)
@given(bumps=st.lists(st.tuples(st.floats(-0.3, 0.5), st.floats(-0.3, 0.3),
                                st.floats(0.0, 0.25), st.floats(0.1, 0.5)),
                      min_size=0, max_size=4),
       step=st.tuples(st.floats(0.0, 0.3), st.floats(-0.1, 0.1)),
       extent=st.floats(0.0, 0.1))
def test_the_planned_foot_never_dips_below_the_terrain(bumps, step, extent):
    terrain = BumpTerrain([Bump(x, y, h, r) for x, y, h, r in bumps]) if bumps \
        else FlatTerrain()
    p0 = np.array([0.0, 0.0, float(terrain.height(0.0, 0.0))])
    x1, y1 = step
    p1 = np.array([x1, y1, float(terrain.height(x1, y1))])
    tr = plan_swing(p0, p1, terrain, **{**KW, "extent": extent})
    for tau in np.linspace(0.0, tr.duration, 400):
        p, _ = tr.at(tau)
        assert p[2] >= float(terrain.height(p[0], p[1])) - 1e-9


def _numpy_at(tr: SwingTrajectory, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """The swing's position and velocity with elementwise numpy (the arithmetic of
    ``SwingTrajectory.at`` in arrays)."""
    T_up, T_ac, T_dn = tr.durations
    p0, p1 = tr.p0, tr.p1
    p, v = np.empty(3), np.zeros(3)
    if tau < T_up:
        S, dS = smooth_step(tau / T_up)
        p[:2], p[2], v[2] = p0[:2], p0[2] + S * (tr.z_top - p0[2]), dS * (tr.z_top - p0[2]) / T_up
    elif tau < T_up + T_ac:
        S, dS = smooth_step((tau - T_up) / T_ac)
        p[:2], p[2] = p0[:2] + S * (p1[:2] - p0[:2]), tr.z_top
        v[:2] = dS * (p1[:2] - p0[:2]) / T_ac
    elif tau < T_up + T_ac + T_dn:
        S, dS = smooth_step((tau - T_up - T_ac) / T_dn)
        p[:2], p[2] = p1[:2], tr.z_top + S * (p1[2] - tr.z_top)
        v[2] = dS * (p1[2] - tr.z_top) / T_dn
    else:
        extra = (tau - tr.duration) * tr.descent_speed
        p[:2] = p1[:2]
        if extra < tr.max_descent:
            p[2], v[2] = p1[2] - extra, -tr.descent_speed
        else:
            p[2] = p1[2] - tr.max_descent
    return p, v


def test_swing_at_in_floats_is_the_numpy_arithmetic():
    rng = np.random.default_rng(11)
    for _ in range(2000):
        tr = SwingTrajectory(rng.normal(size=3), rng.normal(size=3), float(rng.uniform(0.1, 0.5)),
                             tuple(float(d) for d in rng.uniform(0.05, 0.5, 3)),
                             float(rng.uniform(0.0, 0.1)), float(rng.uniform(0.0, 0.1)))
        tau = float(rng.uniform(-0.1, 2.0))
        for a, b in zip(tr.at(tau), _numpy_at(tr, tau)):
            assert np.array_equal(a, b)
