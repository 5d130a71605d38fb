"""QP layer: problem data, solver adapters, verification and the least-violation fallback.

The only place in hocbf that knows a QP solver's format. Build a :class:`QP`
(``A u >= c``, box bounds), call :func:`solve_qp`, read the verified
:class:`QPSolution`. Optional backends are imported only when first used.
"""

from hocbf.qp.backends import SOLVERS, UnknownSolverError, available_solvers
from hocbf.qp.problem import QP, QPError, QPSolution, QPStatus
from hocbf.qp.solve import solve_qp
from hocbf.qp.verify import (
    PRIMAL_TOL,
    ROW_NORM_FLOOR,
    VerificationError,
    certify_infeasible,
    closest_least_violation,
    data_fault,
    least_violation,
    residual,
    row_scales,
)

__all__ = [
    "PRIMAL_TOL",
    "QP",
    "ROW_NORM_FLOOR",
    "SOLVERS",
    "QPError",
    "QPSolution",
    "QPStatus",
    "UnknownSolverError",
    "VerificationError",
    "available_solvers",
    "certify_infeasible",
    "closest_least_violation",
    "data_fault",
    "least_violation",
    "residual",
    "row_scales",
    "solve_qp",
]
