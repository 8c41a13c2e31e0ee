"""Terrain height maps ``z = h(x, y)`` in the world frame W (z up; lengths [m]).

One concept per module:

* :mod:`~hybrid_qp.sim.terrain.base`: the :class:`Terrain` protocol, :class:`TerrainBase`,
  :func:`surface_normal` and the scalar/array conventions every terrain follows;
* :mod:`~hybrid_qp.sim.terrain.flat`: :class:`FlatTerrain`;
* :mod:`~hybrid_qp.sim.terrain.bumps`: the triweight :class:`Bump` and :class:`BumpTerrain`;
* :mod:`~hybrid_qp.sim.terrain.zones`: keep-flat zones :class:`FlatDisc`,
  :class:`FlatAnnulus`;
* :mod:`~hybrid_qp.sim.terrain.generate`: random bump fields :func:`generate_bumps`,
  :func:`annulus_bumps`;
* :mod:`~hybrid_qp.sim.terrain.track_bumps`: bumps on wheel track circles
  :func:`track_bumps`, placed by construction (any seed);
* :mod:`~hybrid_qp.sim.terrain.error`: :class:`TerrainWithError`, the planner's map error;
* :mod:`~hybrid_qp.sim.terrain.grid`: :class:`GridTerrain` and the ``.npz``/``.npy``/
  ``.csv`` grid files;
* :mod:`~hybrid_qp.sim.terrain.checks`: argument checks shared by the constructors;
* :mod:`~hybrid_qp.sim.terrain.registry`: the ``kind`` name -> factory table
  (:func:`register_terrain`);
* :mod:`~hybrid_qp.sim.terrain.bump_tables`: the TOML readers of the three bump kinds;
* :mod:`~hybrid_qp.sim.terrain.config`: ``[terrain]`` tables -> :class:`TerrainMaps`
  (registers the shipped kinds ``flat``, ``bumps``, ``annulus_bumps``, ``grid``,
  ``track_bumps``).

A new terrain kind is one module (its terrain class and a ``factory(TerrainTable) ->
Terrain``) plus one :func:`register_terrain` call.
"""

from hybrid_qp.sim.terrain.base import (
    MAX_TERRAIN_EXTENT,
    MAX_TERRAIN_HEIGHT,
    Terrain,
    TerrainBase,
    surface_normal,
)
from hybrid_qp.sim.terrain.bump_tables import MAX_BUMP_TRIES, MAX_SLOPE
from hybrid_qp.sim.terrain.bumps import (
    BUMP_SLOPE_FACTOR,
    MAX_BUMP_HEIGHT,
    MAX_BUMP_RADIUS,
    MIN_BUMP_RADIUS,
    Bump,
    BumpTerrain,
)
from hybrid_qp.sim.terrain.config import (
    MAX_MAP_ERROR,
    TerrainMaps,
    terrain_from_config,
    terrain_maps_from_config,
)
from hybrid_qp.sim.terrain.error import MAX_MAP_ERROR_MODES, TerrainWithError
from hybrid_qp.sim.terrain.flat import FlatTerrain
from hybrid_qp.sim.terrain.generate import MAX_N_BUMPS, annulus_bumps, generate_bumps
from hybrid_qp.sim.terrain.grid import (
    GRID_FORMATS,
    MIN_GRID_POINTS,
    GridTerrain,
    load_grid,
    read_grid,
    save_grid,
    validate_grid,
)
from hybrid_qp.sim.terrain.registry import (
    TERRAIN_FACTORIES,
    TerrainFactory,
    TerrainTable,
    register_terrain,
)
from hybrid_qp.sim.terrain.track_bumps import track_bumps
from hybrid_qp.sim.terrain.zones import FlatAnnulus, FlatDisc, FlatZone

__all__ = [
    "Terrain",
    "TerrainBase",
    "FlatTerrain",
    "Bump",
    "BumpTerrain",
    "FlatDisc",
    "FlatAnnulus",
    "FlatZone",
    "generate_bumps",
    "annulus_bumps",
    "track_bumps",
    "GridTerrain",
    "TerrainWithError",
    "TerrainMaps",
    "TerrainTable",
    "TerrainFactory",
    "TERRAIN_FACTORIES",
    "register_terrain",
    "surface_normal",
    "validate_grid",
    "read_grid",
    "load_grid",
    "save_grid",
    "terrain_from_config",
    "terrain_maps_from_config",
    "MAX_BUMP_HEIGHT",
    "MIN_BUMP_RADIUS",
    "MAX_BUMP_RADIUS",
    "MAX_N_BUMPS",
    "MAX_BUMP_TRIES",
    "MAX_MAP_ERROR",
    "MAX_SLOPE",
    "MAX_TERRAIN_EXTENT",
    "MAX_TERRAIN_HEIGHT",
    "MAX_MAP_ERROR_MODES",
    "MIN_GRID_POINTS",
    "BUMP_SLOPE_FACTOR",
    "GRID_FORMATS",
]
