"""The terrain interface: a height map ``z = h(x, y)`` in the world frame W.

Conventions (owned here, followed by every terrain of the package):

* World frame **W**: z up; the terrain surface is ``z = h(x, y)`` [m]. Every terrain gives
  ``height(x, y)``, ``gradient(x, y) = (dh/dx, dh/dy)`` [m/m] and the upward unit normal
  ``normal(x, y) = (-dh/dx, -dh/dy, 1) / |.|``.
* Inputs are floats or numpy arrays that broadcast together; a scalar input gives a
  ``float`` (a ``(3,)`` normal), an array input an array of the broadcast shape (``(..., 3)``
  normals). :func:`as_xy` and :func:`as_output` implement that rule for subclasses.
* A hot path querying a few points at a time (the plant's wheel contacts) may ask for a
  :class:`LocalTerrain` view near them (:meth:`TerrainBase.local`): the same heights and
  gradients, bit for bit, on Python floats without numpy's per-call cost. A terrain without
  one (the default) is queried on arrays.
* Ranges of terrain input (``[terrain]`` tables and grid files): heights and base heights
  ``|h| <= MAX_TERRAIN_HEIGHT = 10`` m, horizontal coordinates and lengths ``|x| <=
  MAX_TERRAIN_EXTENT = 1e4`` m; each kind's module gives its other ranges.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FloatOrArray", "LocalTerrain", "MAX_TERRAIN_EXTENT", "MAX_TERRAIN_HEIGHT", "Terrain",
           "TerrainBase", "as_output", "as_xy", "surface_normal"]

MAX_TERRAIN_HEIGHT = 10.0
"""Largest ``|height|`` [m] of a grid sample or a base height (a robot walks, not climbs)."""
MAX_TERRAIN_EXTENT = 1e4
"""Largest ``|x|``, ``|y|`` [m] of a terrain coordinate, and largest terrain length."""

FloatOrArray = float | NDArray[np.float64]


@runtime_checkable
class Terrain(Protocol):
    """A height map ``z = h(x, y)`` in W (see the module docstring for shapes)."""

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatOrArray:
        """Terrain height [m] at (x, y) [m]."""
        ...

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatOrArray, FloatOrArray]:
        """``(dh/dx, dh/dy)`` [m/m] at (x, y) [m]."""
        ...

    def normal(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Upward unit surface normal in W, (3,) or (..., 3)."""
        ...


def as_xy(x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
    """Broadcast ``x, y`` to float arrays; the flag tells whether both were scalars."""
    xa, ya = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    return xa, ya, xa.ndim == 0


def as_output(v: NDArray[np.float64], scalar: bool) -> FloatOrArray:
    """``v`` as a ``float`` when the inputs were scalars (``scalar``), else unchanged."""
    return float(v) if scalar else v


def surface_normal(gx: ArrayLike, gy: ArrayLike) -> NDArray[np.float64]:
    """Upward unit normal of ``z = h(x, y)`` from its gradient.

    Args:
        gx: ``dh/dx``, any shape.
        gy: ``dh/dy``, broadcastable with ``gx``.

    Returns:
        ``(-gx, -gy, 1) / sqrt(1 + gx^2 + gy^2)``, shape ``broadcast(gx, gy).shape + (3,)``.
    """
    if (type(gx) is np.ndarray and type(gy) is np.ndarray and gx.shape == gy.shape
            and gx.dtype == gy.dtype == np.float64):
        gxa, gya = gx, gy  # already what the broadcast below would give
    else:
        gxa, gya = np.broadcast_arrays(np.asarray(gx, dtype=float), np.asarray(gy, dtype=float))
    n = np.empty(gxa.shape + (3,))
    n[..., 0] = -gxa
    n[..., 1] = -gya
    n[..., 2] = 1.0
    n /= np.sqrt(1.0 + gxa * gxa + gya * gya)[..., None]
    return n


class LocalTerrain(Protocol):
    """A terrain near ``k`` given points, evaluated on Python floats
    (:meth:`TerrainBase.local`): per-point queries of a hot path without numpy's per-call
    cost, rounding exactly as the terrain's array methods do."""

    def gradient(self, j: int, x: float, y: float) -> tuple[float, float]:
        """``(dh/dx, dh/dy)`` at ``(x, y)``, a point near the given point ``j``."""
        ...

    def heights(self, points: Sequence[Sequence[float]]) -> list[float]:
        """Heights at ``points[j] = (x, y, ...)``, each near the given point ``j``."""
        ...


class TerrainBase(ABC):
    """Base class: subclasses give height and gradient; the normal follows."""

    @abstractmethod
    def height(self, x: ArrayLike, y: ArrayLike) -> FloatOrArray:
        """Terrain height [m] at (x, y) [m]."""

    @abstractmethod
    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatOrArray, FloatOrArray]:
        """``(dh/dx, dh/dy)`` [m/m] at (x, y) [m]."""

    def normal(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Upward unit surface normal in W: (3,) for scalars, (..., 3) for arrays."""
        gx, gy = self.gradient(x, y)
        return surface_normal(gx, gy)

    def local(self, x: NDArray[np.float64], y: NDArray[np.float64],
              reach: NDArray[np.float64]) -> LocalTerrain | None:
        """The terrain within ``reach[j]`` [m] (horizontally) of each finite point ``(x[j],
        y[j])`` [m] (k,) on Python floats, or ``None`` when it has no such view (the
        default) or cannot round as its array methods do there: the caller then uses
        :meth:`height` and :meth:`gradient` on arrays."""
        return None
