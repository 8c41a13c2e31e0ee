"""The ``[terrain]`` tables of the bump kinds ``"bumps"``, ``"annulus_bumps"``, ``"track_bumps"``.

Keys (lengths [m]; angles in the table's unit, converted with ``TerrainTable.angle_scale``)
and their ranges (``E = MAX_TERRAIN_EXTENT = 1e4`` m, ``H = MAX_TERRAIN_HEIGHT = 10`` m):

* ``kind = "bumps"``, explicit: ``[[terrain.bumps]]`` tables with ``x, y`` in [-E, E],
  ``height`` in [-MAX_BUMP_HEIGHT, MAX_BUMP_HEIGHT] = [-0.2, 0.2], ``radius`` in
  [MIN_BUMP_RADIUS, MAX_BUMP_RADIUS] = [1e-3, 1e3]; ``base`` in [-H, H].
* ``kind = "bumps"``, generated (:func:`~hybrid_qp.sim.terrain.generate.generate_bumps`):
  ``seed`` [0, 2^32 - 1], ``region = [xmin, xmax, ymin, ymax]`` in [-E, E], ``n_bumps``
  [0, MAX_N_BUMPS = 1000], ``max_height`` (0, 0.2], ``radius_range = [rmin, rmax]`` in
  [1e-3, 1e3], optional ``min_height`` [0, 0.2], ``dip_fraction`` [0, 1], ``min_gap``
  [0, E], ``base`` [-H, H], ``max_tries`` [1, MAX_BUMP_TRIES = 1e6], ``max_slope``
  (0, MAX_SLOPE = 100], ``keep_flat = [[x, y, r], ...]``, ``keep_flat_annuli = [[cx, cy,
  r_in, r_out, start, end], ...]`` (a full ring: ``start = 0, end = 2 pi``), every entry
  in [-E, E].
* ``kind = "annulus_bumps"`` (:func:`~hybrid_qp.sim.terrain.generate.annulus_bumps`):
  ``seed``, ``center`` (default [0, 0]) in [-E, E], ``r_in`` [0, E], ``r_out`` (0, E],
  ``sectors = [[start, end], ...]`` (entries within two turns of 0) and the generated-bump
  keys above except ``region``.
* ``kind = "track_bumps"`` (:func:`~hybrid_qp.sim.terrain.track_bumps.track_bumps`):
  ``seed``, ``center`` (default [0, 0]) in [-E, E], ``track_radii = [r, ...]`` in (0, E],
  ``sectors``, ``n_bumps`` (on each track), ``max_height``, ``radius_range`` as above,
  optional ``min_height``, ``lateral_tolerance`` [0, E] (default 0), ``min_gap``, ``base``,
  ``max_slope`` as above.

A generator's argument error is reported as the table field behind the argument.
"""

from __future__ import annotations

import math
from typing import Any

from hybrid_qp.config import MAX_SEED, Fields
from hybrid_qp.exceptions import ConfigError, TerrainError
from hybrid_qp.sim.terrain.base import MAX_TERRAIN_EXTENT, MAX_TERRAIN_HEIGHT
from hybrid_qp.sim.terrain.bumps import (
    MAX_BUMP_HEIGHT,
    MAX_BUMP_RADIUS,
    MIN_BUMP_RADIUS,
    Bump,
    BumpTerrain,
)
from hybrid_qp.sim.terrain.checks import ArgErrorBuilder
from hybrid_qp.sim.terrain.generate import MAX_N_BUMPS, annulus_bumps, generate_bumps
from hybrid_qp.sim.terrain.registry import TerrainTable
from hybrid_qp.sim.terrain.track_bumps import track_bumps
from hybrid_qp.sim.terrain.zones import FlatAnnulus

__all__ = ["MAX_BUMP_TRIES", "MAX_SLOPE", "annulus_bumps_from_table", "bumps_from_table",
           "track_bumps_from_table"]

MAX_BUMP_TRIES = 10**6
"""Largest ``max_tries`` a ``[terrain]`` table may ask for (bounds the generation time)."""
MAX_SLOPE = 100.0
"""Largest ``max_slope`` [m/m] (89.4 deg)."""
_E, _H = MAX_TERRAIN_EXTENT, MAX_TERRAIN_HEIGHT


def _field_error(f: Fields, rename: dict[str, str] | None = None) -> ArgErrorBuilder:
    """Error builder that blames the TOML field behind a generator argument."""
    rename = rename or {}

    def build(name: str, message: str, value: Any) -> ConfigError:
        head, sep, tail = name.partition("[")
        return f.fail(rename.get(head, head) + sep + tail, message, value)
    return build


def _rows(f: Fields, key: str, width: int, bound: float = _E) -> list[list[float]]:
    """An optional list of rows of ``width`` numbers in [-bound, bound] (empty when absent)."""
    raw = f.data.get(key, [])
    if not isinstance(raw, list):
        raise f.fail(key, f"expected a list of rows of {width} numbers, got {raw!r}", raw)
    return f.matrix(key, (len(raw), width), default=[], min=-bound, max=bound)


def _sectors(f: Fields, scale: float) -> list[list[float]]:
    """``sectors`` rows checked in the file's own unit, returned in [rad]."""
    full = 360.0 if scale != 1.0 else 2.0 * math.pi   # one turn, in the table's unit
    rows = _rows(f, "sectors", 2, 2.0 * full)
    for k, (a, b) in enumerate(rows):
        if not 0.0 < b - a <= full * (1.0 + 1e-12):
            raise f.fail(f"sectors[{k}]", f"expected [start, end] with start < end <= "
                         f"start + {full:g}, got {[a, b]!r}", [a, b])
    return [[a * scale, b * scale] for a, b in rows]


def _bump_args(f: Fields, scale: float) -> dict[str, Any]:
    """The generator keyword arguments read from the table (all but the placement)."""
    zones: list[Any] = [tuple(r) for r in _rows(f, "keep_flat", 3)]
    for k, r in enumerate(_rows(f, "keep_flat_annuli", 6)):
        try:
            zones.append(FlatAnnulus((r[0], r[1]), r[2], r[3], r[4] * scale, r[5] * scale))
        except TerrainError as exc:
            raise f.fail(f"keep_flat_annuli[{k}]", f"{exc.field}: must describe [cx, cy, "
                         "r_in, r_out, start, end] with 0 <= r_in < r_out and start < end <= "
                         "start + one turn", r) from None
    return dict(
        n_bumps=f.int("n_bumps", min=0, max=MAX_N_BUMPS),
        max_height=f.float("max_height", min=0.0, strict_min=True, max=MAX_BUMP_HEIGHT),
        radius_range=f.vector("radius_range", length=2, min=MIN_BUMP_RADIUS,
                              max=MAX_BUMP_RADIUS, unit="m"),
        min_height=f.float("min_height", 0.0, min=0.0, max=MAX_BUMP_HEIGHT, unit="m"),
        dip_fraction=f.float("dip_fraction", 0.0, min=0.0, max=1.0),
        keep_flat=zones,
        min_gap=f.float("min_gap", 0.0, min=0.0, max=_E, unit="m"),
        base=f.float("base", 0.0, min=-_H, max=_H, unit="m"),
        max_tries=f.int("max_tries", min=1, max=MAX_BUMP_TRIES) if f.has("max_tries")
        else None,
        max_slope=(f.float("max_slope", min=0.0, strict_min=True, max=MAX_SLOPE)
                   if f.has("max_slope") else None),
    )


def bumps_from_table(table: TerrainTable) -> BumpTerrain:
    """The ``kind = "bumps"`` terrain: explicit ``[[terrain.bumps]]``, else generated."""
    f = table.fields
    if f.has("bumps"):
        bumps = []
        for bf in f.tables("bumps"):
            bumps.append(Bump(bf.float("x", min=-_E, max=_E, unit="m"),
                              bf.float("y", min=-_E, max=_E, unit="m"),
                              bf.float("height", min=-MAX_BUMP_HEIGHT, max=MAX_BUMP_HEIGHT,
                                       unit="m"),
                              bf.float("radius", min=MIN_BUMP_RADIUS, max=MAX_BUMP_RADIUS,
                                       unit="m")))
            bf.check_unknown()
        return BumpTerrain(bumps, f.float("base", 0.0, min=-_H, max=_H, unit="m"))
    seed = f.int("seed", min=0, max=MAX_SEED)
    region = f.vector("region", length=4, min=-_E, max=_E, unit="m")
    return generate_bumps(seed, region=region, errors=_field_error(f),
                          **_bump_args(f, table.angle_scale))


def annulus_bumps_from_table(table: TerrainTable) -> BumpTerrain:
    """The ``kind = "annulus_bumps"`` terrain: bumps in sectors of an annulus."""
    f = table.fields
    seed = f.int("seed", min=0, max=MAX_SEED)
    center = f.vector("center", [0.0, 0.0], length=2, min=-_E, max=_E, unit="m")
    r_in = f.float("r_in", min=0.0, max=_E, unit="m")
    r_out = f.float("r_out", min=0.0, strict_min=True, max=_E, unit="m")
    sectors = _sectors(f, table.angle_scale)
    return annulus_bumps(seed, center, r_in, r_out, sectors,
                         errors=_field_error(f, {"angles": "sectors"}),
                         **_bump_args(f, table.angle_scale))


def track_bumps_from_table(table: TerrainTable) -> BumpTerrain:
    """The ``kind = "track_bumps"`` terrain: bumps on the wheel track circles, in sectors."""
    f = table.fields
    seed = f.int("seed", min=0, max=MAX_SEED)
    center = f.vector("center", [0.0, 0.0], length=2, min=-_E, max=_E, unit="m")
    radii = f.vector("track_radii", min=0.0, max=_E, unit="m")
    sectors = _sectors(f, table.angle_scale)
    return track_bumps(
        seed, center, radii, sectors, errors=_field_error(f, {"angles": "sectors"}),
        n_bumps=f.int("n_bumps", min=0, max=MAX_N_BUMPS),
        max_height=f.float("max_height", min=0.0, strict_min=True, max=MAX_BUMP_HEIGHT),
        radius_range=f.vector("radius_range", length=2, min=MIN_BUMP_RADIUS,
                              max=MAX_BUMP_RADIUS, unit="m"),
        min_height=f.float("min_height", 0.0, min=0.0, max=MAX_BUMP_HEIGHT, unit="m"),
        lateral_tolerance=f.float("lateral_tolerance", 0.0, min=0.0, max=_E, unit="m"),
        min_gap=f.float("min_gap", 0.0, min=0.0, max=_E, unit="m"),
        base=f.float("base", 0.0, min=-_H, max=_H, unit="m"),
        max_slope=(f.float("max_slope", min=0.0, strict_min=True, max=MAX_SLOPE)
                   if f.has("max_slope") else None))
