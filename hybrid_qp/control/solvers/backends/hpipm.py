"""HPIPM: interior-point method for stage-wise (OCP) QPs; through CasADi only.

A plain QP is handed to it as one stage holding every variable and constraint
(:func:`one_stage`, used unless the options give any of ``N, nx, nu, ng``). CasADi passes
every variable to HPIPM as box-bounded, infinite bounds replaced by its ``inf`` option (1e8);
the complementarity residual then cannot drop below ~1e-8, HPIPM's default ``res_m_max``,
and every solve ends at MAX_ITER with an accurate x: ``res_m_max = 1e-7`` restores
convergence (a user value in ``{"hpipm": {...}}`` overrides it). CasADi 3.8's hpipm
interface leaves the FunctionBuffer's result pointers unusable after one evaluation (later
calls run but write nothing), so they are rebound every call (``rebind_results``).
"""

from __future__ import annotations

from typing import Any

from hybrid_qp.control.solvers.spec import Accuracy, BackendSpec

STATUS = {0: "SUCCESS", 1: "MAX_ITER", 2: "MIN_STEP", 3: "NAN_SOL", 4: "INCONS_EQ"}
"""HPIPM's return codes (``hpipm_common.h``)."""


def one_stage(n: int, m: int) -> dict[str, Any]:
    """Structure options of one stage with ``n`` variables and ``m`` general constraints."""
    return {"N": 0, "nx": [n], "nu": [0], "ng": [m]}


CASADI = BackendSpec(
    name="hpipm", interface="casadi", warm_start=True,
    default_options={"hpipm": {"res_m_max": 1e-7}},
    status_map=STATUS, structure_options=one_stage, rebind_results=True,
    single_iteration_options={"hpipm": {"iter_max": 1}},
    # Interior point at res_m_max = 1e-7: x to 2e-8 and multipliers to 1e-7 on the
    # closed-form QPs, x to 3e-10 on the SILO4 control QPs (measured).
    accuracy=Accuracy(x_tol=1e-6),
)
