"""A scenario's ``[terrain]`` table -> the true terrain and the controller's map.

:func:`terrain_maps_from_config` reads ``kind`` and looks its factory up in
:data:`~hybrid_qp.sim.terrain.registry.TERRAIN_FACTORIES` (the shipped kinds are registered
below), reads ``angle_unit`` and the optional ``map_error``, and rejects any key left unread.
Angles in the table are in radians unless it says ``angle_unit = "deg"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from hybrid_qp.config import MAX_SEED, Fields
from hybrid_qp.exceptions import TerrainError
from hybrid_qp.sim.terrain.base import MAX_TERRAIN_EXTENT, Terrain
from hybrid_qp.sim.terrain.bump_tables import (
    annulus_bumps_from_table,
    bumps_from_table,
    track_bumps_from_table,
)
from hybrid_qp.sim.terrain.error import MAX_MAP_ERROR_MODES, TerrainWithError
from hybrid_qp.sim.terrain.flat import flat_from_table
from hybrid_qp.sim.terrain.grid import grid_from_table
from hybrid_qp.sim.terrain.registry import TERRAIN_FACTORIES, TerrainTable, register_terrain

__all__ = ["MAX_MAP_ERROR", "TerrainMaps", "terrain_from_config", "terrain_maps_from_config"]

MAX_MAP_ERROR = 1.0
"""Largest map-error amplitude [m]."""

register_terrain("flat", flat_from_table)
register_terrain("bumps", bumps_from_table)
register_terrain("annulus_bumps", annulus_bumps_from_table)
register_terrain("grid", grid_from_table)
register_terrain("track_bumps", track_bumps_from_table)


@dataclass(frozen=True)
class TerrainMaps:
    """The terrain the plant simulates and the map the controller plans on.

    Attributes:
        true: The real terrain (used by the plant).
        planned: The controller's map: ``true`` itself, or a :class:`TerrainWithError`
            when the ``[terrain]`` table has ``map_error``.
    """

    true: Terrain
    planned: Terrain


def _true_terrain(f: Fields, base_dir: Path) -> Terrain:
    """The terrain built by the factory of the table's ``kind``."""
    kind = f.str("kind", choices=tuple(TERRAIN_FACTORIES))
    scale = math.pi / 180.0 if f.str("angle_unit", "rad", choices=("rad", "deg")) == "deg" \
        else 1.0
    return TERRAIN_FACTORIES[kind](TerrainTable(f, base_dir, scale))


def terrain_maps_from_config(fields: Fields, base_dir: str | Path) -> TerrainMaps:
    """Build the true terrain and the controller's map from a ``[terrain]`` table.

    Keys (lengths [m], angles [rad] or [deg] with ``angle_unit = "deg"``):

    * ``kind``: a registered kind; shipped: ``"flat"``
      (:mod:`~hybrid_qp.sim.terrain.flat`), ``"bumps"`` | ``"annulus_bumps"`` |
      ``"track_bumps"`` (:mod:`~hybrid_qp.sim.terrain.bump_tables`), ``"grid"``
      (:mod:`~hybrid_qp.sim.terrain.grid`); each module's docstring lists its keys.
    * ``map_error`` (optional, any kind): a number ``A`` [m], or a table ``{amplitude,
      seed = 0, wavelength = 1.0, n_modes = 4}``: the controller's map is then
      :class:`TerrainWithError`. Ranges: ``amplitude`` [0, MAX_MAP_ERROR = 1] m, ``seed``
      [0, 2^32 - 1], ``wavelength`` (0, 1e4] m, ``n_modes`` [1, MAX_MAP_ERROR_MODES = 64].

    Args:
        fields: The ``[terrain]`` table (e.g. ``scenario_fields.table("terrain")``); it is
            re-read with ``error=TerrainError``, so every error is a TerrainError naming the
            file and the field.
        base_dir: Directory that relative grid paths are resolved against.

    Raises:
        TerrainError: on any missing, unknown or bad field (an unknown ``kind`` lists the
            registered kinds), or a bad grid file.
    """
    f = Fields(fields.data, fields.source, fields.path, TerrainError)
    true = _true_terrain(f, Path(base_dir))
    planned: Terrain = true
    if f.has("map_error"):
        if isinstance(f.data["map_error"], dict):
            m = f.table("map_error")
            amp = m.float("amplitude", min=0.0, max=MAX_MAP_ERROR, unit="m")
            seed = m.int("seed", 0, min=0, max=MAX_SEED)
            wavelength = m.float("wavelength", 1.0, min=0.0, strict_min=True,
                                 max=MAX_TERRAIN_EXTENT, unit="m")
            n_modes = m.int("n_modes", 4, min=1, max=MAX_MAP_ERROR_MODES)
            m.check_unknown()
        else:
            amp = f.float("map_error", min=0.0, max=MAX_MAP_ERROR, unit="m")
            seed, wavelength, n_modes = 0, 1.0, 4
        planned = TerrainWithError(true, amp, seed, wavelength=wavelength, n_modes=n_modes)
    f.check_unknown()
    return TerrainMaps(true, planned)


def terrain_from_config(fields: Fields, base_dir: str | Path) -> Terrain:
    """The true terrain of a ``[terrain]`` table (keys in :func:`terrain_maps_from_config`).

    ``map_error`` is validated but ignored here; use :func:`terrain_maps_from_config` to
    get the perturbed map as well.
    """
    return terrain_maps_from_config(fields, base_dir).true
