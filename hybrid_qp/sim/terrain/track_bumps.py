"""Bumps on wheel tracks: triweight bumps centred on given circles, placed by construction.

The wheels of a robot following a circle of radius ``r`` run on the two track circles
``r -/+ b/2`` (:meth:`hybrid_qp.sim.path.CirclePath.side_radius`). :func:`track_bumps`
puts ``n_bumps`` bumps on each track circle, centred within ``lateral_tolerance`` of it, at
polar angles inside the given sectors; the ground is at ``base`` wherever no bump is. Every
bump support lies inside its sector's wedge (between the sector's two edge rays), so the
ground outside the sectors is flat, and no two supports overlap (centre distance >= ``R_i +
R_j + min_gap``), so ``|h - base| <= max_height`` everywhere.

Placement is a construction, not rejection sampling: for each track, the bumps are dealt to
the sectors (each sector holds at most as many bumps of the largest radius as fit in it),
their radii and heights are drawn, and their angles are the sorted uniform draws of the
spare angle added to the minimum spacings (a uniform sample of the admissible
arrangements). Hence placement succeeds for every seed whenever the arguments are
feasible, and infeasible arguments raise :class:`~hybrid_qp.exceptions.TerrainError` naming
the argument that cannot be met. Deterministic from the seed (``numpy.random.default_rng``).
Lengths [m], angles [rad] (polar angles about ``center``, counter-clockwise from +x).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybrid_qp.sim.terrain.bumps import BUMP_SLOPE_FACTOR, Bump, BumpTerrain
from hybrid_qp.sim.terrain.checks import ArgErrorBuilder, arg_error, check_seed, is_real
from hybrid_qp.sim.terrain.generate import MAX_N_BUMPS, bump_sizes, merge_sectors

__all__ = ["track_bumps", "track_sectors"]


def track_sectors(angles: Any, err: ArgErrorBuilder) -> list[tuple[float, float]]:
    """Sectors as disjoint sorted arcs ``(start, end)`` [rad], ``0 <= start < 2 pi``.

    Unlike :func:`~hybrid_qp.sim.terrain.generate.merge_sectors` an arc that wraps past
    2 pi stays one arc (``end`` may exceed 2 pi), so 0 rad is not an edge; the full circle
    is ``[(0, 2 pi)]``.
    """
    arcs = merge_sectors(angles, err)
    if len(arcs) > 1 and arcs[0][0] == 0.0 and arcs[-1][1] >= math.tau:
        arcs = arcs[1:-1] + [(arcs[-1][0], arcs[0][1] + math.tau)]
    return arcs


@dataclass(frozen=True)
class _Track:
    """One track circle: its radius, the radius of its bump centres nearest the centre
    (``rho0 = radius - lateral_tolerance``) and its sectors' capacities."""

    radius: float
    rho0: float
    capacity: list[int]

    def spacing(self, r_a: float, r_b: float, gap: float) -> float:
        """Smallest angle [rad] between two bump centres of radii ``r_a``, ``r_b`` at
        ``rho >= rho0`` whose supports keep ``gap`` apart (their chord is >= ``r_a + r_b
        + gap``)."""
        return 2.0 * math.asin((r_a + r_b + gap) / (2.0 * self.rho0))

    def margin(self, r: float) -> float:
        """Smallest angle [rad] between a bump centre of radius ``r`` and a sector edge ray
        (its support then stays inside the wedge)."""
        return math.asin(r / self.rho0)


def _capacity(length: float, full: bool, spacing: float, margin: float) -> int:
    """Most bumps, ``spacing`` apart and ``margin`` from the ends, in an arc of ``length``."""
    if full:
        return int(length / spacing + 1e-12)
    spare = length - 2.0 * margin
    return 0 if spare < 0.0 else int(spare / spacing + 1e-12) + 1


def track_bumps(seed: int, center: Sequence[float], track_radii: Sequence[float],
                angles: Sequence[Sequence[float]], n_bumps: int, max_height: float,
                radius_range: Sequence[float], *, min_height: float = 0.0,
                lateral_tolerance: float = 0.0, min_gap: float = 0.0, base: float = 0.0,
                max_slope: float | None = None,
                errors: ArgErrorBuilder | None = None) -> BumpTerrain:
    """``n_bumps`` bumps on each track circle, inside the sectors, flat elsewhere.

    Each bump's centre is at distance ``radius + U(-t, t)`` from ``center`` (``t =
    lateral_tolerance``), its support radius ``R`` uniform in ``radius_range`` (raised to
    ``min_height * BUMP_SLOPE_FACTOR / max_slope`` when ``max_slope`` is given, so that
    ``min_height`` stays reachable), its height uniform in ``[min_height, min(max_height,
    max_slope R / BUMP_SLOPE_FACTOR)]``.

    Args:
        seed: Seed of ``numpy.random.default_rng``.
        center: (x, y) of the track circles [m].
        track_radii: Radii [m] of the track circles, e.g. ``[r - b/2, r + b/2]``.
        angles: (start, end) sectors [rad], ``start < end <= start + 2 pi``; may wrap past
            2 pi and overlap.
        n_bumps: Bumps on each track.
        max_height: Largest bump height [m], ``0 < max_height <= 0.20``.
        radius_range: (r_min, r_max) support radii [m].
        min_height: Smallest bump height [m].
        lateral_tolerance: Largest distance [m] of a bump centre from its track circle.
        min_gap: Extra clearance between bump supports [m].
        base: Height of the flat parts [m].
        max_slope: Optional bound on every bump's steepest slope [m/m].
        errors: Builds the error for a bad argument (default: naming ``track_bumps``).

    Returns:
        The terrain; its bumps are listed track by track, in increasing angle.

    Raises:
        TerrainError: on a bad argument, or naming the argument that cannot be met: the
            tracks too close for the bumps (``track_radii``), a bump too large for its
            track (``radius_range``), ``max_slope`` too small for ``min_height``, or more
            bumps than the sectors hold on a track (``n_bumps``).
    """
    err = errors or arg_error("track_bumps")
    seed = check_seed(seed, err)
    c = tuple(center) if isinstance(center, (tuple, list, np.ndarray)) else ()
    if len(c) != 2 or not all(is_real(v) for v in c):
        raise err("center", f"expected (x, y) [m], got {center!r}", center)
    radii = list(track_radii) if isinstance(track_radii, (tuple, list, np.ndarray)) else []
    if not radii or not all(is_real(v) and v > 0.0 for v in radii):
        raise err("track_radii", f"expected a non-empty list of radii > 0 [m], got "
                  f"{track_radii!r}", track_radii)
    sizes = bump_sizes(err, n_bumps, max_height, radius_range, min_height, min_gap, base,
                       max_slope)
    if sizes.n_bumps * len(radii) > MAX_N_BUMPS:
        raise err("n_bumps", f"n_bumps x tracks must be <= {MAX_N_BUMPS}, got {n_bumps!r} x "
                  f"{len(radii)}", n_bumps)
    if not is_real(lateral_tolerance) or lateral_tolerance < 0.0:
        raise err("lateral_tolerance", f"expected a finite number >= 0, got "
                  f"{lateral_tolerance!r}", lateral_tolerance)
    if lateral_tolerance >= min(radii):
        raise err("lateral_tolerance", f"must be < the smallest track radius {min(radii)} m, "
                  f"got {lateral_tolerance!r}", lateral_tolerance)
    r_lo, r_hi = sizes.radius_range
    if sizes.max_slope is not None:
        r_lo = max(r_lo, sizes.min_height * BUMP_SLOPE_FACTOR / sizes.max_slope)
        if r_lo > r_hi:
            raise err("max_slope", f"a bump of min_height = {min_height} m needs a radius >= "
                      f"{r_lo:.4g} m at this slope, above radius_range's {r_hi} m",
                      max_slope)
    arcs = track_sectors(angles, err)
    tol, gap = float(lateral_tolerance), sizes.min_gap
    radii = sorted(float(v) for v in radii)
    for a, b in zip(radii, radii[1:]):
        if b - a < 2.0 * (r_hi + tol) + gap:
            raise err("track_radii", f"tracks {a} and {b} m are {b - a:.4g} m apart; bumps of "
                      f"radius up to {r_hi} m within lateral_tolerance {tol} m and min_gap "
                      f"{gap} m need {2.0 * (r_hi + tol) + gap:.4g} m", track_radii)
    if r_hi + gap / 2.0 >= radii[0] - tol:
        raise err("radius_range", f"bumps of radius up to {r_hi} m (min_gap {gap} m) do not "
                  f"fit on the track of radius {radii[0]} m within lateral_tolerance {tol} m",
                  radius_range)
    full = len(arcs) == 1 and arcs[0][1] - arcs[0][0] >= math.tau - 1e-12
    tracks = []
    for radius in radii:
        probe = _Track(radius, radius - tol, [])
        cap = [_capacity(e - s, full, probe.spacing(r_hi, r_hi, gap), probe.margin(r_hi))
               for s, e in arcs]
        if sum(cap) < sizes.n_bumps:
            raise err("n_bumps", f"at most {sum(cap)} bumps of radius up to {r_hi} m (min_gap "
                      f"{gap} m) fit in the sectors on the track of radius {radius} m, asked "
                      f"for {n_bumps}", n_bumps)
        tracks.append(_Track(radius, radius - tol, cap))

    rng = np.random.default_rng(seed)
    cx, cy = float(c[0]), float(c[1])
    bumps: list[Bump] = []
    for track in tracks:
        counts = [0] * len(arcs)
        for _ in range(sizes.n_bumps):   # deal each bump to a sector with room left
            room = np.array([cap - n for cap, n in zip(track.capacity, counts)], dtype=float)
            counts[int(rng.choice(len(arcs), p=room / room.sum()))] += 1
        for (start, end), n in zip(arcs, counts):
            if n == 0:
                continue
            R = rng.uniform(r_lo, r_hi, n)
            length = end - start
            steps = [track.spacing(R[i], R[i + 1], gap) for i in range(n - 1)]
            if full:   # a ring: a random origin, and the wrap-around spacing at the end
                start = float(rng.uniform(0.0, math.tau))
                lead, tail = 0.0, track.spacing(R[-1], R[0], gap)
            else:
                lead, tail = track.margin(R[0]), track.margin(R[-1])
            spare = max(length - lead - tail - sum(steps), 0.0)
            phi = start + lead + np.concatenate(([0.0], np.cumsum(steps))) + np.sort(
                rng.uniform(0.0, spare, n))
            rho = track.radius + rng.uniform(-tol, tol, n)
            for k in range(n):
                top = sizes.max_height
                if sizes.max_slope is not None:
                    top = min(top, sizes.max_slope * R[k] / BUMP_SLOPE_FACTOR)
                height = float(rng.uniform(sizes.min_height, top))
                bumps.append(Bump(cx + float(rho[k] * math.cos(phi[k])),
                                  cy + float(rho[k] * math.sin(phi[k])), height, float(R[k])))
    return BumpTerrain(bumps, sizes.base)
