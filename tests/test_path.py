"""Tests of hybrid_qp.sim.path: the paper's circle, its sides, and progress measures."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_qp.config import Fields, read_toml
from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.sim.path import (
    CirclePath,
    FigureEightPath,
    LinePath,
    PolylinePath,
    path_from_config,
    path_from_dict,
    wrap_angle,
)
from hybrid_qp.sim.path import Path as RefPath

B = 0.9  # robot width [m]: sides on circles r -/+ b/2 = 2.05 / 2.95 m


def path_fields(tmp_path: Path, body: str) -> Fields:
    path = tmp_path / "scenario.toml"
    path.write_text("[path]\n" + body + "\n")
    return Fields(read_toml(path, ScenarioError), path, "", ScenarioError).table("path")


def test_paper_speed_period_and_start():
    p = CirclePath()
    assert p.speed == pytest.approx(2 * math.pi * 2.5 / 400, rel=1e-15)
    assert p.speed == pytest.approx(0.03927, abs=1e-5)
    assert p.curvature == pytest.approx(1 / 2.5)
    assert p.angular_rate == pytest.approx(2 * math.pi / 400)
    np.testing.assert_allclose(p.point(0.0), [0.0, -2.5], atol=1e-15)
    assert p.heading(0.0) == pytest.approx(0.0, abs=1e-15)  # bottom of a CCW circle: +x
    np.testing.assert_allclose(p.point(100.0), [2.5, 0.0], atol=1e-12)  # a quarter lap
    t = np.linspace(0, 400, 17)
    np.testing.assert_allclose(p.point(t + 400.0), p.point(t), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(p.point(t), axis=-1), 2.5, rtol=1e-15)
    assert p.arc_length(400.0) == pytest.approx(2 * math.pi * 2.5)
    assert p.arc_length(400.0, B / 2) == pytest.approx(2 * math.pi * (2.5 - B / 2))


@pytest.mark.parametrize("direction", [1, -1])
def test_velocity_and_heading_are_tangent(direction):
    p = CirclePath(center=(1.0, -2.0), radius=3.0, period=120.0, start_angle=0.4,
                   direction=direction)
    t = np.linspace(-50, 250, 301)
    h = 1e-4
    fd = (p.point(t + h) - p.point(t - h)) / (2 * h)
    np.testing.assert_allclose(p.velocity(t), fd, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(p.velocity(t), axis=-1), p.speed, rtol=1e-14)
    yaw = p.heading(t)
    np.testing.assert_allclose(np.stack([np.cos(yaw), np.sin(yaw)], -1),
                               p.velocity(t) / p.speed, atol=1e-13)
    assert np.all((yaw >= -math.pi) & (yaw < math.pi))
    # d(heading)/ds = signed curvature
    cont = p.heading(t, wrap=False)
    dyaw = (p.heading(t + h, wrap=False) - p.heading(t - h, wrap=False)) / (2 * h)
    np.testing.assert_allclose(dyaw / p.speed, p.curvature, rtol=1e-8)
    np.testing.assert_allclose(wrap_angle(cont), yaw, atol=1e-12)
    # tangent x left = +z: the path frame is right-handed with z up
    tg, lf = p.tangent(t), p.left(t)
    np.testing.assert_allclose(tg[:, 0] * lf[:, 1] - tg[:, 1] * lf[:, 0], 1.0, atol=1e-14)
    pose = p.body_pose(t)
    assert pose.shape == (301, 3)
    np.testing.assert_allclose(pose[:, :2], p.point(t), atol=0)
    np.testing.assert_allclose(pose[:, 2], yaw, atol=0)


def test_cw_heading_at_start():
    p = CirclePath(direction=-1)
    assert abs(p.heading(0.0)) == pytest.approx(math.pi)  # bottom of a CW circle: -x
    assert p.curvature == pytest.approx(-0.4)
    np.testing.assert_allclose(p.point(100.0), [-2.5, 0.0], atol=1e-12)


def test_side_radii_left_is_inner_for_ccw():
    ccw, cw = CirclePath(), CirclePath(direction=-1)
    assert ccw.side_radius(+B / 2) == pytest.approx(2.5 - B / 2)  # left = inner
    assert ccw.side_radius(-B / 2) == pytest.approx(2.5 + B / 2)  # right = outer
    assert cw.side_radius(+B / 2) == pytest.approx(2.5 + B / 2)
    assert cw.side_radius(-B / 2) == pytest.approx(2.5 - B / 2)
    t = np.linspace(0, 400, 41)
    for p in (ccw, cw):
        for lat in (B / 2, -B / 2):
            q = p.offset_point(t, lat)
            np.testing.assert_allclose(np.linalg.norm(q - np.asarray(p.center), axis=-1),
                                       p.side_radius(lat), rtol=1e-14)
            np.testing.assert_allclose(p.radial_error(q, lat), 0.0, atol=1e-14)
    # the left side of a CCW run is toward the centre, in body coordinates y > 0
    q = ccw.offset_point(0.0, B / 2)
    np.testing.assert_allclose(q, [0.0, -2.5 + B / 2], atol=1e-15)
    with pytest.raises(ScenarioError, match="lateral_offset"):
        ccw.side_radius(2.6)


def test_offset_point_longitudinal_and_side_point():
    p = CirclePath()
    t = 37.0
    lat, lon = B / 2, 0.35
    q = p.offset_point(t, lat, lon)
    r_side = p.side_radius(lat)
    assert np.linalg.norm(q) == pytest.approx(math.hypot(r_side, lon), rel=1e-14)
    # rigid in the path frame: its coordinates in (tangent, left) are (lon, lat)
    d = q - p.point(t)
    assert np.dot(d, p.tangent(t)) == pytest.approx(lon)
    assert np.dot(d, p.left(t)) == pytest.approx(lat)
    s = p.side_point(t, lat, lon)
    assert np.linalg.norm(s) == pytest.approx(r_side, rel=1e-14)
    assert s[0] * q[1] - s[1] * q[0] == pytest.approx(0.0, abs=1e-14)  # same ray
    assert np.dot(s, q) > 0
    # the front wheel's desired point is ahead of the body's angle by atan(lon / r_side)
    assert math.atan2(s[1], s[0]) - p.angle(t) == pytest.approx(math.atan2(lon, r_side))


def test_radial_error_values():
    p = CirclePath(center=(1.0, 1.0))
    pts = np.array([[1.0 + 2.6, 1.0], [1.0, 1.0 - 2.0], [1.0 + 2.5 / math.sqrt(2)] * 2])
    np.testing.assert_allclose(p.radial_error(pts), [0.1, 0.5, 0.0], atol=1e-14)
    np.testing.assert_allclose(p.radial_error(pts, signed=True), [0.1, -0.5, 0.0], atol=1e-14)
    assert p.radial_error([1.0 + 2.6, 1.0], B / 2) == pytest.approx(2.6 - 2.05)
    np.testing.assert_allclose(p.closest_point(pts[:2], B / 2),
                               [[1 + 2.05, 1.0], [1.0, 1 - 2.05]], atol=1e-14)
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        p.radial_error(np.zeros((4, 3)))


@pytest.mark.parametrize("direction", [1, -1])
def test_fraction_completed(direction):
    p = CirclePath(direction=direction)
    t = np.linspace(0, 400, 4001)
    assert p.fraction_completed(p.point(t)) == pytest.approx(1.0, abs=1e-12)
    assert p.fraction_completed(p.point(t[:2001])) == pytest.approx(0.5, abs=1e-12)
    assert p.fraction_completed(p.point(np.linspace(0, 800, 8001))) == pytest.approx(2.0)
    assert p.fraction_completed(p.point(t[::-1][:1001])) == 0.0  # backwards: clipped
    # a wheel trajectory on the outer side with 2 cm noise also completes one lap
    rng = np.random.default_rng(0)
    wheel = p.offset_point(t, -B / 2) + rng.normal(0, 0.02, (t.size, 2))
    assert p.fraction_completed(wheel) == pytest.approx(1.0, abs=0.01)
    assert p.fraction_completed(p.point(t[:1])) == 0.0
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        p.fraction_completed(np.zeros(5))


@settings(max_examples=50, deadline=None)
@given(t=st.floats(0.0, 399.999), direction=st.sampled_from([1, -1]),
       start=st.floats(-7.0, 7.0))
def test_time_at_angle_inverts_angle(t, direction, start):
    p = CirclePath(start_angle=start, direction=direction)
    assert p.time_at_angle(p.angle(t)) == pytest.approx(t, abs=1e-9)
    assert p.time_at_angle(p.angle(t + 1200.0), wrap=False) == pytest.approx(t + 1200.0)
    assert p.time_at_angle(p.angle(t) + 2 * math.pi * 3) == pytest.approx(t, abs=1e-9)


def test_array_shapes():
    p = CirclePath()
    t = np.zeros((3, 4))
    assert p.point(t).shape == (3, 4, 2)
    assert p.body_pose(t).shape == (3, 4, 3)
    assert p.offset_point(t, 0.1, 0.2).shape == (3, 4, 2)
    assert isinstance(p.angle(1.0), float) and isinstance(p.heading(1.0), float)
    assert p.point(1.0).shape == (2,) and p.body_pose(1.0).shape == (3,)
    assert p.radial_error(np.zeros((3, 4, 2))).shape == (3, 4)


def test_path_from_config_defaults_and_degrees(tmp_path):
    p = path_from_config(path_fields(tmp_path, 'kind = "circle"'))
    assert p == CirclePath()
    p = path_from_config(path_fields(
        tmp_path, 'radius = 3.0\nperiod = 300.0\ncenter = [1.0, 2.0]\ndirection = -1\n'
                  'angle_unit = "deg"\nstart_angle = 90.0'))
    assert p == CirclePath((1.0, 2.0), 3.0, 300.0, math.pi / 2, -1)
    np.testing.assert_allclose(p.point(0.0), [1.0, 5.0], atol=1e-15)
    p = path_from_config(path_fields(tmp_path, 'angle_unit = "deg"'))
    assert p.start_angle == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize("body,field,message", [
    ('kind = "spiral"', "path.kind",
     "unknown value 'spiral'; expected one of: circle, line, polyline, figure_eight"),
    ("radius = 0.0", "path.radius", "must be > 0"),
    ("period = -5", "path.period", "must be > 0"),
    ("direction = 2", "path.direction", "must be 1 (counter-clockwise) or -1"),
    ("direction = 1.0", "path.direction", "expected an integer"),
    ("center = [1.0]", "path.center", "expected 2 numbers"),
    ("radus = 2.0", "path.radus", "unknown field"),
    ('angle_unit = "grad"', "path.angle_unit", "unknown value"),
])
def test_path_from_config_errors(tmp_path, body, field, message):
    with pytest.raises(ScenarioError) as exc:
        path_from_config(path_fields(tmp_path, body))
    assert exc.value.field == field
    assert exc.value.source == str(tmp_path / "scenario.toml")
    assert message in str(exc.value)


@pytest.mark.parametrize("kwargs,field", [
    (dict(radius=-1.0), "radius"), (dict(period=0.0), "period"), (dict(direction=0), "direction"),
    (dict(direction=True), "direction"), (dict(center=(0.0, float("nan"))), "center"),
    (dict(start_angle=float("inf")), "start_angle"), (dict(center=("a", 1.0)), "center"),
])
def test_circle_path_validation(kwargs, field):
    with pytest.raises(ScenarioError) as exc:
        CirclePath(**kwargs)
    assert exc.value.field == field


# ---------------------------------------------------------------- line, polyline, figure-eight
def _eight(**kw):
    return FigureEightPath(**{"center": (1.0, -2.0), "radius": 1.5, "separation": 2.5,
                              "axis_heading": 0.4, "direction": 1, "speed": 0.1, **kw})


def _kinds():
    return [CirclePath(center=(1.0, 2.0), radius=2.0, period=100.0),
            LinePath((1.0, 2.0), 0.7, 0.05),
            PolylinePath([[0, 0], [2, 0], [2, 2], [-1, 3], [-1, 5]], 0.6, 0.08),
            _eight(), _eight(direction=-1), _eight(separation=1.5)]


def test_every_kind_is_a_path():
    for p in _kinds():
        assert isinstance(p, RefPath), p


def test_line_closed_form():
    p = LinePath((1.0, 2.0), 0.7, 0.05)
    t = np.linspace(-10.0, 300.0, 7)
    u = np.array([math.cos(0.7), math.sin(0.7)])
    np.testing.assert_allclose(p.point(t), [1.0, 2.0] + 0.05 * t[:, None] * u, atol=1e-13)
    np.testing.assert_allclose(p.heading(t), 0.7, atol=0)          # constant heading
    np.testing.assert_allclose(p.heading_rate(t), 0.0, atol=0)
    np.testing.assert_allclose(p.curvature_at(t), 0.0, atol=0)
    assert p.min_radius == math.inf and p.lap_length is None


def test_figure_eight_crossing_and_lap():
    p = _eight()
    R, D, beta = 1.5, 2.5, math.asin(1.5 / 2.5)
    half = math.sqrt(D * D - R * R)
    L = 4 * half + 2 * R * (math.pi + 2 * beta)
    assert p.length == pytest.approx(L, rel=1e-14) and p.lap_length == p.length
    T = L / 0.1
    # through the centre at s = 0 and at half a lap, along the two crossing tangents
    np.testing.assert_allclose(p.point(0.0), [1.0, -2.0], atol=1e-14)
    np.testing.assert_allclose(p.point(T / 2), [1.0, -2.0], atol=1e-12)
    assert p.heading(0.0) == pytest.approx(0.4 - beta, abs=1e-14)
    assert float(wrap_angle(p.heading(T / 2) - (0.4 + math.pi + beta))) == pytest.approx(
        0.0, abs=1e-12)
    assert p.crossing_angle == pytest.approx(2 * beta)
    # the two lobes' centres: the path keeps the radius R about them on its arcs
    axis = np.array([math.cos(0.4), math.sin(0.4)])
    t1 = (half + np.linspace(0.01, 0.99, 9) * R * (math.pi + 2 * beta)) / 0.1
    np.testing.assert_allclose(np.hypot(*(p.point(t1) - ([1, -2] + D * axis)).T), R,
                               rtol=1e-12)
    np.testing.assert_allclose(p.curvature_at(t1), 1 / R)   # the first lobe turns left
    t2 = t1 + (2 * half + R * (math.pi + 2 * beta)) / 0.1
    np.testing.assert_allclose(np.hypot(*(p.point(t2) - ([1, -2] - D * axis)).T), R,
                               rtol=1e-12)
    np.testing.assert_allclose(p.curvature_at(t2), -1 / R)
    # closed: one lap later the same point and heading (the turns cancel)
    t = np.linspace(0.0, T, 37)
    np.testing.assert_allclose(p.point(t + T), p.point(t), atol=1e-11)
    np.testing.assert_allclose(p.heading(t + T, wrap=False), p.heading(t, wrap=False),
                               atol=1e-11)
    # direction -1 mirrors it about the axis
    m = _eight(direction=-1, axis_heading=0.0, center=(0.0, 0.0))
    q = _eight(axis_heading=0.0, center=(0.0, 0.0))
    np.testing.assert_allclose(m.point(t) * [1, -1], q.point(t), atol=1e-12)
    # touching lobes (separation = radius): two circles through the centre, heading across
    c = _eight(separation=1.5, axis_heading=0.0, center=(0.0, 0.0))
    assert c.length == pytest.approx(4 * math.pi * 1.5)
    assert c.heading(0.0) == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize("k", range(6))
def test_constant_speed_along_the_arc_length(k):
    """Central differences of the point: |dp/dt| = speed to 1e-9 everywhere (across the
    joints of lines and arcs too); heading rate = speed * curvature; tangent = dp/dt."""
    p = _kinds()[k]
    h = 1e-4
    span = (p.lap_length or 3.0 * 5.0 + 8.0) / p.speed
    t = np.linspace(-5.0, span, 4001)
    v = (p.point(t + h) - p.point(t - h)) / (2 * h)
    np.testing.assert_allclose(np.hypot(v[:, 0], v[:, 1]), p.speed, rtol=1e-9)
    # away from the joints of pieces (where the curvature jumps within +-h)
    smooth = np.abs(np.asarray(p.heading_rate(t + h)) - np.asarray(p.heading_rate(t - h))) == 0
    assert smooth.mean() > 0.99
    np.testing.assert_allclose((v / p.speed)[smooth], p.tangent(t)[smooth], atol=1e-9)
    np.testing.assert_allclose(p.velocity(t)[smooth], v[smooth], atol=1e-9 * p.speed)
    dh = (p.heading(t + h, wrap=False) - p.heading(t - h, wrap=False)) / (2 * h)
    rate = np.asarray(p.heading_rate(t))
    np.testing.assert_allclose(dh[smooth], rate[smooth], atol=1e-9)
    np.testing.assert_allclose(rate, p.speed * np.asarray(p.curvature_at(t)), rtol=1e-15)
    # the heading is continuous (no turn on the spot): at most speed/min_radius * dt per step
    dt = t[1] - t[0]
    assert np.max(np.abs(np.diff(p.heading(t, wrap=False)))) <= p.speed / p.min_radius * dt \
        * (1 + 1e-9) + 1e-15


@pytest.mark.parametrize("k", range(6))
def test_side_tracks_are_offset_by_half_the_track_normal_to_the_tangent(k):
    p = _kinds()[k]
    t = np.linspace(0.0, 200.0, 401)
    for lat in (B / 2, -B / 2):
        d = p.side_track(t, lat) - p.point(t)
        np.testing.assert_allclose(np.hypot(d[:, 0], d[:, 1]), abs(lat), rtol=1e-14)
        np.testing.assert_allclose(np.einsum("ij,ij->i", d, p.tangent(t)), 0.0, atol=1e-15)
        np.testing.assert_allclose(d, lat * p.left(t), atol=1e-15)
        # left is the tangent turned by +90 deg
        tan = p.tangent(t)
        np.testing.assert_allclose(p.left(t), np.stack([-tan[:, 1], tan[:, 0]], -1),
                                   atol=1e-15)


@pytest.mark.parametrize("k", range(1, 6))
def test_progress_and_track_invert_the_offsets(k):
    """A point ``lat`` to the left of the path at ``t`` projects back onto ``t``; the wheel
    heading is the tangent's and the steer is 0 on its own track, the offset otherwise."""
    p = _kinds()[k]
    for t in np.linspace(1.0, 150.0, 23):
        for lat in (0.3, -0.3):
            q = p.side_track(t, lat)
            assert p.progress_time(q, t + 3.0) == pytest.approx(t, abs=1e-9)
            h, steer = p.track(q, lat, t - 2.0)
            assert float(wrap_angle(h - p.heading(t))) == pytest.approx(0.0, abs=1e-9)
            assert steer == pytest.approx(0.0, abs=1e-9)
            assert p.track(q, 0.0, t)[1] == pytest.approx(-lat, abs=1e-9)
            np.testing.assert_allclose(p.side_closest(q + 0.05 * p.left(t), lat, t), q,
                                       atol=1e-9)
            np.testing.assert_allclose(p.side_point(t, lat, 0.0), q, atol=1e-9)
    e = p.lateral_errors(p.side_track(np.linspace(0, 100, 301), 0.2) + 0.0, 0.2)
    np.testing.assert_allclose(e, 0.0, atol=1e-9)


def test_the_figure_eight_crossing_keeps_the_branch():
    """At the crossing both branches pass through the centre: the projection follows the
    estimate's branch (its time), not the other one."""
    p = _eight()
    T = p.length / p.speed
    for t in (0.0, T / 2, T, 1.5 * T):
        assert p.progress_time(p.point(t) + [1e-3, 0.0], t + 2.0) == pytest.approx(t, abs=0.2)


def test_circle_track_matches_its_closed_forms():
    p = CirclePath(center=(1.0, 1.0), radius=2.5)
    t = 37.0
    q = p.offset_point(t, B / 2) + 0.1 * p.left(t)     # 10 cm inside the inner track
    h, steer = p.track(q, B / 2, t)
    assert float(wrap_angle(h - p.heading(t))) == pytest.approx(0.0, abs=1e-12)
    assert steer == pytest.approx(-0.1, abs=1e-12)      # the track lies 10 cm to its right
    assert p.heading_rate(t) == p.angular_rate and p.curvature_at(t) == p.curvature
    assert p.bounds(0.0) == (-1.5, 3.5, -1.5, 3.5)


def test_polyline_fillets():
    r = 0.6
    p = PolylinePath([[0, 0], [2, 0], [2, 2]], r, 0.1)
    # straight to (2 - r, 0), a quarter circle about (2 - r, r), straight to (2, 2)
    L = (2 - r) + r * math.pi / 2 + (2 - r)
    assert p.length == pytest.approx(L, rel=1e-14)
    np.testing.assert_allclose(p.point(0.0), [0, 0], atol=0)
    np.testing.assert_allclose(p.point(L / 0.1), [2, 2], atol=1e-14)
    assert p.heading(L / 0.1) == pytest.approx(math.pi / 2, abs=1e-14)
    mid = (2 - r + r * math.pi / 4) / 0.1
    np.testing.assert_allclose(np.hypot(*(p.point(mid) - [2 - r, r])), r, rtol=1e-14)
    # it passes inside the corner by r (1/cos(phi/2) - 1)
    assert np.hypot(*(p.point(mid) - [2, 0])) == pytest.approx(
        r * (1 / math.cos(math.pi / 4) - 1), rel=1e-12)
    assert p.curvature_at(mid) == pytest.approx(1 / r) and p.min_radius == pytest.approx(r)
    # beyond the last waypoint it continues straight, before the first one backwards
    np.testing.assert_allclose(p.point(L / 0.1 + 10.0), [2, 3], atol=1e-13)
    np.testing.assert_allclose(p.point(-10.0), [-1, 0], atol=1e-13)
    # collinear waypoints need no fillet
    q = PolylinePath([[0, 0], [1, 0], [3, 0]], r, 0.1)
    assert q.length == pytest.approx(3.0) and q.min_radius == math.inf


@pytest.mark.parametrize("body,field,message", [
    ('kind = "line"\nspeed = 0.0', "path.speed", "must be > 0"),
    ('kind = "line"\nspeed = 11.0', "path.speed", "<= 10"),
    ('kind = "line"\nheading = 7.0', "path.heading", "<= 6.28"),
    ('kind = "line"\nradius = 1.0', "path.radius", "unknown field"),
    ('kind = "polyline"', "path.waypoints", "expected a list of 2 to 1000 points"),
    ('kind = "polyline"\nwaypoints = [[0.0, 0.0]]', "path.waypoints", "2 to 1000 points"),
    ('kind = "polyline"\nwaypoints = [[0.0, 0.0], [1.0]]', "path.waypoints",
     "expected a 2x2 matrix"),
    ('kind = "polyline"\nwaypoints = [[0.0, 0.0], [0.0, 0.0]]', "path.waypoints[1]",
     "consecutive waypoints must differ"),
    ('kind = "polyline"\nwaypoints = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]]',
     "path.waypoints[1]", "turns by 180.0 deg"),
    ('kind = "polyline"\nwaypoints = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n'
     'fillet_radius = 0.6', "path.fillet_radius", "do not fit on the segment waypoints[1]"),
    ('kind = "polyline"\nwaypoints = [[0.0, 0.0], [1e5, 0.0]]', "path.waypoints[1][0]",
     "<= 10000"),
    ('kind = "figure_eight"\nradius = 2.0\nseparation = 1.0', "path.separation", ">= 2"),
    ('kind = "figure_eight"\ndirection = 0', "path.direction", "must be 1"),
    ('kind = "figure_eight"\nradius = 0.0', "path.radius", "must be > 0"),
    ('kind = "figure_eight"\nperiod = 10.0', "path.period", "unknown field"),
])
def test_piecewise_path_errors_name_the_field(tmp_path, body, field, message):
    with pytest.raises(ScenarioError) as exc:
        path_from_config(path_fields(tmp_path, body))
    assert exc.value.field == field, str(exc.value)
    assert exc.value.source == str(tmp_path / "scenario.toml")
    assert message in str(exc.value)


def test_piecewise_paths_from_config_and_back(tmp_path):
    p = path_from_config(path_fields(tmp_path, 'kind = "line"\nstart = [1.0, 2.0]\n'
                                     'angle_unit = "deg"\nheading = 90.0\nspeed = 0.1'))
    np.testing.assert_allclose(p.point(10.0), [1.0, 3.0], atol=1e-15)
    for q in _kinds():
        r = path_from_dict(dict(q.as_dict(), track_width=0.9))
        t = np.linspace(0.0, 100.0, 11)
        np.testing.assert_allclose(r.point(t), q.point(t), atol=0)
        assert r.kind == q.kind
    with pytest.raises(ScenarioError, match="radius"):
        PolylinePath([[0, 0], [1, 0], [1, 1]], fillet_radius=-1.0)
    with pytest.raises(ScenarioError, match="speed"):
        LinePath(speed=float("nan"))


@pytest.mark.parametrize("circle", [CirclePath(), CirclePath((1.0, -2.0), 3.0, 100.0, 0.3, -1)])
def test_circle_scalar_forms_are_bit_identical(circle):
    """frame / side_point_xy / progress_time / track at one time: the array methods' bits."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        t = float(rng.uniform(-500.0, 1000.0))
        lat, lon = float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5))
        ta = np.asarray(t)
        f = circle.frame(t)
        assert (f.x, f.y) == tuple(circle.point(ta))
        assert f.heading == float(circle.heading(ta))
        assert (f.tx, f.ty) == tuple(circle.tangent(ta))
        assert (f.lx, f.ly) == tuple(circle.left(ta))
        assert (f.vx, f.vy) == tuple(circle.velocity(ta))
        assert f.yaw_rate == float(circle.heading_rate(ta))
        side = circle.closest_point(circle.offset_point(ta, lat, lon), lat)
        assert circle.side_point_xy(t, lat, lon) == tuple(side)
        assert np.array_equal(circle.side_point(t, lat, lon), side)
        q = circle.point(ta) + rng.normal(0.0, 0.3, 2)
        rel = q - np.asarray(circle.center)
        d = float(wrap_angle(math.atan2(rel[1], rel[0]) - float(circle.angle(t + 3.0))))
        assert circle.progress_time(q, t + 3.0) == (t + 3.0) + d / circle.angular_rate
        dist = float(np.hypot(*rel))
        tang = circle.direction * np.array([-rel[1], rel[0]]) / dist
        assert circle.track(q, lat, t) == (math.atan2(tang[1], tang[0]),
                                           circle.direction * (dist - circle.side_radius(lat)))


def test_piecewise_frame_is_the_array_methods():
    p = FigureEightPath()
    for t in (0.0, 13.7, 250.0):
        f = p.frame(t)
        assert (f.x, f.y, f.heading, f.vx, f.vy, f.yaw_rate) == (
            *map(float, p.point(t)), float(p.heading(t)), *map(float, p.velocity(t)),
            float(p.heading_rate(t)))
        assert p.side_point_xy(t, 0.3, 0.2) == tuple(map(float, p.side_point(t, 0.3, 0.2)))
