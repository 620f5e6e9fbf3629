"""One QP solve through qpsolvers: the backend's options, warm start, and failure as None."""
from __future__ import annotations

import numpy as np
from qpsolvers import available_solvers, solve_qp
from scipy import sparse

DEFAULT_SOLVER = "daqp"  # chosen by measurement (`bpm-control bench`)
SOLVER_OPTIONS = {
    "osqp": dict(eps_abs=1e-6, eps_rel=1e-6, polishing=False, max_iter=4000),
    "proxqp": dict(eps_abs=1e-6, eps_rel=1e-9, max_iter=10_000),
}
WARM_STARTED = {"osqp", "proxqp"}
SPARSE_ONLY = {"osqp", "clarabel", "scs", "ecos", "highs", "piqp"}


class QPSolver:
    """min ½xᵀPx + cᵀx s.t. Gx ≤ h, lb ≤ x ≤ ub with one qpsolvers backend."""

    def __init__(self, solver: str = DEFAULT_SOLVER) -> None:
        if solver not in available_solvers:
            raise ValueError(f"QP solver {solver!r} is not installed; available: {', '.join(available_solvers)}")
        self.name = solver
        self.warm_start: np.ndarray | None = None

    def solve(self, P: np.ndarray, c: np.ndarray, G: np.ndarray, h: np.ndarray, lb: np.ndarray,
              ub: np.ndarray) -> np.ndarray | None:
        """The minimiser, or None when the backend fails or reports infeasibility."""
        kwargs = dict(SOLVER_OPTIONS.get(self.name, {}))
        if self.name in WARM_STARTED and self.warm_start is not None and len(self.warm_start) == len(c):
            kwargs["initvals"] = self.warm_start
        if self.name in SPARSE_ONLY:
            P, G = sparse.csc_matrix(P), sparse.csc_matrix(G)
        try:
            z = solve_qp(P, c, G, h, lb=lb, ub=ub, solver=self.name, **kwargs)
        except Exception:  # noqa: BLE001 — a solver failure is handled like infeasibility
            return None
        if z is None or not np.all(np.isfinite(z)):
            return None
        return z
