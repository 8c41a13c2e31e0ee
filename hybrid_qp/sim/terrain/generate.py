"""Random bump fields: non-overlapping triweight bumps placed by rejection sampling.

Two generators, deterministic from a seed (``numpy.random.default_rng``):
:func:`generate_bumps` (centres uniform in a rectangle of W's xy plane) and
:func:`annulus_bumps` (centres uniform in area over angular sectors of an annulus, the rest of
the annulus flat). Both keep every bump support out of the keep-flat zones
(:mod:`hybrid_qp.sim.terrain.zones`) and out of every other bump, so ``|h - base| <=
max_height`` holds everywhere. :func:`bump_sizes` validates the size arguments that every
bump generator shares (:mod:`~hybrid_qp.sim.terrain.track_bumps` too). Lengths [m], angles
[rad] (polar angles about the annulus centre, counter-clockwise from +x).

Bad arguments raise :class:`~hybrid_qp.exceptions.TerrainError` naming the function and the
argument; a caller that reads the arguments from a file passes ``errors`` (an
:data:`~hybrid_qp.sim.terrain.checks.ArgErrorBuilder`) to name its own fields instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybrid_qp.sim.terrain.bumps import (
    BUMP_SLOPE_FACTOR,
    MAX_BUMP_HEIGHT,
    MAX_BUMP_RADIUS,
    MIN_BUMP_RADIUS,
    Bump,
    BumpTerrain,
)
from hybrid_qp.sim.terrain.checks import ArgErrorBuilder, arg_error, check_seed, is_real
from hybrid_qp.sim.terrain.zones import FlatAnnulus, FlatZone, flat_zones

__all__ = ["MAX_N_BUMPS", "BumpSizes", "annulus_bumps", "bump_sizes", "generate_bumps",
           "merge_sectors"]

MAX_N_BUMPS = 1000
"""Most bumps a generator places (rejection sampling costs O(n_bumps^2) tries)."""


@dataclass(frozen=True)
class BumpSizes:
    """Validated size arguments of a bump generator (lengths [m]; ``max_slope`` [m/m]).

    Attributes:
        n_bumps: Number of bumps, in ``[0, MAX_N_BUMPS]``.
        max_height: Largest bump magnitude, in ``(0, MAX_BUMP_HEIGHT]``.
        min_height: Smallest bump magnitude, in ``[0, max_height]``.
        radius_range: (r_min, r_max) support radii, within ``[MIN_BUMP_RADIUS,
            MAX_BUMP_RADIUS]``.
        min_gap: Extra clearance between bump supports (>= 0).
        base: Height of the flat parts.
        max_slope: Optional bound on every bump's steepest slope (> 0).
    """

    n_bumps: int
    max_height: float
    min_height: float
    radius_range: tuple[float, float]
    min_gap: float
    base: float
    max_slope: float | None


def bump_sizes(err: ArgErrorBuilder, n_bumps: Any, max_height: Any, radius_range: Any,
               min_height: Any, min_gap: Any, base: Any, max_slope: Any) -> BumpSizes:
    """The validated bump-size arguments shared by the generators (errors built by ``err``)."""
    if not isinstance(n_bumps, (int, np.integer)) or isinstance(n_bumps, bool) or n_bumps < 0:
        raise err("n_bumps", f"expected a non-negative integer, got {n_bumps!r}", n_bumps)
    if n_bumps > MAX_N_BUMPS:
        raise err("n_bumps", f"must be <= {MAX_N_BUMPS}, got {n_bumps!r}", n_bumps)
    for name, v in (("max_height", max_height), ("min_height", min_height),
                    ("min_gap", min_gap), ("base", base)):
        if not is_real(v):
            raise err(name, f"expected a finite number, got {v!r}", v)
    if not 0.0 < max_height <= MAX_BUMP_HEIGHT:
        raise err("max_height", f"must be in (0, {MAX_BUMP_HEIGHT}] m, got {max_height!r}",
                  max_height)
    if not 0.0 <= min_height <= max_height:
        raise err("min_height", f"must be in [0, max_height = {max_height}] m, got "
                  f"{min_height!r}", min_height)
    if min_gap < 0.0:
        raise err("min_gap", f"must be >= 0, got {min_gap!r}", min_gap)
    rr = tuple(radius_range) if isinstance(radius_range, (tuple, list, np.ndarray)) else ()
    if len(rr) != 2 or not all(is_real(v) for v in rr) or not 0.0 < rr[0] <= rr[1]:
        raise err("radius_range", "expected (r_min, r_max) with 0 < r_min <= r_max, got "
                  f"{radius_range!r}", radius_range)
    if not MIN_BUMP_RADIUS <= rr[0] <= rr[1] <= MAX_BUMP_RADIUS:
        raise err("radius_range", f"radii must be in [{MIN_BUMP_RADIUS}, {MAX_BUMP_RADIUS}] "
                  f"m, got {radius_range!r}", radius_range)
    if max_slope is not None and (not is_real(max_slope) or max_slope <= 0.0):
        raise err("max_slope", f"expected a finite number > 0, got {max_slope!r}", max_slope)
    return BumpSizes(int(n_bumps), float(max_height), float(min_height),
                     (float(rr[0]), float(rr[1])), float(min_gap), float(base),
                     None if max_slope is None else float(max_slope))


def _sampling_args(err: ArgErrorBuilder, dip_fraction: Any, max_tries: Any,
                   n_bumps: int) -> tuple[float, int]:
    """The validated ``(dip_fraction, max_tries)`` of rejection sampling."""
    if not is_real(dip_fraction):
        raise err("dip_fraction", f"expected a finite number, got {dip_fraction!r}",
                  dip_fraction)
    if not 0.0 <= dip_fraction <= 1.0:
        raise err("dip_fraction", f"must be in [0, 1], got {dip_fraction!r}", dip_fraction)
    if max_tries is None:
        max_tries = 1000 + 200 * int(n_bumps)
    if not isinstance(max_tries, (int, np.integer)) or isinstance(max_tries, bool) \
            or max_tries < 1:
        raise err("max_tries", f"expected a positive integer, got {max_tries!r}", max_tries)
    return float(dip_fraction), int(max_tries)


def _place_bumps(rng: np.random.Generator, spec: BumpSizes, dip_fraction: float,
                 max_tries: int,
                 sample_centre: Callable[[np.random.Generator], tuple[float, float]],
                 zones: Sequence[FlatZone], err: ArgErrorBuilder) -> BumpTerrain:
    """Rejection sampling of non-overlapping bumps that keep out of the flat zones.

    Bumps never overlap (centre distance >= R_i + R_j + min_gap), so every point is under
    at most one bump and ``|h - base| <= max_height`` holds everywhere. With ``max_slope``
    the magnitude is drawn from ``[min_height, min(max_height, max_slope R / 1.717)]`` and a
    radius for which that interval is empty is rejected.
    """
    bumps: list[Bump] = []
    tries = 0
    rmin, rmax = spec.radius_range
    while len(bumps) < spec.n_bumps:
        if tries >= max_tries:
            raise err("n_bumps", f"placed only {len(bumps)} of {spec.n_bumps} bumps in "
                      f"{max_tries} tries: the region is too small for the radii, or "
                      "the flat zones/min_gap leave too little room", spec.n_bumps)
        tries += 1
        r = float(rng.uniform(rmin, rmax))
        cx, cy = sample_centre(rng)
        if any(z.distance(cx, cy) < r for z in zones):
            continue
        if any(math.hypot(cx - b.x, cy - b.y) < r + b.radius + spec.min_gap for b in bumps):
            continue
        top = spec.max_height
        if spec.max_slope is not None:
            top = min(top, spec.max_slope * r / BUMP_SLOPE_FACTOR)
            if top < spec.min_height:
                continue
        mag = float(rng.uniform(spec.min_height, top))
        sign = -1.0 if rng.random() < dip_fraction else 1.0
        bumps.append(Bump(cx, cy, sign * mag, r))
    return BumpTerrain(bumps, spec.base)


def generate_bumps(seed: int, *, region: Sequence[float], n_bumps: int, max_height: float,
                   radius_range: Sequence[float], min_height: float = 0.0,
                   dip_fraction: float = 0.0, keep_flat: Sequence[Any] = (),
                   min_gap: float = 0.0, base: float = 0.0, max_tries: int | None = None,
                   max_slope: float | None = None,
                   errors: ArgErrorBuilder | None = None) -> BumpTerrain:
    """Random non-overlapping bumps in a rectangle, deterministic from ``seed``.

    Centres are uniform in ``region``, radii uniform in ``radius_range``, peak magnitudes
    uniform in ``[min_height, max_height]``, each a dip with probability ``dip_fraction``.
    A candidate is rejected when its support (radius R) meets a flat zone or another bump.

    Args:
        seed: Seed of ``numpy.random.default_rng``.
        region: (xmin, xmax, ymin, ymax) [m] where bump centres lie.
        n_bumps: Number of bumps.
        max_height: Largest bump magnitude [m], ``0 < max_height <= 0.20``.
        radius_range: (r_min, r_max) support radii [m].
        min_height: Smallest bump magnitude [m].
        dip_fraction: Probability that a bump is a dip (negative height).
        keep_flat: Zones that stay exactly at ``base``: ``(x, y, r)`` discs,
            :class:`FlatDisc` or :class:`FlatAnnulus`.
        min_gap: Extra clearance between bump supports [m].
        base: Height of the flat parts [m].
        max_tries: Candidate budget (default ``1000 + 200 n_bumps``).
        max_slope: Optional bound on every bump's steepest slope [m/m] (see
            :attr:`Bump.max_slope`); caps the magnitude of small-radius bumps.
        errors: Builds the error for a bad argument (default: naming ``generate_bumps``).

    Returns:
        The terrain, with ``|h - base| <= max_height`` everywhere.

    Raises:
        TerrainError: on a bad argument or when the bumps do not fit in ``max_tries``.
    """
    err = errors or arg_error("generate_bumps")
    seed = check_seed(seed, err)
    reg = tuple(region) if isinstance(region, (tuple, list, np.ndarray)) else ()
    if (len(reg) != 4 or not all(is_real(v) for v in reg) or not reg[0] < reg[1]
            or not reg[2] < reg[3]):
        raise err("region", "expected (xmin, xmax, ymin, ymax) with xmin < xmax and "
                  f"ymin < ymax, got {region!r}", region)
    spec = bump_sizes(err, n_bumps, max_height, radius_range, min_height, min_gap, base,
                      max_slope)
    dip, tries = _sampling_args(err, dip_fraction, max_tries, spec.n_bumps)
    zones = flat_zones(keep_flat, err)
    x0, x1, y0, y1 = (float(v) for v in reg)

    def sample(rng: np.random.Generator) -> tuple[float, float]:
        return float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))

    return _place_bumps(np.random.default_rng(seed), spec, dip, tries, sample, zones, err)


def merge_sectors(angles: Any, err: ArgErrorBuilder) -> list[tuple[float, float]]:
    """Sectors as disjoint sorted intervals of [0, 2 pi]."""
    if not isinstance(angles, (list, tuple, np.ndarray)) or len(angles) == 0:
        raise err("angles", f"expected a non-empty list of (start, end) sectors, got "
                  f"{angles!r}", angles)
    pieces: list[tuple[float, float]] = []
    for k, sec in enumerate(angles):
        ok = (isinstance(sec, (list, tuple, np.ndarray)) and len(sec) == 2
              and all(is_real(v) for v in sec))
        if not ok or not 0.0 < sec[1] - sec[0] <= math.tau + 1e-12:
            raise err(f"angles[{k}]", "expected (start, end) [rad] with start < end <= "
                      f"start + 2 pi, got {sec!r}", sec)
        s = float(sec[0]) % math.tau
        e = s + min(float(sec[1]) - float(sec[0]), math.tau)
        if e > math.tau:
            pieces += [(s, math.tau), (0.0, e - math.tau)]
        else:
            pieces.append((s, e))
    pieces.sort()
    merged = [pieces[0]]
    for s, e in pieces[1:]:
        if s <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], e))
        else:
            merged.append((s, e))
    return merged


def annulus_bumps(seed: int, center: Sequence[float], r_in: float, r_out: float,
                  angles: Sequence[Sequence[float]], n_bumps: int, max_height: float,
                  radius_range: Sequence[float], *, min_height: float = 0.0,
                  dip_fraction: float = 0.0, keep_flat: Sequence[Any] = (),
                  min_gap: float = 0.0, base: float = 0.0, max_tries: int | None = None,
                  max_slope: float | None = None,
                  errors: ArgErrorBuilder | None = None) -> BumpTerrain:
    """Bump fields in angular sectors of an annulus, flat elsewhere in the annulus.

    Bump centres are uniform (in area) over the given sectors of the annulus
    ``r_in <= |p - center| <= r_out``; a bump's support may reach past ``r_in``/``r_out``
    but never into the annulus' complementary sectors (which stay exactly at ``base``),
    into a ``keep_flat`` zone or into another bump. Deterministic from ``seed``.

    Args:
        seed: Seed of ``numpy.random.default_rng``.
        center: (x, y) of the annulus [m].
        r_in: Inner radius [m].
        r_out: Outer radius [m].
        angles: (start, end) sectors [rad], polar angles about ``center`` counter-clockwise
            from +x, ``start < end <= start + 2 pi``; may wrap past 2 pi and overlap.
        n_bumps: Number of bumps.
        max_height: Largest bump magnitude [m], ``0 < max_height <= 0.20``.
        radius_range: (r_min, r_max) support radii [m].
        min_height: Smallest bump magnitude [m].
        dip_fraction: Probability that a bump is a dip.
        keep_flat: Extra flat zones (as in :func:`generate_bumps`).
        min_gap: Extra clearance between bump supports [m].
        base: Height of the flat parts [m].
        max_tries: Candidate budget (default ``1000 + 200 n_bumps``).
        max_slope: Optional bound on every bump's steepest slope [m/m].
        errors: Builds the error for a bad argument (default: naming ``annulus_bumps``).

    Returns:
        The terrain, with ``|h - base| <= max_height`` everywhere.

    Raises:
        TerrainError: on a bad argument or when the bumps do not fit in ``max_tries``.
    """
    err = errors or arg_error("annulus_bumps")
    seed = check_seed(seed, err)
    c = tuple(center) if isinstance(center, (tuple, list, np.ndarray)) else ()
    if len(c) != 2 or not all(is_real(v) for v in c):
        raise err("center", f"expected (x, y) [m], got {center!r}", center)
    if not is_real(r_in) or r_in < 0.0:
        raise err("r_in", f"expected a finite number >= 0, got {r_in!r}", r_in)
    if not is_real(r_out) or r_out <= r_in:
        raise err("r_out", f"expected a finite number > r_in = {r_in}, got {r_out!r}", r_out)
    spec = bump_sizes(err, n_bumps, max_height, radius_range, min_height, min_gap, base,
                      max_slope)
    dip, tries = _sampling_args(err, dip_fraction, max_tries, spec.n_bumps)
    sectors = merge_sectors(angles, err)
    cx, cy = float(c[0]), float(c[1])
    r_in, r_out = float(r_in), float(r_out)
    # The complementary sectors of the annulus stay flat.
    zones: list[FlatZone] = flat_zones(keep_flat, err)
    edges = [0.0] + [v for sec in sectors for v in sec] + [math.tau]
    for a, b in zip(edges[0::2], edges[1::2]):
        if b - a > 1e-12:
            zones.append(FlatAnnulus((cx, cy), r_in, r_out, a, b))
    widths = np.array([e - s for s, e in sectors])
    prob = widths / widths.sum()

    def sample(rng: np.random.Generator) -> tuple[float, float]:
        k = int(rng.choice(len(sectors), p=prob))
        phi = float(rng.uniform(*sectors[k]))
        rho = math.sqrt(float(rng.uniform(r_in**2, r_out**2)))  # uniform in area
        return cx + rho * math.cos(phi), cy + rho * math.sin(phi)

    return _place_bumps(np.random.default_rng(seed), spec, dip, tries, sample, zones, err)

