"""The simulated robot: joint integration plus the plant's own nonlinear contact closure.

One concept per module, upstream first:

* :mod:`~hybrid_qp.sim.plant.options`: :class:`PlantOptions` (tolerances, faults) and
  :data:`LIMIT_TOL`;
* :mod:`~hybrid_qp.sim.plant.state`: what the plant returns (:class:`PlantState`,
  :class:`PlantStep`, :class:`Measurement`);
* :mod:`~hybrid_qp.sim.plant.arguments`: checks of the public methods' arguments;
* :mod:`~hybrid_qp.sim.plant.actuation`: the rate, limit and measurement rules every plant
  applies (the kinematic one here, a physics one in :mod:`hybrid_qp.sim.mujoco`);
* :mod:`~hybrid_qp.sim.plant.kinematics`: the plant's own forward kinematics;
* :mod:`~hybrid_qp.sim.plant.contact`: the wheel and foot contact model (stance sets, disc
  contact points, normals, tangent bases, soft targets, mode and stance changes);
* :mod:`~hybrid_qp.sim.plant.closure`: residuals, Jacobians and the Gauss-Newton solve;
* :mod:`~hybrid_qp.sim.plant.support`: the support polygon and the choice of the support
  triple;
* :mod:`~hybrid_qp.sim.plant.plant`: :class:`Plant`, which integrates the joints and calls
  the above.
"""

from hybrid_qp.sim.plant.options import PlantOptions
from hybrid_qp.sim.plant.plant import Plant
from hybrid_qp.sim.plant.state import (
    MODES,
    ContactNormals,
    Measurement,
    PhysicsSample,
    PlantState,
    PlantStep,
)
from hybrid_qp.sim.plant.support import support_margin
from hybrid_qp.tolerances import LIMIT_TOL

__all__ = [
    "LIMIT_TOL",
    "MODES",
    "ContactNormals",
    "Measurement",
    "PhysicsSample",
    "Plant",
    "PlantOptions",
    "PlantState",
    "PlantStep",
    "support_margin",
]
