"""Controllers over the partitioned equation: the paper's pinv law and the QP.

``make_controller(model, cfg)`` builds the formulation a :class:`FormulationConfig` names;
new formulations register themselves with :func:`register_formulation` (importing this
package registers the built-in ``pinv`` and ``qp``), new QP constraint rows with
:func:`hybrid_qp.control.rows.register_row`.
"""

from __future__ import annotations

from hybrid_qp.control import pinv, qp  # noqa: F401  (register the built-in formulations)
from hybrid_qp.control.base import (
    Controller,
    ControlProblem,
    StepResult,
    formulation_factory,
    formulation_names,
    register_formulation,
    status_ok,
)
from hybrid_qp.control.formulation import FormulationConfig, load_formulation
from hybrid_qp.exceptions import FormulationError
from hybrid_qp.robot.model import KinematicsModel

__all__ = [
    "ControlProblem",
    "Controller",
    "FormulationConfig",
    "StepResult",
    "load_formulation",
    "make_controller",
    "register_formulation",
    "status_ok",
]


def make_controller(model: KinematicsModel, cfg: FormulationConfig) -> Controller:
    """Instantiate the controller named by ``cfg.kind`` (``pinv``, ``qp`` or a registered one)."""
    if cfg.kind not in formulation_names():
        raise FormulationError(f"unknown formulation {cfg.kind!r}; registered: "
                               + ", ".join(formulation_names()), cfg.source, "formulation",
                               cfg.kind)
    return formulation_factory(cfg.kind)(model, cfg)
