"""MuJoCo as a second plant (issue 13): the robot in a physics engine.

* :mod:`~hybrid_qp.sim.mujoco.options`: :class:`MujocoOptions` (gains, contact, substeps)
  and the scenario's ``[plant]`` table (:func:`plant_from_table`);
* :mod:`~hybrid_qp.sim.mujoco.mjcf`: the MJCF of a robot description on a terrain
  (``hybrid-qp mjcf``);
* :mod:`~hybrid_qp.sim.mujoco.plant`: :class:`MujocoPlant`, the
  :class:`hybrid_qp.sim.plant.Plant` API over MuJoCo.

``mujoco`` itself is imported only when a model is compiled or a plant built (``pip install
mujoco``, in the ``dev`` extra): the package imports without it.
"""

from hybrid_qp.sim.mujoco.options import PLANT_KINDS, MujocoOptions, PlantConfig, plant_from_table

__all__ = ["PLANT_KINDS", "MujocoOptions", "MujocoPlant", "PlantConfig", "plant_from_table"]


def __getattr__(name: str):  # MujocoPlant on first use (it needs mujoco only when built)
    if name == "MujocoPlant":
        from hybrid_qp.sim.mujoco.plant import MujocoPlant

        return MujocoPlant
    raise AttributeError(name)
