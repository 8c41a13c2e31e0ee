"""The compiled disc fixed point of the clearances against the plant's numpy one."""

from __future__ import annotations

import numpy as np
import pytest

from hybrid_qp.sim.plant import clearance as cl
from hybrid_qp.sim.plant.contact import E3, disc_fixed_point
from hybrid_qp.sim.terrain.bumps import Bump, BumpTerrain


def _reference(terrain: BumpTerrain, hubs: np.ndarray, axles: np.ndarray,
               radii: np.ndarray) -> np.ndarray:
    return disc_fixed_point(terrain, hubs, axles, radii, np.tile(E3, (len(hubs), 1)),
                            cl.CLEARANCE_ITER)[0]


TERRAINS = [
    BumpTerrain([Bump(0.0, 0.0, 0.15, 0.3)]),
    BumpTerrain([Bump(0.0, 0.0, 0.15, 0.3), Bump(0.1, 0.05, 0.1, 0.25),
                 Bump(-0.1, 0.1, -0.05, 0.2)], base=0.02),
    BumpTerrain([]),
]


@pytest.mark.parametrize("k", [1, 4])
@pytest.mark.parametrize("terrain", TERRAINS)
def test_disc_lowest_points_bit_identical(terrain: BumpTerrain, k: int) -> None:
    """Random discs on and around bumps: the same bits as disc_fixed_point from e_z."""
    rng = np.random.default_rng(k)
    for _ in range(300):
        hubs = np.column_stack([rng.normal(0, 0.3, k), rng.normal(0, 0.3, k),
                                rng.uniform(0.0, 0.4, k)])
        axles = rng.normal(size=(k, 3))
        axles[:, 2] *= 0.3
        axles /= np.linalg.norm(axles, axis=1)[:, None]
        radii = rng.uniform(0.05, 0.2, k)
        assert np.array_equal(cl.disc_lowest_points(terrain, hubs, axles, radii),
                              _reference(terrain, hubs, axles, radii))


def test_disc_pass_vm_equals_compiled() -> None:
    """The SX virtual machine (no compiler) gives the compiled pass's bits."""
    rng = np.random.default_rng(7)
    fn = cl.disc_pass_function(3)
    compiled = cl.compile_function(fn, "disc pass (test)")
    for _ in range(50):
        args = [rng.normal(size=(3, 3)), rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.3,
                rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.uniform(0.05, 0.2, 3),
                np.ones(1)]
        for a, b in zip(fn(*args), compiled(*args)):
            assert np.array_equal(np.array(a), np.array(b))
