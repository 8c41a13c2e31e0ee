"""The planner's map error: a terrain map equal to the true terrain plus a smooth error.

:class:`TerrainWithError` models a wrong terrain map (the terrain-map fault): the controller
plans on ``h_map = h_true + e`` while the plant simulates ``h_true``. ``e`` is a sum of plane
waves in W's xy plane, bounded by its amplitude [m] and deterministic from a seed.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hybrid_qp.sim.terrain.base import FloatOrArray, Terrain, TerrainBase, as_output, as_xy
from hybrid_qp.sim.terrain.checks import arg_error, check_seed, is_real

__all__ = ["MAX_MAP_ERROR_MODES", "TerrainWithError"]

MAX_MAP_ERROR_MODES = 64
"""Most plane waves in a :class:`TerrainWithError` (each evaluation costs O(n_modes))."""


class TerrainWithError(TerrainBase):
    """A terrain map with a smooth, deterministic error added: ``h_map = h_true + e``.

    ``e(x, y) = (A / n) sum_k sin(k_k . (x, y) + phi_k)`` with ``n`` plane waves of random
    direction, phase and wave number ``|k_k| = 2 pi / wavelength * U(0.5, 1.5)``. Hence
    ``|e| <= A`` everywhere and its RMS over a large area is ``A / sqrt(2 n)``. Used for the
    terrain-map fault: the controller plans on this map, the plant uses ``true_terrain``.

    Args:
        true_terrain: The terrain being perturbed.
        error_amplitude: Bound ``A`` on ``|e|`` [m] (>= 0).
        seed: Seed of ``numpy.random.default_rng``.
        wavelength: Nominal wavelength of the error [m] (> 0).
        n_modes: Number of plane waves, in ``[1, MAX_MAP_ERROR_MODES]``.
    """

    def __init__(self, true_terrain: Terrain, error_amplitude: float, seed: int, *,
                 wavelength: float = 1.0, n_modes: int = 4) -> None:
        err = arg_error("TerrainWithError")
        seed = check_seed(seed, err)
        if not is_real(error_amplitude) or error_amplitude < 0.0:
            raise err("error_amplitude", f"expected a finite number >= 0, got "
                      f"{error_amplitude!r}", error_amplitude)
        if not is_real(wavelength) or wavelength <= 0.0:
            raise err("wavelength", f"expected a finite number > 0, got {wavelength!r}",
                      wavelength)
        if not isinstance(n_modes, (int, np.integer)) or isinstance(n_modes, bool) \
                or n_modes < 1:
            raise err("n_modes", f"expected a positive integer, got {n_modes!r}", n_modes)
        if n_modes > MAX_MAP_ERROR_MODES:
            raise err("n_modes", f"must be <= {MAX_MAP_ERROR_MODES}, got {n_modes!r}",
                      n_modes)
        self.true_terrain = true_terrain
        self.error_amplitude = float(error_amplitude)
        self.seed = seed
        self.wavelength = float(wavelength)
        self.n_modes = int(n_modes)
        rng = np.random.default_rng(seed)
        k = math.tau / self.wavelength * rng.uniform(0.5, 1.5, self.n_modes)
        direction = rng.uniform(0.0, math.tau, self.n_modes)
        self._kx = k * np.cos(direction)
        self._ky = k * np.sin(direction)
        self._phase = rng.uniform(0.0, math.tau, self.n_modes)

    def __repr__(self) -> str:
        return (f"TerrainWithError({self.true_terrain!r}, error_amplitude="
                f"{self.error_amplitude}, seed={self.seed})")

    def _arg(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        xa, ya, _ = as_xy(x, y)
        return xa[..., None] * self._kx + ya[..., None] * self._ky + self._phase

    def error(self, x: ArrayLike, y: ArrayLike) -> FloatOrArray:
        """The map error ``e = h_map - h_true`` [m] at (x, y)."""
        scalar = np.ndim(x) == 0 and np.ndim(y) == 0
        e = self.error_amplitude / self.n_modes * np.sin(self._arg(x, y)).sum(axis=-1)
        return as_output(e, scalar)

    def error_gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatOrArray, FloatOrArray]:
        """``(de/dx, de/dy)`` [m/m] at (x, y)."""
        scalar = np.ndim(x) == 0 and np.ndim(y) == 0
        c = self.error_amplitude / self.n_modes * np.cos(self._arg(x, y))
        return (as_output((c * self._kx).sum(axis=-1), scalar),
                as_output((c * self._ky).sum(axis=-1), scalar))

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatOrArray:
        return self.true_terrain.height(x, y) + self.error(x, y)

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatOrArray, FloatOrArray]:
        tx, ty = self.true_terrain.gradient(x, y)
        ex, ey = self.error_gradient(x, y)
        return tx + ex, ty + ey

