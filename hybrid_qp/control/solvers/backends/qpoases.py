"""qpOASES: online active-set method with hot starts; through CasADi only.

It prints a banner when created (swallowed at the file-descriptor level) unless
``printLevel`` is ``"none"`` (the default here). It hot-starts from its previous working
set, and after a failed solve every later one fails ("Unable to perform homotopy as previous
QP is not solved"; measured: 32082 consecutive failures on paper_circle), so the conic is
rebuilt after a failure (``reset_after_failure``). ``nWSR`` caps its working-set changes.
"""

from __future__ import annotations

from hybrid_qp.control.solvers.spec import BackendSpec

CASADI = BackendSpec(
    name="qpoases", interface="casadi", warm_start=True,
    default_options={"printLevel": "none"},
    reset_after_failure=True,
    single_iteration_options={"nWSR": 1},
)
