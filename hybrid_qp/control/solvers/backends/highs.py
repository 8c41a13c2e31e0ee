"""HiGHS: its QP solver is an active-set method; sparse CSC matrices only, no warm start.

Through qpsolvers it silently ignores unknown options, so their names are checked when the
solver is created (:func:`option_names`); it prints a banner when the first ``Highs`` object
of the process is created, swallowed then (:func:`swallow_banner`); qpsolvers reports no
status for it (``"solved"``/``"failed"``). Through CasADi its options go in
``{"highs": {...}}`` with ``output_flag`` off.
"""

from __future__ import annotations

from hybrid_qp.control.solvers.silence import stdout_silenced
from hybrid_qp.control.solvers.spec import Accuracy, BackendSpec

_banner_done = False


def swallow_banner() -> None:
    """Create the process's first ``Highs`` object with stdout silenced (once)."""
    global _banner_done
    if not _banner_done:
        import highspy

        with stdout_silenced():
            highspy.Highs()
        _banner_done = True


def option_names() -> frozenset[str]:
    """HiGHS' options, plus qpsolvers' ``verbose``."""
    import highspy

    return frozenset(a for a in dir(highspy.HighsOptions()) if not a.startswith("_")
                     ) | {"verbose"}


# Tight: HiGHS' QP solver adds qp_regularization_value = 1e-7 to the Hessian by default,
# which biases x by ~1e-7 (measured: 2e-7 on the closed-form QPs, 4e-8 on the SILO4 control
# QPs); 1e-12 removes the bias on positive definite P (2e-12 on both).
_TIGHT = {"qp_regularization_value": 1e-12}

QPSOLVERS = BackendSpec(
    name="highs", interface="qpsolvers", matrix_format="sparse", option_names=option_names,
    prepare=swallow_banner,
    single_iteration_options={"qp_iteration_limit": 1},
    accuracy=Accuracy(tight_options=dict(_TIGHT)),
)

CASADI = BackendSpec(
    name="highs", interface="casadi", warm_start=True,
    default_options={"highs": {"output_flag": False}},
    single_iteration_options={"highs": {"qp_iteration_limit": 1}},
    accuracy=Accuracy(tight_options={"highs": dict(_TIGHT)}),
)
