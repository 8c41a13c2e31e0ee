"""Triweight bumps: one :class:`Bump` and :class:`BumpTerrain`, a base height plus bumps.

Conventions: a bump has the triweight profile ``h = H (1 - d^2/R^2)^3`` for ``d < R`` and
``0`` beyond (``d`` the horizontal distance in W to the bump centre [m]): a polynomial in
``x`` and ``y`` inside, C2 across the support boundary ``d = R``, maximum ``H`` at the
centre. ``H < 0`` makes a dip. Bumps add to a constant ``base`` height [m]. Random bump
fields are placed by :mod:`hybrid_qp.sim.terrain.generate`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hybrid_qp.exceptions import TerrainError
from hybrid_qp.sim.terrain.base import FloatOrArray, TerrainBase, as_output, as_xy
from hybrid_qp.sim.terrain.checks import arg_error, is_real

__all__ = ["BUMP_SLOPE_FACTOR", "MAX_BUMP_HEIGHT", "MAX_BUMP_RADIUS", "MIN_BUMP_RADIUS", "Bump",
           "BumpTerrain"]

MAX_BUMP_HEIGHT = 0.20
"""Largest bump height [m] the generators accept (the paper's terrain: bumps up to 20 cm)."""
MIN_BUMP_RADIUS = 1e-3
"""Smallest bump support radius [m] (``1 / R^2`` must stay a finite float)."""
MAX_BUMP_RADIUS = 1e3
"""Largest bump support radius [m] (a 1 km bump is no longer a bump)."""
BUMP_SLOPE_FACTOR = 96.0 / (25.0 * math.sqrt(5.0))
"""``max |grad h| = BUMP_SLOPE_FACTOR * |H| / R`` for a triweight bump (about 1.717)."""

_CHUNK = 1 << 20  # max (points x bumps) evaluated at once
_PAIRWISE = 8  # numpy sums 8 or more terms pairwise, fewer ones in order


@dataclass(frozen=True)
class Bump:
    """One compactly supported triweight bump ``H (1 - d^2/R^2)^3``, ``d < R``.

    Attributes:
        x: Centre x in W [m].
        y: Centre y in W [m].
        height: Peak height ``H`` above the base [m]; negative for a dip.
        radius: Support radius ``R`` [m], in ``[MIN_BUMP_RADIUS, MAX_BUMP_RADIUS]``; the
            bump is exactly 0 for ``d >= R``.
    """

    x: float
    y: float
    height: float
    radius: float

    def __post_init__(self) -> None:
        err = arg_error("Bump")
        for name in ("x", "y", "height", "radius"):
            if not is_real(getattr(self, name)):
                raise err(name, f"expected a finite number, got {getattr(self, name)!r}",
                          getattr(self, name))
        if self.radius <= 0.0:
            raise err("radius", f"must be > 0, got {self.radius!r}", self.radius)
        if not MIN_BUMP_RADIUS <= self.radius <= MAX_BUMP_RADIUS:
            raise err("radius", f"must be in [{MIN_BUMP_RADIUS}, {MAX_BUMP_RADIUS}] m, got "
                      f"{self.radius!r}", self.radius)

    @property
    def max_slope(self) -> float:
        """Steepest slope ``max |grad h|`` [m/m] of the bump: ``96 / (25 sqrt 5) |H| / R``.

        Reached at ``d = R / sqrt 5``.
        """
        return BUMP_SLOPE_FACTOR * abs(self.height) / self.radius


class BumpTerrain(TerrainBase):
    """A constant base height plus a sum of triweight bumps (C2 everywhere).

    Args:
        bumps: The bumps; they may overlap (heights then add up).
        base: Height of the flat parts [m].
    """

    def __init__(self, bumps: Sequence[Bump], base: float = 0.0) -> None:
        if not is_real(base):
            raise TerrainError(f"expected a finite number, got {base!r}", "BumpTerrain",
                               "base", base)
        self.bumps: tuple[Bump, ...] = tuple(bumps)
        for k, b in enumerate(self.bumps):
            if not isinstance(b, Bump):
                raise TerrainError(f"expected a Bump, got {b!r}", "BumpTerrain",
                                   f"bumps[{k}]", b)
        self.base = float(base)
        self._cx = np.array([b.x for b in self.bumps], dtype=float)
        self._cy = np.array([b.y for b in self.bumps], dtype=float)
        self._h = np.array([b.height for b in self.bumps], dtype=float)
        self._inv_r2 = np.array([1.0 / b.radius**2 for b in self.bumps], dtype=float)
        self._scalar_data = [(b.x, b.y, b.height, 1.0 / b.radius**2) for b in self.bumps]
        self._radius_list = [b.radius for b in self.bumps]
        # (x, y, H, -6 H, 1/R^2) per bump, rounded as the array path rounds them
        self._local_data = [(b.x, b.y, b.height, m, ir2) for b, m, ir2 in
                            zip(self.bumps, (-6.0 * self._h).tolist(), self._inv_r2.tolist())]

    def __repr__(self) -> str:
        return f"BumpTerrain({len(self.bumps)} bumps, base={self.base})"

    def _chunks(self, x: ArrayLike, y: ArrayLike) -> Iterator[tuple[slice, NDArray[np.float64],
                                                                     NDArray[np.float64],
                                                                     NDArray[np.float64]]]:
        """Blocks ``(slice, dx, dy, w)`` of (points x bumps), ``w = max(1 - d^2/R^2, 0)``.

        The points are the flattened broadcast inputs; a block has at most ``_CHUNK``
        entries, so large grids are evaluated without a huge temporary.
        """
        xa, ya, _ = as_xy(x, y)
        fx, fy = xa.ravel(), ya.ravel()
        n = len(self.bumps)
        step = max(1, _CHUNK // max(n, 1))
        for i in range(0, fx.size if n else 0, step):
            dx = fx[i:i + step, None] - self._cx
            dy = fy[i:i + step, None] - self._cy
            w = np.maximum(1.0 - (dx * dx + dy * dy) * self._inv_r2, 0.0)
            yield slice(i, i + step), dx, dy, w

    def _scalar_terms(self, x: float, y: float) -> list[tuple[float, float, float, float, float]]:
        """``(dx, dy, w, H, 1/R^2)`` of the bumps whose support contains ``(x, y)``: a pure
        Python scalar path, about 10x faster than the vectorised one for single points."""
        out = []
        for cx, cy, H, ir2 in self._scalar_data:
            dx, dy = x - cx, y - cy
            w = 1.0 - (dx * dx + dy * dy) * ir2
            if w > 0.0:
                out.append((dx, dy, w, H, ir2))
        return out

    def local(self, x: NDArray[np.float64], y: NDArray[np.float64],
              reach: NDArray[np.float64]) -> _LocalBumps | None:
        """The bumps whose support may come within ``reach[j]`` of each point (see
        :meth:`TerrainBase.local`): the others add only zeros there. ``None`` when three or
        more bumps are near a point in a field of eight or more (the array path's pairwise
        sum could then round differently)."""
        X, Y, reach_l = x.tolist(), y.tolist(), reach.tolist()
        if not X:
            return _LocalBumps([], self.base)
        # bumps whose support comes near the points' bounding box, then per point
        r_max = max(reach_l)
        x0, x1, y0, y1 = min(X), max(X), min(Y), max(Y)
        cand = []
        for d, rad in zip(self._local_data, self._radius_list):
            lim = _lim(rad, r_max)
            if x0 - lim < d[0] < x1 + lim and y0 - lim < d[1] < y1 + lim:
                cand.append((d, rad))
        near: list[list[tuple[float, float, float, float, float]]] = []
        for px, py, r in zip(X, Y, reach_l):
            row = []
            for d, rad in cand:
                dx, dy, lim = px - d[0], py - d[1], _lim(rad, r)
                if dx * dx + dy * dy < lim * lim:
                    row.append(d)
            near.append(row)
        if len(self.bumps) >= _PAIRWISE and any(len(nb) > 2 for nb in near):
            return None
        return _LocalBumps(near, self.base)

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatOrArray:
        if isinstance(x, (float, int, np.floating)) and isinstance(y, (float, int, np.floating)):
            hs = self.base
            for _, _, ws, H, _ in self._scalar_terms(float(x), float(y)):
                hs += H * ws * ws * ws
            return float(hs)
        if (type(x) is np.ndarray and type(y) is np.ndarray and x.ndim == 1
                and x.shape == y.shape and x.dtype == y.dtype == np.float64
                and x.size * len(self.bumps) <= _CHUNK):  # as in gradient
            dx = x[:, None] - self._cx
            dy = y[:, None] - self._cy
            w = np.maximum(1.0 - (dx * dx + dy * dy) * self._inv_r2, 0.0)
            h = np.full(x.size, self.base)
            h += (self._h * w**3).sum(axis=1)
            return h
        xa, _, scalar = as_xy(x, y)
        h = np.full(xa.size, self.base)
        for sl, _dx, _dy, w in self._chunks(x, y):
            h[sl] += (self._h * w**3).sum(axis=1)
        return as_output(h.reshape(xa.shape), scalar)

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatOrArray, FloatOrArray]:
        if isinstance(x, (float, int, np.floating)) and isinstance(y, (float, int, np.floating)):
            sx = sy = 0.0
            for dxs, dys, ws, H, ir2 in self._scalar_terms(float(x), float(y)):
                cs = -6.0 * H * ws * ws * ir2
                sx += cs * dxs
                sy += cs * dys
            return sx, sy
        if (type(x) is np.ndarray and type(y) is np.ndarray and x.ndim == 1
                and x.shape == y.shape and x.dtype == y.dtype == np.float64
                and x.size * len(self.bumps) <= _CHUNK):
            # the common small query (a few contact points): the same arithmetic as the
            # general path below, without its broadcasting and chunking
            dx = x[:, None] - self._cx
            dy = y[:, None] - self._cy
            w = np.maximum(1.0 - (dx * dx + dy * dy) * self._inv_r2, 0.0)
            c = -6.0 * self._h * w * w * self._inv_r2
            return (c * dx).sum(axis=1), (c * dy).sum(axis=1)
        xa, _, scalar = as_xy(x, y)
        gx = np.zeros(xa.size)
        gy = np.zeros(xa.size)
        for sl, dx, dy, w in self._chunks(x, y):
            # d/dx [H w^3] = 3 H w^2 dw/dx with dw/dx = -2 dx / R^2
            c = -6.0 * self._h * w * w * self._inv_r2
            gx[sl] = (c * dx).sum(axis=1)
            gy[sl] = (c * dy).sum(axis=1)
        return as_output(gx.reshape(xa.shape), scalar), as_output(gy.reshape(xa.shape), scalar)


def _lim(radius: float, reach: float) -> float:
    """A distance [m] beyond which a bump of ``radius`` is 0 for all points within
    ``reach`` of a point (a hair larger than ``radius + reach``)."""
    return (radius + reach) * (1.0 + 1e-9) + 1e-9


class _LocalBumps:
    """:class:`~hybrid_qp.sim.terrain.base.LocalTerrain` of a :class:`BumpTerrain`: per
    point the bumps near it, ``(x, y, H, -6 H, 1/R^2)`` each in bump order. Every term is
    the array path's arithmetic (``w = 1 - d^2/R^2``, a term where ``w > 0`` or NaN), summed
    in the same order; ``w^3`` is numpy's power (libm's rounds differently)."""

    def __init__(self, near: list[list[tuple[float, float, float, float, float]]],
                 base: float) -> None:
        self.near = near
        self.base = base

    def gradient(self, j: int, x: float, y: float) -> tuple[float, float]:
        sx = sy = 0.0
        for cx, cy, _h, m6h, ir2 in self.near[j]:
            dx, dy = x - cx, y - cy
            w = 1.0 - (dx * dx + dy * dy) * ir2
            if not w <= 0.0:
                c = m6h * w * w * ir2
                sx += c * dx
                sy += c * dy
        return sx, sy

    def heights(self, points: Sequence[Sequence[float]]) -> list[float]:
        ws: list[float] = []
        owners: list[tuple[int, float]] = []
        for j, pt in enumerate(points):
            x, y = pt[0], pt[1]
            for cx, cy, h, _m, ir2 in self.near[j]:
                dx, dy = x - cx, y - cy
                w = 1.0 - (dx * dx + dy * dy) * ir2
                if not w <= 0.0:
                    ws.append(w)
                    owners.append((j, h))
        sums = [0.0] * len(points)
        if ws:
            for (j, h), w3 in zip(owners, (np.array(ws) ** 3).tolist()):
                sums[j] += h * w3
        return [self.base + v for v in sums]
