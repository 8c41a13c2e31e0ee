"""Flat ground: the horizontal plane ``z = z0`` in W, and its ``kind = "flat"`` reader.

TOML keys: ``base`` [m] (default 0), ``|base| <= MAX_TERRAIN_HEIGHT = 10`` m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hybrid_qp.sim.terrain.base import (
    MAX_TERRAIN_HEIGHT,
    FloatOrArray,
    TerrainBase,
    as_output,
    as_xy,
)
from hybrid_qp.sim.terrain.registry import TerrainTable

__all__ = ["FlatTerrain", "flat_from_table"]


@dataclass(frozen=True)
class FlatTerrain(TerrainBase):
    """The horizontal plane ``z = z0``.

    Attributes:
        z0: Height of the plane [m].
    """

    z0: float = 0.0

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatOrArray:
        xa, _, scalar = as_xy(x, y)
        return as_output(np.full(xa.shape, float(self.z0)), scalar)

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatOrArray, FloatOrArray]:
        xa, _, scalar = as_xy(x, y)
        z = np.zeros(xa.shape)
        return as_output(z, scalar), as_output(z.copy(), scalar)

    def local(self, x: NDArray[np.float64], y: NDArray[np.float64],
              reach: NDArray[np.float64]) -> _LocalFlat:
        """The plane on floats (see :meth:`TerrainBase.local`)."""
        return _LocalFlat(float(self.z0))


@dataclass(frozen=True)
class _LocalFlat:
    """:class:`~hybrid_qp.sim.terrain.base.LocalTerrain` of the plane ``z = z0``."""

    z0: float

    def gradient(self, j: int, x: float, y: float) -> tuple[float, float]:
        return 0.0, 0.0

    def heights(self, points: Sequence[Sequence[float]]) -> list[float]:
        return [self.z0] * len(points)


def flat_from_table(table: TerrainTable) -> FlatTerrain:
    """The ``kind = "flat"`` terrain: ``base`` [m] (default 0)."""
    return FlatTerrain(table.fields.float("base", 0.0, min=-MAX_TERRAIN_HEIGHT,
                                          max=MAX_TERRAIN_HEIGHT, unit="m"))
