"""The plant's tolerances and faults: :class:`PlantOptions`.

Options are validated once, when built, through :class:`hybrid_qp.config.Fields` (the getters
every loader uses), so a bad value raises a :class:`~hybrid_qp.exceptions.ConfigError` with
``source="PlantOptions"``, the field name and the value. Lengths are in [m], angles in
[rad], times in [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from hybrid_qp.config import Fields

__all__ = ["PlantOptions"]



def _plain(value: Any) -> Any:
    """A numpy scalar as the Python number it holds (checked like one); anything else as is."""
    return value.item() if isinstance(value, np.generic) else value


@dataclass(frozen=True)
class PlantOptions:
    """Tolerances and faults of the plant.

    Attributes:
        hard_tol: Hard constraint (contact height) tolerance [m].
        step_tol: Gauss-Newton stops when the step norm falls below this [m or rad].
        touch_tol: A non-hard stance contact with ``|gap| <= touch_tol`` touches [m]; a gap
            below ``-touch_tol`` is a penetration.
        carry_tol: A stance contact outside the hard set carries the robot when
            ``|gap| <= carry_tol`` [m] (a rigid robot on four feet rests on three, the
            fourth within a fraction of a millimetre: it carries too, as on a real robot
            whose structure gives that much); beyond it the contact is lifted.
        com_tol: Tolerated CoM margin deficit when choosing the support triple [m].
        max_iter: Gauss-Newton iterations per solve.
        contact_iter: Fixed-point passes for a wheel contact point per iteration.
        damping: Levenberg-Marquardt damping ``mu``; ``mu**2`` is added to the normal
            matrix [m or rad].
        max_step: Largest Gauss-Newton step (infinity norm) [m or rad].
        w_rot: Weight of the foot orientation residual in walking [m/rad].
        w_spring: Weight of the centring spring rows of the passive joints compliant while
            rolling (:mod:`~hybrid_qp.sim.plant.closure`) [m/rad].
        wheel_slip: Fraction of the commanded wheel rotation lost at the ground, in [0, 1).
        wheel_slip_noise: Standard deviation of a per-wheel, per-step random addition to the
            slip fraction (the sum is clipped to [0, 1]).
        slip_seed: Seed of the slip noise.
        stuck_joint: Name of a joint (``"<limb>/<joint>"``) whose command is ignored in
            ``[stuck_start, stuck_end)``; ``None`` for none.
        stuck_start, stuck_end: The stuck window [s]; ``stuck_end = math.inf`` (the
            default) never ends.
        imu_noise: Standard deviation of the roll and pitch noise of
            :meth:`~hybrid_qp.sim.plant.Plant.measure` [rad].
        imu_seed: Seed of the IMU noise.
        passive_relax: Time constant [s] with which a swing foot's passive joints spring back
            to their neutral pose (0 holds them).
        faults: ``False`` disables every fault (slip, stuck joint, IMU noise).

    Raises:
        ConfigError: When a field is malformed (message and ``field`` name it).
    """

    hard_tol: float = 1e-9
    step_tol: float = 1e-9
    touch_tol: float = 1e-6
    carry_tol: float = 1e-3
    com_tol: float = 1e-6
    max_iter: int = 30
    contact_iter: int = 4
    damping: float = 1e-6
    max_step: float = 0.2
    w_rot: float = 0.05
    w_spring: float = 0.01
    wheel_slip: float = 0.0
    wheel_slip_noise: float = 0.0
    slip_seed: int = 0
    stuck_joint: str | None = None
    stuck_start: float = 0.0
    stuck_end: float = math.inf
    imu_noise: float = 0.0
    imu_seed: int = 0
    passive_relax: float = 0.1
    faults: bool = True

    def __post_init__(self) -> None:
        fl = Fields({f.name: _plain(getattr(self, f.name)) for f in fields(self)},
                    source="PlantOptions")
        for name in ("hard_tol", "step_tol", "touch_tol", "carry_tol", "max_step", "w_rot",
                     "w_spring"):
            fl.float(name, min=0.0, strict_min=True)
        for name in ("com_tol", "damping", "wheel_slip_noise", "imu_noise", "passive_relax"):
            fl.float(name, min=0.0)
        for name in ("max_iter", "contact_iter"):
            fl.int(name, min=1)
        for name in ("slip_seed", "imu_seed"):
            fl.int(name, min=0)
        if fl.float("wheel_slip", min=0.0) >= 1.0:
            raise fl.fail("wheel_slip", f"must be < 1 (a fraction in [0, 1)), got "
                          f"{self.wheel_slip!r}", self.wheel_slip)
        start = fl.float("stuck_start")
        if self.stuck_end != math.inf and fl.float("stuck_end") < start:
            raise fl.fail("stuck_end", f"ends ({self.stuck_end!r}) before it starts "
                          f"({self.stuck_start!r})", self.stuck_end)
        if self.stuck_joint is not None:
            fl.str("stuck_joint")
        fl.bool("faults")
