"""Feed 1,000 random states to the driver and compare with Python (step + hocbf.qp)."""

import numpy as np
from my_filter import FILTER  # the file next to this one

from hocbf.export import Export, run_driver
from hocbf.qp import QP, solve_qp

export = Export.load("disc-export")
rng = np.random.default_rng(0)
N = 1000
rows = np.column_stack(
    [
        np.zeros(N),
        rng.normal(size=(N, 4)),
        3 * rng.normal(size=(N, 2)),
        np.tile([0.3, 0.2, 0.5], (N, 1)),
    ]
)
rows.astype("<f8").tofile("rows.f64")
result = run_driver(export, rows)

worst, same = 0.0, 0
for row, u_c, status in zip(rows, result.u, result.status, strict=True):
    H, f, At, bl, bu, *_ = (
        np.asarray(o, float)
        for o in FILTER["step_function"](
            row[0], row[1:5], row[5:7], [-2, -2], [2, 2], [0, 0], [0, 0], row[7:], []
        )
    )
    sol = solve_qp(QP(H, f.ravel(), At.T.copy(), bl.ravel()[2:], bl.ravel()[:2], bu.ravel()[:2]))
    code = {"optimal": 0, "infeasible": 1}.get(sol.status.value, 3)
    same += code == status
    if code == 0:
        worst = max(worst, np.abs(np.clip(sol.u, -2, 2) - u_c).max())
print(f"statuses equal on {same}/{N} rows; max |u_C - u_Python| on optimal rows: {worst:.1e}")
