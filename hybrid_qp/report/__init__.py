"""Reports on run directories: the paper's figures, animations, the configurations they draw.

Runs are read with :mod:`hybrid_qp.rundir`; :mod:`hybrid_qp.report.plots` and
:mod:`hybrid_qp.report.animate` load matplotlib and are imported on use.
"""
