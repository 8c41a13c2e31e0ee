"""Gait planning: crawl order, swings that end on contact, footholds on the tracks, CoM
shift, mode switching (the swing curve itself: tests/test_swing.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hybrid_qp.sim.gait import (
    COM_DEPTH_FRACTION,
    CrawlGait,
    ModeSwitcher,
    default_com_shift,
    smooth_step,
    support_plane_attitude,
    wave_order,
)
from hybrid_qp.sim.gait import _plane_slopes as plane_slopes
from hybrid_qp.sim.path import CirclePath
from hybrid_qp.sim.scenario import parse_scenario
from hybrid_qp.sim.terrain import Bump, BumpTerrain, FlatTerrain

DEFAULTS = parse_scenario({"duration": 1.0})  # the scenario file's documented defaults
NOMINAL = {"leg1": np.array([0.25, 0.445, -0.3245]), "leg2": np.array([0.25, -0.445, -0.3245]),
           "leg3": np.array([-0.25, 0.445, -0.3245]), "leg4": np.array([-0.25, -0.445, -0.3245])}


def test_smooth_step_end_conditions():
    assert smooth_step(0.0) == (0.0, 0.0) and smooth_step(1.0) == (1.0, 0.0)
    S, dS = smooth_step(0.5)
    assert S == pytest.approx(0.5) and dS == pytest.approx(1.875)
    h = 1e-6
    for s in (0.2, 0.7):
        assert smooth_step(s)[1] == pytest.approx(
            (smooth_step(s + h)[0] - smooth_step(s - h)[0]) / (2 * h), rel=1e-6)


def _gait(terrain=None, **kw):
    return CrawlGait(CirclePath(), terrain or FlatTerrain(), NOMINAL, replace(DEFAULTS.gait, **kw))


def _feet(gait, t):
    return {leg: np.append(gait.path.offset_point(t, NOMINAL[leg][1], NOMINAL[leg][0]), 0.0)
            for leg in NOMINAL}


def _walk(g, t0, t1, terrain, dt=0.01, feet_at=None):
    """Drive the gait from t0 to t1 with feet that follow it exactly: a swing foot is where
    the gait puts it and touches when it reaches the terrain; returns the phases."""
    feet = feet_at if feet_at is not None else _feet(g, t0)
    out = []
    touching = frozenset(feet)
    for k in range(int(round((t1 - t0) / dt))):
        t = t0 + k * dt
        ph = g.at(t, feet, touching=touching)
        out.append((t, ph))
        touching = frozenset(feet)
        if ph.swing is not None:
            feet = dict(feet)
            feet[ph.swing] = ph.foot_p.copy()
            if ph.foot_p[2] > terrain.height(ph.foot_p[0], ph.foot_p[1]) + 1e-9:
                touching = touching - {ph.swing}
    return out


def test_crawl_order_cycle_and_phases():
    g = _gait()
    g.start(-0.875, _feet(g, 0.0))  # the settling slot lies before t = 0
    phases = _walk(g, 0.0, 20.0, FlatTerrain())
    swings, ends = [], []
    for t, ph in phases:
        if ph.swing and (not swings or swings[-1][1] != ph.swing):
            swings.append((t, ph.swing))
        if ph.cycle_end:
            ends.append(t)
            assert ph.phase == "none"  # a cycle ends with all feet down
    order = [s for _, s in swings]
    assert order[:8] == ["leg1", "leg4", "leg2", "leg3"] * 2
    # every slot: a shift of shift_fraction * cycle / 4, then a swing that lasts as long as
    # its foot needs at foot_speed (longer than the clock's slot), ending on contact
    starts = [t for t, _ in swings]
    td = [t for t, _, _ in g.touchdowns]
    assert len(td) >= len(starts) - 1
    for t_lift, t_down, t_next in zip(starts, td, starts[1:]):
        assert t_down > t_lift + 0.5 * 0.875 - 0.011          # no shorter than the slot's swing
        assert t_next == pytest.approx(t_down + 0.5 * 0.875, abs=0.011)  # then the next shift
    assert len(ends) >= 1


def test_swing_lasts_what_the_foot_speed_needs_and_ends_on_contact():
    terrain = FlatTerrain()
    g = _gait(terrain, foot_speed=0.2)
    g.start(-0.875, _feet(g, 0.0))
    phases = _walk(g, 0.0, 6.0, terrain)
    sw = [(t, ph) for t, ph in phases if ph.swing == "leg1"]
    t_lift, t_end = sw[0][0], sw[-1][0]
    speeds = [np.linalg.norm(ph.foot_v) for _, ph in sw]
    assert max(speeds) <= 0.2 + 1e-9 and max(speeds) > 0.19
    p0, p1 = g.liftoff["leg1"], g.targets["leg1"]
    up = 0.04  # flat: the apex is the clearance above the map
    length = 2 * up + np.linalg.norm((p1 - p0)[:2])
    assert t_end - t_lift == pytest.approx(1.875 * length / 0.2, abs=0.011)
    # the foot came down vertically onto its foothold and the swing ended there
    last = sw[-8:]
    for _, ph in last:
        np.testing.assert_allclose(ph.foot_p[:2], p1[:2], atol=1e-12)
    assert g.touchdowns[0][1] == "leg1" and abs(g.touchdowns[0][2]) < 0.011


def test_a_foot_that_touches_early_lands_there_and_a_late_one_keeps_descending():
    g = _gait()
    feet = _feet(g, 0.0)
    g.start(-0.875, feet)
    t = 0.5 * 0.875 + 0.01
    ph = g.at(t, feet)
    assert ph.swing == "leg1"
    traj_T = g._swing.duration
    # touching during the lift is leaving the ground, not a touch-down
    ph = g.at(t + 0.02, feet, touching=frozenset(feet))
    assert ph.swing == "leg1"
    # early touch-down half way down: the swing ends, the foothold is where the foot is
    t_touch = t + 0.9 * traj_T
    early = dict(feet)
    early["leg1"] = g.at(t_touch, feet).foot_p.copy()
    ph = g.at(t_touch + 0.01, early, touching=frozenset(early))
    assert ph.swing is None and ph.phase == "none" and ph.next_swing == "leg4"
    np.testing.assert_allclose(g.targets["leg1"], early["leg1"])
    # a foot that has not touched by the planned end keeps descending vertically
    g2 = _gait()
    g2.start(-0.875, feet)
    g2.at(t, feet)
    T = g2._swing.duration
    a = g2.at(t + T + 0.2, feet, touching=frozenset(feet) - {"leg1"})
    p1 = g2.targets["leg1"]
    assert a.swing == "leg1"
    assert a.foot_p[2] == pytest.approx(p1[2] - 0.2 * 0.05, abs=0.011 * 0.05)
    assert a.foot_v[2] == pytest.approx(-0.05)


def test_footholds_lie_on_the_leg_track_ahead_of_the_robot_at_most_max_step():
    terrain = BumpTerrain([Bump(0.3, -2.05, 0.1, 0.4)])
    path = CirclePath()
    g = _gait(terrain)
    for leg, off in NOMINAL.items():
        p0 = np.append(path.offset_point(0.0, off[1], off[0]), 0.0)
        fh = g.foothold(leg, 0.0, p0)
        assert path.radial_error(fh[:2], off[1]) == pytest.approx(0.0, abs=1e-12)
        assert fh[2] == pytest.approx(terrain.height(fh[0], fh[1]))
        np.testing.assert_allclose(fh[:2], path.side_point(0.5 * 3.5, off[1], off[0]),
                                   atol=1e-12)
        far = np.append(path.offset_point(-10.0, off[1], off[0]), 0.0)  # 0.4 m behind
        capped = g.foothold(leg, 0.0, far)
        assert path.radial_error(capped[:2], off[1]) == pytest.approx(0.0, abs=1e-12)
        assert np.linalg.norm(capped[:2] - far[:2]) <= 0.2 + 1e-3
    # progress comes from the feet, not the clock: a robot behind the clock steps from
    # where it is
    feet = _feet(g, 1.0)
    assert g.progress(feet, 30.0) == pytest.approx(1.0, abs=1e-9)


def test_com_shift_moves_the_body_towards_the_support_triangle():
    g = _gait()
    feet = _feet(g, 0.3)
    g.start(-0.875, feet)
    ph = g.at(0.5 * 0.875 - 1e-6, feet)  # end of the first shift phase (leg1 next)
    c4 = np.mean([f[:2] for f in feet.values()], axis=0)
    c3 = np.mean([feet[k][:2] for k in ("leg2", "leg3", "leg4")], axis=0)
    np.testing.assert_allclose(ph.body_p, c4 + 0.3 * (c3 - c4), atol=1e-9)
    # before leg1 (left-front) lifts, the body moves back-right, towards legs 2, 3, 4
    yaw = CirclePath().heading(0.3)
    off = ph.body_p - c4
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([c * off[0] + s * off[1], -s * off[0] + c * off[1]])
    assert local[0] < -0.02 and local[1] < -0.04


def test_com_target_puts_the_com_not_the_body_origin_at_the_support_target():
    """[gait] target = "com": the body target is the "body" target less the CoM offset turned
    by the yaw given to at(); (0, 0) (target = "body") gives the targets unchanged."""
    yaw = 0.7
    off = (0.1, -0.03)
    ref, com = _gait(), _gait(com_offset=off)
    feet = _feet(ref, 0.3)
    for g in (ref, com):
        g.start(-0.875, feet)
    a = ref.at(0.5 * 0.875 - 1e-6, feet, yaw=yaw)
    b = com.at(0.5 * 0.875 - 1e-6, feet, yaw=yaw)
    c, s = math.cos(yaw), math.sin(yaw)
    np.testing.assert_allclose(a.body_p - b.body_p, [c * off[0] - s * off[1],
                                                     s * off[0] + c * off[1]], atol=1e-12)
    assert DEFAULTS.gait.com_offset == (0.0, 0.0)


def test_gait_target_from_the_scenario_is_the_robots_com_at_q0():
    from hybrid_qp.exceptions import ScenarioError
    from hybrid_qp.robot import KinematicsModel, load_description

    sc = parse_scenario({"duration": 1.0, "robot": "centauro", "gait": {"target": "com"}})
    m = KinematicsModel(load_description("centauro"))
    c = m.com(m.q0)
    assert sc.gait.com_offset == pytest.approx((c[0], c[1]), abs=1e-12)
    assert sc.gait.com_offset[0] > 0.05  # Centauro's CoM sits ahead of its pelvis
    with pytest.raises(ScenarioError, match="target"):
        parse_scenario({"duration": 1.0, "gait": {"target": "centre"}})


def test_body_holds_during_swings_and_follows_the_feet():
    g = _gait()
    feet = _feet(g, 0.0)
    g.start(-0.875, feet)
    for t in np.arange(0.0, 3.5, 0.01):
        ph = g.at(t, feet)
        if ph.swing is not None:
            assert np.linalg.norm(ph.body_v) < 1e-12  # holds during a swing
            c4 = np.mean([f[:2] for f in feet.values()], axis=0)
            c3 = np.mean([feet[k][:2] for k in feet if k != ph.swing], axis=0)
            np.testing.assert_allclose(ph.body_p, c4 + 0.3 * (c3 - c4), atol=1e-9)
    # moved feet move the target with them
    shifted = {k: v + np.array([0.1, 0.0, 0.0]) for k, v in feet.items()}
    assert g.support_target("leg1", shifted) == pytest.approx(
        g.support_target("leg1", feet) + np.array([0.1, 0.0]))


def test_swing_waits_until_the_next_support_is_stable():
    g = _gait()
    feet = _feet(g, 0.0)
    g.start(-0.875, feet)
    t_lift = 0.5 * 0.875
    ph = g.at(t_lift + 0.01, feet, margin_next=-0.01)   # unstable: no lift-off
    assert ph.swing is None and ph.next_swing == "leg1"
    ph = g.at(t_lift + 0.02, feet, margin_next=0.2)     # stable: the swing starts
    assert ph.swing == "leg1"
    assert g.waits[-1] > 0.0


def test_support_plane_attitude_of_a_tilted_plane():
    pts = np.array([[0.25, 0.445, 0.0], [0.25, -0.445, 0.0], [-0.25, 0.445, 0.0],
                    [-0.25, -0.445, 0.0]])
    slope_x, slope_y = 0.1, -0.05
    pts[:, 2] = slope_x * pts[:, 0] + slope_y * pts[:, 1]
    roll, pitch = support_plane_attitude(pts, 0.0)
    assert pitch == pytest.approx(-math.atan(slope_x))
    assert roll == pytest.approx(math.atan(slope_y * math.cos(pitch)))
    # seen from a robot heading +y, the slope along x is a roll
    r2, p2 = support_plane_attitude(pts, math.pi / 2)
    assert p2 == pytest.approx(-math.atan(slope_y))
    assert r2 == pytest.approx(math.atan(-slope_x * math.cos(p2)))


def test_support_plane_slopes_equal_least_squares():
    """The closed-form slopes against numpy's least squares (random supports, collinear)."""
    rng = np.random.default_rng(4)
    for m in (3, 4, 6):
        for _ in range(200):
            P = np.column_stack([rng.normal(0.0, 0.4, m) + 2.0, rng.normal(0.0, 0.4, m) - 1.0,
                                 rng.normal(0.0, 0.1, m)])
            M = np.column_stack([P[:, 0], P[:, 1], np.ones(m)])
            (a, b, _), *_ = np.linalg.lstsq(M, P[:, 2], rcond=None)
            np.testing.assert_allclose(plane_slopes(P), (a, b), rtol=0, atol=1e-10)
    line = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [3.0, 3.0, 3.0]])
    np.testing.assert_allclose(plane_slopes(line), (0.5, 0.5))  # minimum norm
    assert plane_slopes(line[:2]) == pytest.approx((0.5, 0.5))


def test_mode_switch_hysteresis_and_cycle_end():
    a, eps = 0.01, 0.003
    sw = ModeSwitcher(replace(DEFAULTS.switching, a=a, eps=eps))
    r = lambda m: (math.sqrt(m), 0.0)  # noqa: E731  roll whose square is m
    assert sw.update(0.0, *r(a + 0.5 * eps), cycle_end=False) == "rolling"   # inside band
    assert sw.update(0.1, *r(a + 1.5 * eps), cycle_end=False) == "walking"   # above a + eps
    assert sw.update(0.2, *r(0.0), cycle_end=False) == "walking"  # not at a cycle end
    assert sw.update(0.3, *r(a - 0.5 * eps), cycle_end=True) == "walking"    # inside band
    assert sw.update(0.4, *r(a - 1.5 * eps), cycle_end=True) == "rolling"
    # oscillating inside the band never switches
    sw2 = ModeSwitcher(replace(DEFAULTS.switching, a=a, eps=eps))
    for k in range(200):
        m = a + 0.9 * eps * math.sin(0.3 * k)
        sw2.update(0.01 * k, *r(m), cycle_end=(k % 10 == 0))
    assert sw2.switches == []
    # lookahead criterion
    sw3 = ModeSwitcher(replace(DEFAULTS.switching, criterion="lookahead"))
    assert sw3.update(0.0, 0.0, 0.0, False, rough_ahead=True) == "walking"
    assert sw3.update(0.1, 0.0, 0.0, True, rough_ahead=False) == "rolling"


def test_walking_starts_with_a_settling_slot_all_feet_down():
    g = _gait()
    g.start(10.0, _feet(g, 10.0))
    phases = [g.at(t, _feet(g, t)) for t in np.arange(10.0, 10.875, 0.01)]
    assert all(p.phase == "none" and p.next_swing == "leg1" for p in phases)
    first = g.at(10.875 + 0.5 * 0.875 + 0.01, _feet(g, 11.4))
    assert first.swing == "leg1"


# ---------------------------------------------------------------- defaults from the geometry
def _rect(a=0.3, w=0.2):
    return {"lf": np.array([a, w]), "rf": np.array([a, -w]), "lb": np.array([-a, w]),
            "rb": np.array([-a, -w])}


def test_wave_order_each_side_back_to_front_left_first():
    assert wave_order(_rect()) == ("lb", "lf", "rb", "rf")   # cyclically SILO4's crawl
    hexa = {f"{s}{k}": np.array([0.2 * (2 - k), 0.2 if s == "l" else -0.2])
            for s in "lr" for k in (1, 2, 3)}
    assert wave_order(hexa) == ("l3", "l2", "l1", "r3", "r2", "r1")
    # any number of legs, unequal sides: a five-legged robot and legs on the centre line
    five = {"a": np.array([0.3, 0.1]), "b": np.array([-0.3, 0.1]), "c": np.array([0.0, 0.0]),
            "d": np.array([0.3, -0.1]), "e": np.array([-0.3, -0.1])}
    assert wave_order(five) == ("b", "a", "e", "c", "d")


@pytest.mark.parametrize(("a", "w"), [(0.3, 0.2), (0.25, 0.445), (0.5, 0.1)])
def test_default_com_shift_of_a_rectangle_is_the_depth_fraction(a, w):
    """Four feet at the corners of a rectangle: the centre lies on the diagonal of every
    support triangle (depth 0) and the depth grows linearly towards the triangle's centroid
    along that diagonal's normal, so the shift is exactly COM_DEPTH_FRACTION."""
    feet = _rect(a, w)
    assert default_com_shift(feet, wave_order(feet)) == pytest.approx(COM_DEPTH_FRACTION,
                                                                      abs=1e-12)


def test_default_com_shift_reaches_the_depth_and_no_further():
    # an asymmetric quadruped: the worst leg sets the shift; the target sits at the depth
    feet = {"lf": np.array([0.4, 0.2]), "rf": np.array([0.3, -0.25]),
            "lb": np.array([-0.3, 0.2]), "rb": np.array([-0.35, -0.2])}
    order = wave_order(feet)
    f = default_com_shift(feet, order)
    assert 0.0 < f < 1.0
    c = np.mean(list(feet.values()), axis=0)

    def cross(u, v):
        return u[0] * v[1] - u[1] * v[0]

    def depth(poly, x):   # independent: distance to the nearest edge line, counter-clockwise
        n = len(poly)
        return min(cross(poly[(i + 1) % n] - poly[i], x - poly[i])
                   / np.linalg.norm(poly[(i + 1) % n] - poly[i]) for i in range(n))

    worst = []
    for leg in order:
        tri = np.array([feet[k] for k in order if k != leg])
        if cross(tri[1] - tri[0], tri[2] - tri[0]) < 0:
            tri = tri[::-1]
        ck = tri.mean(axis=0)
        need = COM_DEPTH_FRACTION * depth(tri, ck)
        assert depth(tri, c + f * (ck - c)) >= need - 1e-12
        worst.append(depth(tri, c + (f - 1e-6) * (ck - c)) < need)
    assert any(worst)      # the least such shift: a little less misses one support
    # six feet: the centre already lies deep inside every five-foot support
    hexa = {f"{s}{k}": np.array([0.22 * (2 - k), 0.234 if s == "l" else -0.234])
            for s in "lr" for k in (1, 2, 3)}
    assert default_com_shift(hexa, wave_order(hexa)) == 0.0
