"""Flat ground: the horizontal plane ``z = z0`` in W, and its ``kind = "flat"`` reader.

TOML keys: ``base`` [m] (default 0), ``|base| <= MAX_TERRAIN_HEIGHT = 10`` m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hybrid_qp.sim.terrain.base import (
    MAX_TERRAIN_HEIGHT,
    FloatOrArray,
    ScalarGradient,
    TerrainBase,
    as_output,
    as_xy,
    zero_gradient,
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

    def local_gradients(self, x: NDArray[np.float64], y: NDArray[np.float64],
                        reach: NDArray[np.float64]) -> list[ScalarGradient]:
        """The zero gradient at every point (see :meth:`TerrainBase.local_gradients`)."""
        return [zero_gradient] * len(x)



def flat_from_table(table: TerrainTable) -> FlatTerrain:
    """The ``kind = "flat"`` terrain: ``base`` [m] (default 0)."""
    return FlatTerrain(table.fields.float("base", 0.0, min=-MAX_TERRAIN_HEIGHT,
                                          max=MAX_TERRAIN_HEIGHT, unit="m"))
