"""Gait planning: swing semicircle, crawl order, footholds, CoM shift, mode switching."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hybrid_qp.sim.gait import (
    CrawlGait,
    ModeSwitcher,
    semicircle,
    smooth_step,
    support_plane_attitude,
)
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


def test_swing_curve_is_a_vertical_semicircle_on_the_chord():
    p0, p1 = np.array([1.0, 2.0, 0.05]), np.array([1.12, 2.05, 0.11])
    m, r = 0.5 * (p0 + p1), 0.5 * np.linalg.norm(p1 - p0)
    e = (p1 - p0) / np.linalg.norm(p1 - p0)
    np.testing.assert_allclose(semicircle(p0, p1, 0.0)[0], p0, atol=1e-15)
    np.testing.assert_allclose(semicircle(p0, p1, 1.0)[0], p1, atol=1e-15)
    for s in np.linspace(0.0, 1.0, 21):
        p, dp = semicircle(p0, p1, s)
        assert np.linalg.norm(p - m) == pytest.approx(r, abs=1e-12)  # on the circle
        normal = np.cross(e, [0.0, 0.0, 1.0])
        assert abs((p - m) @ normal) < 1e-12  # in the vertical plane of the chord
        h = 1e-6
        fd = (semicircle(p0, p1, s + h)[0] - semicircle(p0, p1, s - h)[0]) / (2 * h)
        np.testing.assert_allclose(dp, fd, atol=1e-7)
    up = np.array([0.0, 0.0, 1.0])
    n = up - (up @ e) * e
    top = semicircle(p0, p1, 0.5)[0]
    np.testing.assert_allclose(top, m + r * n / np.linalg.norm(n), atol=1e-12)
    assert top[2] > max(p0[2], p1[2])  # the apex clears both ends


def _gait(terrain=None, **kw):
    return CrawlGait(CirclePath(), terrain or FlatTerrain(), NOMINAL, replace(DEFAULTS.gait, **kw))


def _feet(gait, t):
    return {leg: np.append(gait._path_frame_point(t, NOMINAL[leg]), 0.0) for leg in NOMINAL}


def test_crawl_order_cycle_and_phases():
    g = _gait()
    g.start(-0.875, _feet(g, 0.0))  # the settling slot lies before t = 0
    dt = 0.01
    swings, ends = [], []
    for k in range(int(2 * 3.5 / dt)):
        t = k * dt
        ph = g.at(t, _feet(g, t))
        if ph.swing and (not swings or swings[-1][1] != ph.swing):
            swings.append((t, ph.swing))
        if ph.cycle_end:
            ends.append(t)
            assert ph.phase == "none"  # a cycle ends with all feet down
    assert [s for _, s in swings] == ["leg1", "leg4", "leg2", "leg3"] * 2
    assert ends == pytest.approx([3.5])
    starts = [t for t, _ in swings]
    assert np.diff(starts) == pytest.approx([0.875] * 7, abs=dt)


def test_swing_foot_follows_semicircle_to_foothold_on_the_map():
    terrain = BumpTerrain([Bump(0.3, -2.05, 0.1, 0.4)])
    g = _gait(terrain)
    feet = _feet(g, 0.0)
    g.start(-0.875, feet)
    T_slot, T_shift = 0.875, 0.5 * 0.875
    ts = np.arange(T_shift + 1e-9, T_slot, 0.01)
    pts = []
    for t in ts:
        ph = g.at(t, feet)
        assert ph.swing == "leg1"
        pts.append(ph.foot_p)
    target = g.targets["leg1"]
    assert target[2] == pytest.approx(terrain.height(target[0], target[1]))
    # lands half a cycle ahead of where the nominal foot will be at touch-down
    expect = g._path_frame_point(T_slot + 0.5 * 3.5, NOMINAL["leg1"])
    np.testing.assert_allclose(target[:2], expect, atol=1e-9)
    ph_end = g.at(T_slot - 1e-9, feet)
    np.testing.assert_allclose(ph_end.foot_p, target, atol=1e-6)
    m = 0.5 * (feet["leg1"] + target)
    r = 0.5 * np.linalg.norm(target - feet["leg1"])
    assert np.max(np.abs(np.linalg.norm(np.array(pts) - m, axis=1) - r)) < 1e-9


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
