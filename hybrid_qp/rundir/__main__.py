"""``python -m hybrid_qp.rundir``: print the column table."""

from hybrid_qp.rundir.columns import describe_columns

print(describe_columns())
