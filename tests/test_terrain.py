"""Tests of the hybrid_qp.sim.terrain package, in the order of its modules.

base/flat/bumps (closed forms, finite differences), zones/generate (bump fields), track_bumps
(bumps on the wheel tracks; paper_circle's for every seed), error (the map error), grid
(interpolation, files), config/bump_tables ([terrain] tables), registry (a kind registered
here is built from a scenario's table).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_qp.config import Fields, read_toml
from hybrid_qp.exceptions import ScenarioError, TerrainError
from hybrid_qp.sim.scenario import parse_scenario
from hybrid_qp.sim.terrain import (
    BUMP_SLOPE_FACTOR,
    TERRAIN_FACTORIES,
    Bump,
    BumpTerrain,
    FlatAnnulus,
    FlatDisc,
    FlatTerrain,
    GridTerrain,
    Terrain,
    TerrainBase,
    TerrainTable,
    TerrainWithError,
    annulus_bumps,
    generate_bumps,
    load_grid,
    read_grid,
    register_terrain,
    save_grid,
    terrain_from_config,
    terrain_maps_from_config,
    track_bumps,
)
from hybrid_qp.sim.terrain.base import FloatOrArray, as_output, as_xy

BAD_DIR = Path(__file__).parent / "bad_inputs" / "terrain"
FD_STEP = 1e-6
FD_TOL = 1e-7


def fd_gradient(terrain: Terrain, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central finite differences of terrain.height."""
    h = FD_STEP
    gx = (np.asarray(terrain.height(x + h, y)) - np.asarray(terrain.height(x - h, y))) / (2 * h)
    gy = (np.asarray(terrain.height(x, y + h)) - np.asarray(terrain.height(x, y - h))) / (2 * h)
    return gx, gy


def mixed_bumps() -> BumpTerrain:
    """Overlapping bumps and a dip on a raised base."""
    return BumpTerrain([Bump(0.3, -0.2, 0.15, 0.6), Bump(-0.5, 0.4, -0.08, 0.5),
                        Bump(0.9, 0.8, 0.12, 0.7), Bump(0.6, -0.1, 0.05, 0.3)], base=0.02)


def scenario_fields(tmp_path: Path, text: str) -> Fields:
    """The [terrain] table of a TOML file, read as a scenario loader would."""
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return Fields(read_toml(path, ScenarioError), path, "", ScenarioError).table("terrain")


# ---------------------------------------------------------------------------------------
# base, flat, bumps: closed forms and derivatives
# ---------------------------------------------------------------------------------------
def test_flat_terrain_values_and_shapes():
    t = FlatTerrain(0.3)
    assert t.height(1.0, -2.0) == 0.3
    assert isinstance(t.height(1.0, -2.0), float)
    assert t.gradient(0.5, 0.5) == (0.0, 0.0)
    np.testing.assert_array_equal(t.normal(0.0, 0.0), [0.0, 0.0, 1.0])
    h = t.height(np.zeros((3, 1)), np.zeros((1, 4)))
    assert h.shape == (3, 4) and np.all(h == 0.3)
    assert t.normal(np.zeros((3, 1)), np.zeros((1, 4))).shape == (3, 4, 3)


def test_every_terrain_satisfies_protocol():
    flat = FlatTerrain()
    grid = GridTerrain.from_terrain(mixed_bumps(), np.linspace(-1, 1, 8), np.linspace(-1, 1, 6))
    for t in (flat, mixed_bumps(), grid, TerrainWithError(flat, 0.01, 0)):
        assert isinstance(t, Terrain)


def test_bump_closed_form_profile():
    b = Bump(1.0, 2.0, 0.15, 0.4)
    t = BumpTerrain([b], base=-0.1)
    assert t.height(1.0, 2.0) == pytest.approx(-0.1 + 0.15, abs=1e-15)
    # d = R/2 -> H (1 - 1/4)^3
    assert t.height(1.0 + 0.2 * math.cos(0.7), 2.0 + 0.2 * math.sin(0.7)) == pytest.approx(
        -0.1 + 0.15 * 0.75**3, abs=1e-15)
    assert t.height(1.4, 2.0) == -0.1
    assert t.height(1.0, 2.0 - 0.41) == -0.1
    assert t.gradient(1.0, 2.0) == (0.0, 0.0)


def test_bump_gradient_matches_finite_differences():
    t = mixed_bumps()
    rng = np.random.default_rng(1)
    x = rng.uniform(-1.2, 1.8, 3000)
    y = rng.uniform(-1.0, 1.6, 3000)
    gx, gy = t.gradient(x, y)
    fx, fy = fd_gradient(t, x, y)
    assert np.max(np.abs(gx - fx)) < FD_TOL
    assert np.max(np.abs(gy - fy)) < FD_TOL
    assert np.max(np.abs(gx)) > 0.1  # the sample does hit the slopes


@settings(max_examples=60, deadline=None)
@given(cx=st.floats(-2, 2), cy=st.floats(-2, 2), H=st.floats(-0.2, 0.2),
       R=st.floats(0.1, 1.0), rho=st.floats(0.0, 1.3), phi=st.floats(0, 2 * math.pi))
def test_bump_gradient_fd_hypothesis(cx, cy, H, R, rho, phi):
    t = BumpTerrain([Bump(cx, cy, H, R)])
    x, y = cx + rho * R * math.cos(phi), cy + rho * R * math.sin(phi)
    gx, gy = t.gradient(x, y)
    fx, fy = fd_gradient(t, np.array(x), np.array(y))
    assert abs(gx - fx) < FD_TOL and abs(gy - fy) < FD_TOL


def test_normals_unit_upward_and_consistent_with_gradient():
    t = mixed_bumps()
    rng = np.random.default_rng(2)
    x = rng.uniform(-1.2, 1.8, 500)
    y = rng.uniform(-1.0, 1.6, 500)
    n = t.normal(x, y)
    assert n.shape == (500, 3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-14)
    assert np.all(n[:, 2] > 0)
    gx, gy = t.gradient(x, y)
    np.testing.assert_allclose(-n[:, 0] / n[:, 2], gx, atol=1e-13)
    np.testing.assert_allclose(-n[:, 1] / n[:, 2], gy, atol=1e-13)
    # The normal is orthogonal to the surface tangents (1, 0, gx) and (0, 1, gy).
    np.testing.assert_allclose(n[:, 0] + n[:, 2] * gx, 0.0, atol=1e-14)
    np.testing.assert_allclose(n[:, 1] + n[:, 2] * gy, 0.0, atol=1e-14)
    assert t.normal(0.2, 0.1).shape == (3,)


def test_broadcasting_shapes():
    t = mixed_bumps()
    x = np.linspace(-1, 1, 4)[:, None]
    y = np.linspace(-1, 1, 5)[None, :]
    assert t.height(x, y).shape == (4, 5)
    gx, gy = t.gradient(x, y)
    assert gx.shape == gy.shape == (4, 5)
    assert t.normal(x, y).shape == (4, 5, 3)
    np.testing.assert_allclose(t.height(x, y)[2, 3], t.height(float(x[2, 0]), float(y[0, 3])),
                               atol=1e-15)


def test_bump_support_compact_and_smooth_across_boundary():
    """h = H(1-s^2)^3: outside exactly flat; inside, at d = R - delta,
    |grad h| ~ 24 H delta^2 / R^3 and h'' ~ 48 H delta / R^3: both -> 0 (C2)."""
    H, R = 0.12, 0.5
    t = BumpTerrain([Bump(0.0, 0.0, H, R)])
    phi = 0.9
    u = np.array([math.cos(phi), math.sin(phi)])
    for d in (R, R + 1e-9, R + 0.01, 2 * R):
        p = d * u
        assert t.height(*p) == 0.0
        assert t.gradient(*p) == (0.0, 0.0)
    for delta in (1e-3, 1e-4):
        p = (R - delta) * u
        g = np.hypot(*t.gradient(*p))
        assert g == pytest.approx(24 * H * delta**2 / R**3, rel=5 * delta / R)
        # Radial second derivative by central differences of the analytic gradient.
        e = 1e-7
        gp = np.dot(t.gradient(*((R - delta + e) * u)), u)
        gm = np.dot(t.gradient(*((R - delta - e) * u)), u)
        assert (gp - gm) / (2 * e) == pytest.approx(48 * H * delta / R**3, rel=1e-2)


def test_bump_max_slope_constant():
    b = Bump(0.0, 0.0, -0.18, 0.35)
    t = BumpTerrain([b])
    d = np.linspace(0, 0.35, 200001)
    gx, gy = t.gradient(d, np.zeros_like(d))
    assert np.max(np.hypot(gx, gy)) == pytest.approx(b.max_slope, rel=1e-9)
    assert BUMP_SLOPE_FACTOR == pytest.approx(1.7173, abs=1e-4)
    assert d[np.argmax(np.abs(gx))] == pytest.approx(0.35 / math.sqrt(5), abs=1e-5)


def test_bump_rejects_bad_values():
    with pytest.raises(TerrainError, match="radius"):
        Bump(0.0, 0.0, 0.1, 0.0)
    with pytest.raises(TerrainError, match="height"):
        Bump(0.0, 0.0, float("nan"), 0.2)
    with pytest.raises(TerrainError, match="base"):
        BumpTerrain([], base=float("inf"))


def test_large_input_is_chunked_consistently():
    t = mixed_bumps()
    x = np.linspace(-1.5, 1.5, 700)[:, None] * np.ones((1, 700))
    y = np.linspace(-1.5, 1.5, 700)[None, :] * np.ones((700, 1))
    h = t.height(x, y)  # 490000 points x 4 bumps: two chunks
    assert h[123, 456] == t.height(float(x[123, 456]), float(y[123, 456]))
    assert h[-1, -1] == t.height(1.5, 1.5)


# ---------------------------------------------------------------------------------------
# zones, generate: keep-flat zones and random bump fields
# ---------------------------------------------------------------------------------------
GEN = dict(region=(-3.0, 3.0, -2.0, 2.0), n_bumps=15, max_height=0.2, min_height=0.05,
           radius_range=(0.15, 0.4), dip_fraction=0.3, min_gap=0.05, base=0.1,
           keep_flat=[(0.0, 0.0, 0.8), FlatDisc(2.5, 1.5, 0.5)])


def test_generate_bumps_deterministic_from_seed():
    a = generate_bumps(7, **GEN)
    b = generate_bumps(7, **GEN)
    c = generate_bumps(8, **GEN)
    assert a.bumps == b.bumps
    assert a.bumps != c.bumps
    assert len(a.bumps) == 15
    assert any(bp.height < 0 for bp in a.bumps) and any(bp.height > 0 for bp in a.bumps)


def test_generate_bumps_respects_heights_region_gaps_and_flat_zones():
    t = generate_bumps(3, **GEN)
    for bp in t.bumps:
        assert 0.05 <= abs(bp.height) <= 0.2
        assert 0.15 <= bp.radius <= 0.4
        assert -3 <= bp.x <= 3 and -2 <= bp.y <= 2
    for i, p in enumerate(t.bumps):
        for q in t.bumps[i + 1:]:
            assert math.hypot(p.x - q.x, p.y - q.y) >= p.radius + q.radius + 0.05
    X, Y = np.meshgrid(np.linspace(-3.5, 3.5, 351), np.linspace(-2.5, 2.5, 251))
    H = t.height(X, Y)
    assert np.max(np.abs(H - 0.1)) <= 0.2
    assert np.max(np.abs(H - 0.1)) > 0.1  # the bound is reached closely, not trivially
    for cx, cy, r in ((0.0, 0.0, 0.8), (2.5, 1.5, 0.5)):
        inside = np.hypot(X - cx, Y - cy) <= r
        assert inside.sum() > 100
        assert np.all(H[inside] == 0.1)
        gx, gy = t.gradient(X[inside], Y[inside])
        assert np.all(gx == 0) and np.all(gy == 0)


def test_generate_bumps_max_slope():
    t = generate_bumps(5, region=(0, 4, 0, 4), n_bumps=20, max_height=0.2,
                       radius_range=(0.15, 0.6), max_slope=0.5)
    assert len(t.bumps) == 20
    assert max(b.max_slope for b in t.bumps) <= 0.5 + 1e-12
    X, Y = np.meshgrid(np.linspace(-0.6, 4.6, 400), np.linspace(-0.6, 4.6, 400))
    gx, gy = t.gradient(X, Y)
    assert np.max(np.hypot(gx, gy)) <= 0.5 + 1e-12


def test_generate_bumps_errors_name_the_argument():
    with pytest.raises(TerrainError, match="generate_bumps: n_bumps: placed only"):
        generate_bumps(0, region=(0, 1, 0, 1), n_bumps=30, max_height=0.1,
                       radius_range=(0.3, 0.4), max_tries=500)
    bad = [("max_height", dict(max_height=0.25)), ("radius_range", dict(radius_range=(0.4, 0.2))),
           ("region", dict(region=(1, 0, 0, 1))), ("min_height", dict(min_height=0.3)),
           ("dip_fraction", dict(dip_fraction=1.5)), ("keep_flat[0]", dict(keep_flat=[(0, 0)])),
           ("n_bumps", dict(n_bumps=-1)), ("max_slope", dict(max_slope=0.0))]
    for field, override in bad:
        kw = dict(GEN, **override)
        with pytest.raises(TerrainError) as exc:
            generate_bumps(1, **kw)
        assert exc.value.field == field and exc.value.source == "generate_bumps"
    with pytest.raises(TerrainError, match="seed"):
        generate_bumps(-1, **GEN)


def test_generators_report_through_the_callers_error_builder():
    def errors(name, message, value):
        return TerrainError(message, "my.toml", f"table.{name}", value)

    with pytest.raises(TerrainError) as exc:
        generate_bumps(1, **dict(GEN, min_gap=-1.0), errors=errors)
    assert (exc.value.source, exc.value.field, exc.value.value) == ("my.toml", "table.min_gap",
                                                                    -1.0)
    with pytest.raises(TerrainError) as exc:
        annulus_bumps(0, **dict(PAPER_ANNULUS, angles=[(0.0, 0.05)], max_tries=300),
                      errors=errors)
    assert (exc.value.source, exc.value.field) == ("my.toml", "table.n_bumps")


def test_flat_annulus_distance_against_brute_force():
    zone = FlatAnnulus((0.5, -0.3), 1.0, 1.6, 0.4, 2.6)
    rho, phi = np.meshgrid(np.linspace(1.0, 1.6, 301), np.linspace(0.4, 2.6, 1101))
    px = 0.5 + (rho * np.cos(phi)).ravel()
    py = -0.3 + (rho * np.sin(phi)).ravel()
    rng = np.random.default_rng(4)
    for _ in range(200):
        qx, qy = rng.uniform(-2.5, 3.5), rng.uniform(-2.5, 2.5)
        brute = np.min(np.hypot(px - qx, py - qy))
        d = zone.distance(qx, qy)
        inside = (1.0 <= math.hypot(qx - 0.5, qy + 0.3) <= 1.6
                  and zone.contains_angle(math.atan2(qy + 0.3, qx - 0.5)))
        assert d == pytest.approx(0.0 if inside else brute, abs=3e-3)
    ring = FlatAnnulus((0.0, 0.0), 1.0, 2.0)
    assert ring.distance(0.5, 0.0) == pytest.approx(0.5)
    assert ring.distance(0.0, -2.5) == pytest.approx(0.5)
    assert ring.distance(1.5, 0.0) == 0.0
    with pytest.raises(TerrainError, match="r_out"):
        FlatAnnulus((0.0, 0.0), 2.0, 1.0)


PAPER_ANNULUS = dict(center=(0.0, 0.0), r_in=2.5 - 0.6, r_out=2.5 + 0.6,
                     angles=[(0.3, 1.5), (2.4, 3.3), (5.6, 7.0)], n_bumps=14, max_height=0.2,
                     radius_range=(0.15, 0.35), min_height=0.05)


def _in_sectors(phi: np.ndarray, sectors) -> np.ndarray:
    return np.any([(phi - s) % (2 * np.pi) <= (e - s) for s, e in sectors], axis=0)


def test_annulus_bumps_sectors_bumpy_complement_flat():
    t = annulus_bumps(11, **PAPER_ANNULUS)
    assert t.bumps == annulus_bumps(11, **PAPER_ANNULUS).bumps
    assert t.bumps != annulus_bumps(12, **PAPER_ANNULUS).bumps
    assert len(t.bumps) == 14
    sectors = PAPER_ANNULUS["angles"]
    for b in t.bumps:
        assert 1.9 <= math.hypot(b.x, b.y) <= 3.1
        assert _in_sectors(np.array([math.atan2(b.y, b.x)]), sectors)[0]
        assert 0.05 <= b.height <= 0.2
    # the wrapped sector (5.6, 7.0) straddles angle 0 and does receive bumps there
    assert any(abs(math.atan2(b.y, b.x)) < 0.7 for b in t.bumps)
    rho, phi = np.meshgrid(np.linspace(1.9, 3.1, 121), np.linspace(-np.pi, np.pi, 3601))
    X, Y = rho * np.cos(phi), rho * np.sin(phi)
    H = t.height(X, Y)
    flat = ~_in_sectors(phi, sectors)
    assert flat.sum() > 10000
    assert np.all(H[flat] == 0.0)
    assert np.max(np.abs(H[~flat])) > 0.1
    # every sector has some bumps
    for s, e in sectors:
        assert np.max(np.abs(H[_in_sectors(phi, [(s, e)])])) > 0.0


def test_annulus_bumps_errors():
    with pytest.raises(TerrainError) as exc:
        annulus_bumps(0, **dict(PAPER_ANNULUS, angles=[(1.0, 0.5)]))
    assert exc.value.field == "angles[0]"
    with pytest.raises(TerrainError) as exc:
        annulus_bumps(0, **dict(PAPER_ANNULUS, r_out=1.0))
    assert exc.value.field == "r_out"
    with pytest.raises(TerrainError) as exc:
        annulus_bumps(0, **dict(PAPER_ANNULUS, angles=[(0.0, 0.05)], max_tries=300))
    assert exc.value.field == "n_bumps"


# ---------------------------------------------------------------------------------------
# track_bumps: bumps on the wheel tracks, placed by construction
# ---------------------------------------------------------------------------------------
SCENARIOS = Path(__file__).parent.parent / "benchmarks" / "scenarios"
PAPER_TRACKS = dict(center=(0.0, 0.0), track_radii=(2.05507684, 2.94492316),
                    angles=[(math.radians(a), math.radians(b))
                            for a, b in ((300, 355), (95, 150), (195, 240))],
                    n_bumps=4, max_height=0.2, radius_range=(0.30, 0.40), min_height=0.16,
                    lateral_tolerance=0.02, min_gap=0.04, max_slope=0.9)


def paper_circle_terrain(seed: int) -> BumpTerrain:
    """paper_circle's [terrain] table with its seed replaced."""
    path = SCENARIOS / "paper_circle.toml"
    data = read_toml(path, ScenarioError)
    data["terrain"]["seed"] = seed
    f = Fields(data, path, "", ScenarioError).table("terrain")
    terrain = terrain_from_config(f, path.parent)
    assert isinstance(terrain, BumpTerrain)
    return terrain


def check_track_bumps(t: BumpTerrain, radii, sectors, n_bumps: int, tol: float, gap: float,
                      heights: tuple[float, float]) -> None:
    """Each bump on a track within ``tol``, n_bumps per track, inside its sector's wedge,
    no two supports within ``gap``, heights in range, flat outside the sectors."""
    on = [min(range(len(radii)), key=lambda k: abs(math.hypot(b.x, b.y) - radii[k]))
          for b in t.bumps]
    assert [on.count(k) for k in range(len(radii))] == [n_bumps] * len(radii)
    for b, k in zip(t.bumps, on):
        rho, phi = math.hypot(b.x, b.y), math.atan2(b.y, b.x)
        assert abs(rho - radii[k]) <= tol + 1e-12
        assert heights[0] <= b.height <= heights[1]
        inside = [(s, e) for s, e in sectors if (phi - s) % (2 * math.pi) <= e - s]
        assert inside, "bump centre outside the sectors"
        s, e = inside[0]
        to_edges = ((phi - s) % (2 * math.pi), (e - phi) % (2 * math.pi))
        if e - s < 2 * math.pi:   # a full ring has no edges
            assert all(rho * math.sin(min(a, math.pi / 2)) >= b.radius - 1e-12
                       for a in to_edges)
    for i, p in enumerate(t.bumps):
        for q in t.bumps[i + 1:]:
            assert math.hypot(p.x - q.x, p.y - q.y) >= p.radius + q.radius + gap - 1e-12


@pytest.mark.parametrize("seed", range(50))
def test_paper_circle_bumps_lie_on_the_tracks_for_every_seed(seed):
    t = paper_circle_terrain(seed)
    radii = PAPER_TRACKS["track_radii"]
    check_track_bumps(t, radii, PAPER_TRACKS["angles"], 4, 0.02, 0.04, (0.16, 0.2))
    # along each track circle the ground reaches >= 15 cm (the wheels meet the bumps)
    phi = np.linspace(0.0, 2 * np.pi, 36001)
    for r in radii:
        assert np.max(t.height(r * np.cos(phi), r * np.sin(phi))) >= 0.15
    assert np.max(np.abs(t.height(*np.meshgrid(np.linspace(-3.6, 3.6, 181),
                                               np.linspace(-3.6, 3.6, 181))))) <= 0.2


def test_paper_circle_track_radii_are_the_runners_wheel_circles():
    from hybrid_qp.sim.runner import Simulation, load_formulation, load_scenario

    sim = Simulation(load_scenario("paper_circle"), load_formulation("paper_pinv"))
    r, b = sim.scenario.path.radius, sim.track_width
    assert PAPER_TRACKS["track_radii"] == pytest.approx((r - b / 2, r + b / 2), abs=1e-8)
    assert sim.scenario.terrain.true.bumps == paper_circle_terrain(4).bumps


def test_seed_sweep_scenarios_are_paper_circle_with_another_seed():
    """benchmarks/scenarios/seeds/ (make_seed_scenarios.py) differ from paper_circle only in
    the name and the terrain seed, and bench_seeds runs each with both formulations."""
    from hybrid_qp.bench.config import load_bench

    ref = read_toml(SCENARIOS / "paper_circle.toml", ScenarioError)
    del ref["name"], ref["terrain"]["seed"]
    files = sorted((SCENARIOS / "seeds").glob("*.toml"))
    seeds = []
    for path in files:
        data = read_toml(path, ScenarioError)
        seeds.append(data["terrain"].pop("seed"))
        assert data.pop("name") == f"paper_circle_s{seeds[-1]:02d}" == path.stem
        assert data == ref
    assert len(set(seeds)) >= 10
    runs = load_bench(Path(__file__).parent.parent / "benchmarks" / "bench_seeds.toml").runs()
    assert sorted((r.scenario, r.formulation) for r in runs) == sorted(
        (p.stem, f) for p in files for f in ("paper_pinv", "qp_qpsolvers_daqp"))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_track_bumps_place_for_any_seed(seed):
    t = track_bumps(seed, **PAPER_TRACKS)
    check_track_bumps(t, PAPER_TRACKS["track_radii"], PAPER_TRACKS["angles"], 4, 0.02, 0.04,
                      (0.16, 0.2))
    assert max(b.max_slope for b in t.bumps) <= 0.9 + 1e-12
    assert t.bumps == track_bumps(seed, **PAPER_TRACKS).bumps


def test_track_bumps_full_ring_and_wrapped_sector():
    # the inner ring holds floor(2 pi / (2 asin(0.84 / (2 x 2.035)))) = 15 bumps of R = 0.40
    ring = dict(PAPER_TRACKS, angles=[(0.0, 2 * math.pi)], n_bumps=15, max_slope=None)
    for seed in range(20):
        check_track_bumps(track_bumps(seed, **ring), ring["track_radii"], ring["angles"], 15,
                          0.02, 0.04, (0.16, 0.2))
    with pytest.raises(TerrainError, match="n_bumps: at most 15 bumps"):
        track_bumps(0, **dict(ring, n_bumps=16))
    # a sector across 0 rad is one arc: 0 rad is no edge (split there, each half of 17 deg
    # would be narrower than the 2 x 11.3 deg of edge margins a 0.40 m bump needs)
    for angles in ([(-0.3, 0.3)], [(2 * math.pi - 0.3, 2 * math.pi + 0.3)]):
        wrap = dict(PAPER_TRACKS, angles=angles, n_bumps=1)
        for seed in range(10):
            check_track_bumps(track_bumps(seed, **wrap), wrap["track_radii"], angles, 1, 0.02,
                              0.04, (0.16, 0.2))


TRACK_ERRORS = [
    ("n_bumps", dict(n_bumps=6), "at most 5 bumps of radius up to 0.4 m"),
    ("track_radii", dict(track_radii=(2.0, 2.5)), "need 0.88 m"),
    ("radius_range", dict(track_radii=(0.35,), lateral_tolerance=0.0), "do not fit on the track"),
    ("max_slope", dict(max_slope=0.3), "needs a radius >= 0.9159 m"),
    ("lateral_tolerance", dict(lateral_tolerance=3.0), "smallest track radius"),
    ("track_radii", dict(track_radii=()), "non-empty list"),
    ("min_height", dict(min_height=0.25), "max_height"),
    ("angles[0]", dict(angles=[(1.0, 0.5)]), "start < end"),
]


@pytest.mark.parametrize("field,override,message", TRACK_ERRORS)
def test_track_bumps_infeasible_names_the_parameter(field, override, message):
    with pytest.raises(TerrainError) as exc:
        track_bumps(0, **dict(PAPER_TRACKS, **override))
    assert (exc.value.source, exc.value.field) == ("track_bumps", field)
    assert message in str(exc.value)


# ---------------------------------------------------------------------------------------
# error: the planner's map error
# ---------------------------------------------------------------------------------------
def test_terrain_with_error_bounded_smooth_deterministic():
    true = mixed_bumps()
    m = TerrainWithError(true, 0.03, seed=5, wavelength=0.8, n_modes=4)
    X, Y = np.meshgrid(np.linspace(-20, 20, 801), np.linspace(-20, 20, 801))
    e = m.error(X, Y)
    assert np.max(np.abs(e)) <= 0.03
    assert np.max(np.abs(e)) > 0.02
    # RMS of a sum of n plane waves of amplitude A/n: A / sqrt(2 n)
    assert np.sqrt(np.mean(e**2)) == pytest.approx(0.03 / math.sqrt(8), rel=0.1)
    np.testing.assert_allclose(m.height(X[:5, :5], Y[:5, :5]),
                               true.height(X[:5, :5], Y[:5, :5]) + e[:5, :5], atol=1e-15)
    np.testing.assert_array_equal(TerrainWithError(true, 0.03, seed=5, wavelength=0.8).error(
        X[:3, :3], Y[:3, :3]), e[:3, :3])
    assert not np.allclose(TerrainWithError(true, 0.03, seed=6, wavelength=0.8).error(
        X[:3, :3], Y[:3, :3]), e[:3, :3])
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-1, 1.5, 500), rng.uniform(-1, 1.5, 500)
    gx, gy = m.gradient(x, y)
    fx, fy = fd_gradient(m, x, y)
    assert np.max(np.abs(gx - fx)) < FD_TOL and np.max(np.abs(gy - fy)) < FD_TOL
    zero = TerrainWithError(true, 0.0, seed=1)
    np.testing.assert_array_equal(zero.height(x, y), true.height(x, y))
    with pytest.raises(TerrainError, match="error_amplitude"):
        TerrainWithError(true, -0.01, seed=1)


# ---------------------------------------------------------------------------------------
# grid: interpolation and the three file formats
# ---------------------------------------------------------------------------------------
def _bump_grid(step: float) -> tuple[BumpTerrain, GridTerrain]:
    t = mixed_bumps()
    xs = np.arange(-1.5, 1.5 + 1e-9, step)
    ys = np.arange(-1.2, 1.6 + 1e-9, step)
    return t, GridTerrain.from_terrain(t, xs, ys)


def test_grid_interpolates_bump_terrain():
    """Bicubic spline of the bump terrain on a 2 cm grid.

    Measured max errors: 6.3e-6 m (height) and 9.2e-4 (slope) at 2 cm, 4.2e-5 m and 2.9e-3
    at 4 cm; asserted: 1.5e-5 m and 2e-3 at 2 cm, height error falling more than 4 times
    and slope error more than 2.5 times when the spacing halves (the triweight profile is
    only C2 at the bump edges, which caps the slope convergence near h^2 there).
    """
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1.4, 1.4, 20000), rng.uniform(-1.1, 1.5, 20000)
    errs = []
    for step in (0.04, 0.02):
        t, g = _bump_grid(step)
        eh = np.max(np.abs(g.height(x, y) - t.height(x, y)))
        gx, gy = g.gradient(x, y)
        tx, ty = t.gradient(x, y)
        errs.append((eh, max(np.max(np.abs(gx - tx)), np.max(np.abs(gy - ty)))))
    assert errs[1][0] < 1.5e-5 and errs[1][1] < 2e-3
    assert errs[0][0] / errs[1][0] > 4 and errs[0][1] / errs[1][1] > 2.5
    # exact at the nodes
    np.testing.assert_allclose(g.height(g.xs[None, :], g.ys[:, None]), g.Z, atol=1e-13)


def test_grid_gradient_matches_finite_differences_and_normals():
    _, g = _bump_grid(0.05)
    rng = np.random.default_rng(6)
    x, y = rng.uniform(-1.45, 1.45, 2000), rng.uniform(-1.15, 1.55, 2000)
    gx, gy = g.gradient(x, y)
    fx, fy = fd_gradient(g, x, y)
    assert np.max(np.abs(gx - fx)) < FD_TOL and np.max(np.abs(gy - fy)) < FD_TOL
    n = g.normal(x, y)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(-n[:, 0] / n[:, 2], gx, atol=1e-13)


def test_grid_clamps_outside():
    _, g = _bump_grid(0.05)
    xmin, xmax, ymin, ymax = g.bounds
    y = np.linspace(ymin, ymax, 7)
    np.testing.assert_allclose(g.height(xmax + 3.0, y), g.height(xmax, y), atol=0)
    np.testing.assert_allclose(g.height(xmin - 0.1, y), g.height(xmin, y), atol=0)
    gx, gy = g.gradient(xmax + 1.0, y)
    np.testing.assert_array_equal(gx, 0.0)
    np.testing.assert_allclose(gy, g.gradient(xmax, y)[1], atol=0)
    assert g.height(xmax + 1, ymax + 1) == g.height(xmax, ymax)
    assert g.gradient(xmin - 1, ymin - 1) == (0.0, 0.0)


@pytest.mark.parametrize("suffix", [".npz", ".npy", ".csv"])
def test_grid_round_trip(tmp_path, suffix):
    _, g = _bump_grid(0.1)
    path = tmp_path / f"grid{suffix}"
    g.save(path)
    xs, ys, Z = read_grid(path)
    np.testing.assert_array_equal(xs, g.xs)
    np.testing.assert_array_equal(ys, g.ys)
    np.testing.assert_array_equal(Z, g.Z)
    g2 = load_grid(path)
    rng = np.random.default_rng(7)
    x, y = rng.uniform(-1.5, 1.5, 100), rng.uniform(-1.2, 1.6, 100)
    np.testing.assert_array_equal(g2.height(x, y), g.height(x, y))
    assert g2.source == str(path)


def test_csv_layout_is_bordered_and_commented(tmp_path):
    path = tmp_path / "hand.csv"
    path.write_text("# x axis in the first row\n"
                    "0, 0, 1, 2, 3\n"
                    "\n"
                    "10, 0.0, 0.1, 0.2, 0.3  # y = 10\n"
                    "11, 1.0, 1.1, 1.2, 1.3\n"
                    "12, 2.0, 2.1, 2.2, 2.3\n"
                    "13, 3.0, 3.1, 3.2, 3.3\n")
    g = load_grid(path)
    np.testing.assert_array_equal(g.xs, [0, 1, 2, 3])
    np.testing.assert_array_equal(g.ys, [10, 11, 12, 13])
    assert g.height(2.0, 11.0) == pytest.approx(1.2, abs=1e-13)
    # Z = y - 10 + x / 10 is bilinear, so the cubic spline reproduces it exactly
    assert g.height(1.5, 12.25) == pytest.approx(2.4, abs=1e-13)
    assert g.gradient(1.5, 12.25) == pytest.approx((0.1, 1.0), abs=1e-12)


BAD_FILES = {
    "nan_height.csv": ("heights", "contains NaN"),
    "inf_height.npy": ("heights", "contains inf"),
    "nan_axis.npz": ("xs", "contains NaN at index 2"),
    "wrong_shape.npz": ("Z", "wrong shape"),
    "one_dim.npy": (None, "wrong shape"),
    "too_few_points.csv": ("x axis (first row)", "too few points: 3"),
    "non_monotonic.csv": ("x axis (first row)", "not monotonic"),
    "repeated_axis.npy": ("y axis (first column)", "repeated value 0.2"),
    "empty.csv": (None, "empty file"),
    "comments_only.csv": (None, "empty file (no data rows)"),
    "empty.npy": (None, "empty file"),
    "garbage.npy": (None, "not a valid .npy file"),
    "ragged.csv": (None, "line 4 has 6 values"),
    "text_value.csv": (None, "'abc' is not a number"),
    "latin1.csv": (None, "cannot read file"),
    "missing_array.npz": (None, "missing array 'Z'"),
    "extra_array.npz": (None, "unknown array(s) z"),
    "strings.npy": (None, "non-numeric data"),
    "truncated.npz": (None, "not a valid .npz file"),
    "npz_as_npy.npz": (None, "not a valid .npz file"),
    "grid.txt": (None, "unknown grid format '.txt'"),
}


def test_every_bad_file_is_covered():
    on_disk = {p.name for p in BAD_DIR.iterdir() if p.suffix != ".py" and p.is_file()}
    assert on_disk == set(BAD_FILES)


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_grid_file_raises_terrain_error(name):
    field, problem = BAD_FILES[name]
    path = BAD_DIR / name
    with pytest.raises(TerrainError) as exc:
        load_grid(path)
    assert exc.value.source == str(path)
    assert exc.value.field == field
    assert problem in str(exc.value)
    assert str(exc.value).startswith(str(path))


def test_missing_and_directory_grid_files(tmp_path):
    with pytest.raises(TerrainError, match="file not found"):
        load_grid(tmp_path / "nope.csv")
    d = tmp_path / "dir.npy"
    d.mkdir()
    with pytest.raises(TerrainError, match="cannot read file"):
        load_grid(d)


def test_grid_constructor_validates_arrays():
    xs, ys = np.linspace(0, 1, 5), np.linspace(0, 1, 4)
    with pytest.raises(TerrainError, match="wrong shape"):
        GridTerrain(xs, ys, np.zeros((5, 4)))
    with pytest.raises(TerrainError, match="repeated value"):
        GridTerrain(np.array([0, 1, 1, 2, 3.0]), ys, np.zeros((4, 5)))
    with pytest.raises(TerrainError, match="too few points: 3"):
        GridTerrain(xs, ys[:3], np.zeros((3, 5)))
    with pytest.raises(TerrainError, match="unknown grid format"):
        save_grid("out.bin", xs, ys, np.zeros((4, 5)))


# ---------------------------------------------------------------------------------------
# config, bump_tables: [terrain] tables
# ---------------------------------------------------------------------------------------
def test_config_flat_and_explicit_bumps(tmp_path):
    t = terrain_from_config(scenario_fields(tmp_path, '[terrain]\nkind = "flat"\nbase = 0.2\n'),
                            tmp_path)
    assert isinstance(t, FlatTerrain) and t.height(3.0, 4.0) == 0.2
    f = scenario_fields(tmp_path, """
[terrain]
kind = "bumps"
base = 0.01
[[terrain.bumps]]
x = 1.0
y = 2.0
height = 0.1
radius = 0.3
[[terrain.bumps]]
x = -1.0
y = 0.0
height = -0.05
radius = 0.2
""")
    t = terrain_from_config(f, tmp_path)
    assert t.bumps == (Bump(1.0, 2.0, 0.1, 0.3), Bump(-1.0, 0.0, -0.05, 0.2))
    assert t.height(1.0, 2.0) == pytest.approx(0.11)


def test_config_generated_bumps_match_function(tmp_path):
    f = scenario_fields(tmp_path, """
[terrain]
kind = "bumps"
seed = 4
region = [-3.0, 3.0, -2.0, 2.0]
n_bumps = 10
max_height = 0.2
min_height = 0.05
radius_range = [0.15, 0.4]
dip_fraction = 0.3
min_gap = 0.05
base = 0.1
keep_flat = [[0.0, 0.0, 0.8], [2.5, 1.5, 0.5]]
keep_flat_annuli = [[0.0, 0.0, 1.0, 1.2, 0.0, 6.283185307179586]]
""")
    t = terrain_from_config(f, tmp_path)
    ref = generate_bumps(4, **dict(GEN, n_bumps=10, keep_flat=[
        (0.0, 0.0, 0.8), (2.5, 1.5, 0.5), FlatAnnulus((0.0, 0.0), 1.0, 1.2, 0.0, 2 * math.pi)]))
    assert t.bumps == ref.bumps


def test_config_annulus_bumps_degrees(tmp_path):
    f = scenario_fields(tmp_path, """
[terrain]
kind = "annulus_bumps"
angle_unit = "deg"
seed = 11
center = [0.0, 0.0]
r_in = 1.9
r_out = 3.1
sectors = [[20.0, 80.0], [140.0, 190.0], [320.0, 400.0]]
n_bumps = 14
max_height = 0.2
min_height = 0.05
radius_range = [0.15, 0.35]
""")
    t = terrain_from_config(f, tmp_path)
    ref = annulus_bumps(11, (0.0, 0.0), 1.9, 3.1,
                        [(math.radians(a), math.radians(b)) for a, b in
                         ((20, 80), (140, 190), (320, 400))],
                        14, 0.2, (0.15, 0.35), min_height=0.05)
    assert t.bumps == ref.bumps


def test_config_track_bumps_match_function():
    t = paper_circle_terrain(4)
    ref = track_bumps(4, **PAPER_TRACKS)
    np.testing.assert_allclose([[b.x, b.y, b.height, b.radius] for b in t.bumps],
                               [[b.x, b.y, b.height, b.radius] for b in ref.bumps], atol=1e-12)


def test_config_grid_relative_to_base_dir(tmp_path):
    _, g = _bump_grid(0.1)
    (tmp_path / "maps").mkdir()
    g.save(tmp_path / "maps" / "field.npz")
    f = scenario_fields(tmp_path, '[terrain]\nkind = "grid"\nfile = "maps/field.npz"\n')
    t = terrain_from_config(f, tmp_path)
    assert isinstance(t, GridTerrain)
    assert t.height(0.3, 0.2) == g.height(0.3, 0.2)


def test_config_map_error(tmp_path):
    f = scenario_fields(tmp_path, """
[terrain]
kind = "flat"
[terrain.map_error]
amplitude = 0.02
seed = 3
wavelength = 0.5
""")
    maps = terrain_maps_from_config(f, tmp_path)
    assert isinstance(maps.true, FlatTerrain)
    assert isinstance(maps.planned, TerrainWithError)
    assert maps.planned.true_terrain is maps.true
    assert maps.planned.error(0.3, 0.4) == TerrainWithError(maps.true, 0.02, 3,
                                                            wavelength=0.5).error(0.3, 0.4)
    assert isinstance(terrain_from_config(f, tmp_path), FlatTerrain)
    f = scenario_fields(tmp_path, '[terrain]\nkind = "flat"\nmap_error = 0.01\n')
    maps = terrain_maps_from_config(f, tmp_path)
    assert maps.planned.error_amplitude == 0.01
    f = scenario_fields(tmp_path, '[terrain]\nkind = "flat"\n')
    maps = terrain_maps_from_config(f, tmp_path)
    assert maps.planned is maps.true


CONFIG_ERRORS = [
    ('kind = "hills"', "terrain.kind", "unknown value 'hills'"),
    ('kind = "flat"\nbse = 0.1', "terrain.bse", "unknown field"),
    ('kind = "bumps"\nseed = 1\nregion = [0, 1, 0, 1]\nn_bumps = 2\nmax_height = 0.3\n'
     'radius_range = [0.1, 0.2]', "terrain.max_height", "must be <= 0.2"),
    ('kind = "bumps"\nseed = 1\nregion = [0, 1, 0, 1]\nn_bumps = 2\nmax_height = 0.1\n'
     'radius_range = [0.3, 0.2]', "terrain.radius_range", "r_min <= r_max"),
    ('kind = "bumps"\nseed = 1\nregion = [0, 1, 0, 1]\nn_bumps = 50\nmax_height = 0.1\n'
     'radius_range = [0.2, 0.3]\nmax_tries = 200', "terrain.n_bumps", "placed only"),
    ('kind = "bumps"\nseed = 1\nregion = [0, 1, 0, 1]\nn_bumps = 2\nmax_height = 0.1\n'
     'radius_range = [0.1, 0.2]\nkeep_flat = [[0, 0]]', "terrain.keep_flat", "3 matrix"),
    ('kind = "annulus_bumps"\nseed = 1\nr_in = 2\nr_out = 3\nsectors = [[1.0, 0.5]]\n'
     'n_bumps = 2\nmax_height = 0.1\nradius_range = [0.1, 0.2]', "terrain.sectors[0]",
     "start < end"),
    ('kind = "annulus_bumps"\nseed = 1\nr_in = 2\nr_out = 1.5\nsectors = [[0.0, 1.0]]\n'
     'n_bumps = 2\nmax_height = 0.1\nradius_range = [0.1, 0.2]', "terrain.r_out", "> r_in"),
    ('kind = "bumps"\nseed = 1\nregion = [0, 1, 0, 1]\nn_bumps = 2\nmax_height = 0.1\n'
     'radius_range = [0.1, 0.2]\nkeep_flat_annuli = [[0, 0, 2, 1, 0, 1]]',
     "terrain.keep_flat_annuli[0]", "r_in < r_out"),
    ('kind = "track_bumps"\nseed = 1\ntrack_radii = [2.0, 3.0]\nsectors = [[0.0, 0.5]]\n'
     'n_bumps = 2\nmax_height = 0.2\nradius_range = [0.3, 0.4]', "terrain.n_bumps",
     "at most 1 bumps"),
    ('kind = "track_bumps"\nseed = 1\ntrack_radii = [2.0, 3.0]\nsectors = [[0.0, 1.5]]\n'
     'n_bumps = 1\nmax_height = 0.2\nradius_range = [0.3, 0.6]', "terrain.track_radii",
     "need 1.2 m"),
    ('kind = "track_bumps"\nseed = 1\ntrack_radii = [2.0, 3.0]\nsectors = [[0.0, 1.5]]\n'
     'n_bumps = 1\nmax_height = 0.2\nradius_range = [0.3, 0.4]\nradii = 2',
     "terrain.radii", "unknown field"),
    ('kind = "grid"\nfile = "missing.csv"', "terrain.file", "missing.csv: file not found"),
    ('kind = "flat"\n[terrain.map_error]\namplitude = -1', "terrain.map_error.amplitude",
     "must be >= 0"),
    ('kind = "flat"\n[terrain.map_error]\namplitude = 0.01\nwavelen = 2',
     "terrain.map_error.wavelen", "unknown field"),
]


@pytest.mark.parametrize("body,field,message", CONFIG_ERRORS)
def test_config_errors_name_file_and_field(tmp_path, body, field, message):
    f = scenario_fields(tmp_path, "[terrain]\n" + body + "\n")
    with pytest.raises(TerrainError) as exc:
        terrain_from_config(f, tmp_path)
    assert exc.value.field == field
    assert exc.value.source == str(tmp_path / "scenario.toml")
    assert message in str(exc.value)


def test_config_bad_grid_file_names_both_files(tmp_path):
    f = scenario_fields(tmp_path, f'[terrain]\nkind = "grid"\nfile = "{BAD_DIR / "ragged.csv"}"\n')
    with pytest.raises(TerrainError) as exc:
        terrain_from_config(f, tmp_path)
    msg = str(exc.value)
    assert msg.startswith(str(tmp_path / "scenario.toml") + ": terrain.file: ")
    assert "ragged.csv: cannot parse CSV: line 4 has 6 values" in msg


# ---------------------------------------------------------------------------------------
# registry: a terrain kind registered from outside the package
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Ramp(TerrainBase):
    """A kind that only this test module knows: the plane ``z = slope * x``."""

    slope: float

    def height(self, x, y) -> FloatOrArray:
        xa, _, scalar = as_xy(x, y)
        return as_output(self.slope * xa, scalar)

    def gradient(self, x, y) -> tuple[FloatOrArray, FloatOrArray]:
        xa, _, scalar = as_xy(x, y)
        return as_output(np.full(xa.shape, self.slope), scalar), as_output(0.0 * xa, scalar)


def ramp_from_table(table: TerrainTable) -> Ramp:
    return Ramp(table.fields.float("slope", min=-0.5, max=0.5))


@pytest.fixture
def ramp_kind():
    """``kind = "test_ramp"`` registered for one test."""
    register_terrain("test_ramp", ramp_from_table)
    yield "test_ramp"
    del TERRAIN_FACTORIES["test_ramp"]


def test_registered_kind_is_built_from_a_scenario_table(ramp_kind, tmp_path):
    source = tmp_path / "ramp.toml"
    scenario = parse_scenario({"duration": 1.0, "terrain": {"kind": ramp_kind, "slope": 0.1,
                                                            "map_error": 0.01}}, source)
    ramp = scenario.terrain.true
    assert ramp == Ramp(0.1)
    assert ramp.height(2.0, -3.0) == pytest.approx(0.2)
    np.testing.assert_allclose(ramp.normal(0.0, 0.0), np.array([-0.1, 0.0, 1.0]) / math.hypot(
        0.1, 1.0), atol=1e-15)
    # the parser's own keys still apply to a registered kind
    assert isinstance(scenario.terrain.planned, TerrainWithError)
    assert scenario.terrain.planned.true_terrain is ramp
    # the kind's keys are validated, and unread keys rejected, as for a shipped kind
    for terrain, field, message in (({"slope": 0.9}, "terrain.slope", "must be <= 0.5"),
                                    ({"slope": 0.1, "tilt": 1}, "terrain.tilt", "unknown field")):
        with pytest.raises(TerrainError) as exc:
            parse_scenario({"duration": 1.0, "terrain": {"kind": ramp_kind, **terrain}}, source)
        assert (exc.value.source, exc.value.field) == (str(source), field)
        assert message in str(exc.value)


def test_unknown_kind_lists_the_registered_kinds(ramp_kind, tmp_path):
    f = scenario_fields(tmp_path, '[terrain]\nkind = "hills"\n')
    with pytest.raises(TerrainError) as exc:
        terrain_from_config(f, tmp_path)
    assert exc.value.field == "terrain.kind"
    assert str(exc.value).endswith("terrain.kind: unknown value 'hills'; expected one of: "
                                   "flat, bumps, annulus_bumps, grid, track_bumps, test_ramp")


def test_register_terrain_refuses_a_taken_or_empty_kind(ramp_kind):
    shipped = TERRAIN_FACTORIES["flat"]
    for kind in ("flat", ramp_kind):
        with pytest.raises(TerrainError, match=f"terrain kind '{kind}' is already registered"):
            register_terrain(kind, ramp_from_table)
    assert TERRAIN_FACTORIES["flat"] is shipped
    with pytest.raises(TerrainError, match="register_terrain: kind: expected a non-empty"):
        register_terrain("", ramp_from_table)

    def steeper(table: TerrainTable) -> Ramp:
        return Ramp(2 * table.fields.float("slope"))

    register_terrain(ramp_kind, steeper, replace=True)
    assert TERRAIN_FACTORIES[ramp_kind] is steeper


def _local_fields() -> list[BumpTerrain]:
    """Bump fields for the float views: few bumps (sums in order), many bumps spread out and
    many bumps overlapping (pairwise sums: a view only where at most two are near)."""
    rng = np.random.default_rng(7)
    few = BumpTerrain([Bump(0.1, 0.0, 0.08, 0.3), Bump(0.35, 0.1, -0.05, 0.25),
                       Bump(0.2, 0.25, 0.12, 0.4)], base=0.03)
    spread = BumpTerrain([Bump(float(x), float(y), float(h), 0.3) for x, y, h in
                          zip(np.arange(10) * 0.9, rng.uniform(-0.2, 0.2, 10),
                              rng.uniform(-0.2, 0.2, 10))])
    dense = BumpTerrain([Bump(float(x), float(y), 0.1, 0.3) for x, y in
                         rng.uniform(-0.8, 0.8, (12, 2))], base=-0.01)
    return [few, spread, dense]


@pytest.mark.parametrize("terrain,min_views", [*zip(_local_fields(), (200, 150, 20)),
                                               (FlatTerrain(0.2), 200)],
                         ids=["few", "spread", "dense", "flat"])
def test_local_view_rounds_as_the_arrays(terrain, min_views):
    """TerrainBase.local: gradients and heights near each point bit for bit equal to the
    array methods (the plant's disc fixed point relies on it); None only where a pairwise
    sum could round differently."""
    rng = np.random.default_rng(3)
    views = 0
    for _ in range(200):
        k = int(rng.integers(1, 6))
        x = rng.uniform(-0.6, 9.0, k) if isinstance(terrain, BumpTerrain) \
            and len(terrain.bumps) == 10 else rng.uniform(-0.7, 0.7, k)
        y = rng.uniform(-0.5, 0.5, k)
        reach = rng.uniform(0.0, 0.2, k)
        local = terrain.local(x, y, reach)
        if local is None:
            continue
        views += 1
        ang = rng.uniform(0.0, 2.0 * math.pi, k)
        rad = reach * rng.uniform(0.0, 1.0, k)
        px, py = x + rad * np.cos(ang), y + rad * np.sin(ang)
        gx, gy = terrain.gradient(px, py)
        for j in range(k):
            assert local.gradient(j, float(px[j]), float(py[j])) == (gx[j], gy[j])
        pts = np.stack([px, py], axis=1).tolist()
        assert local.heights(pts) == terrain.height(px, py).tolist()
    assert views >= min_views
