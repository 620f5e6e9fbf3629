"""One QP solve: DAQP directly, OSQP through one persistent warm-started problem
(`osqp_problem.py`), any other backend through qpsolvers; the backend's options, warm start, and
failure as None.

Infeasibility and a backend exception both give None (the controller then recovers or brakes),
but they are told apart: an exception is counted and its first text kept, so that a broken install
reads as solver errors, never as an arm that cannot move."""

from __future__ import annotations

from typing import Any

import daqp
import numpy as np
from qpsolvers import available_solvers, solve_qp
from scipy import sparse

from bpm_control.controllers.osqp_problem import WarmOSQP

DEFAULT_SOLVER = "daqp"  # chosen by measurement (`bpm-control bench`)
SOLVER_OPTIONS = {
    "osqp": dict(eps_abs=1e-6, eps_rel=1e-6, polishing=False, max_iter=4000),
    "proxqp": dict(eps_abs=1e-6, eps_rel=1e-9, max_iter=10_000),
}
WARM_STARTED = {"proxqp"}  # through qpsolvers' initvals (OSQP's own problem starts from its last solution)
SPARSE_ONLY = {"clarabel", "scs", "ecos", "highs", "piqp"}
# ProxQP's primal-infeasibility test compares ‖Gᵀy‖ with an absolute threshold, and the margin rows
# (J_d·dt) have entries of 1e-5: it declares steps infeasible that DAQP solves. The same rows scaled
# to a largest entry of 1 are the same constraints
ROW_SCALED = {"proxqp"}
ROW_SCALE_FLOOR = 1e-12  # a row no joint can change is left as it is


class SolverFailure(RuntimeError):
    """Every QP solve of a run raised: the backend is broken, and the run measures nothing."""


# min (x0−1)² + (x1−2)² s.t. x0 + x1 ≤ 2: the minimiser (0.5, 1.5); a backend must solve it to be used
PROBE_P, PROBE_C = 2.0 * np.eye(2), np.array([-2.0, -4.0])
PROBE_G, PROBE_H = np.array([[1.0, 1.0]]), np.array([2.0])
PROBE_SOLUTION = np.array([0.5, 1.5])
PROBE_TOLERANCE = 1e-4


def backend_solve(
    name: str, P: Any, c: np.ndarray, G: Any, h: np.ndarray, lb: np.ndarray, ub: np.ndarray, **options: Any
) -> np.ndarray | None:
    """One call of backend `name`: DAQP directly, OSQP through its persistent problem (`problem`, a
    WarmOSQP), any other through qpsolvers. DAQP gets the problem laid out as qpsolvers lays it out
    (the simple bounds first, then the rows), so its result is the same bit for bit without
    qpsolvers' problem checks and copies (a third of a step's solve time)."""
    if name == "osqp" and "problem" in options:
        return options["problem"].solve(P, c, G, h, lb, ub)
    if name != "daqp":
        return solve_qp(P, c, G, h, lb=lb, ub=ub, solver=name, **options)
    n, m = len(c), len(h)
    upper, lower = np.empty(n + m), np.full(n + m, -1e30)
    upper[:n], upper[n:], lower[:n] = ub, h, lb
    x, _, exitflag, _ = daqp.solve(P, c, G, upper, lower, np.zeros(n + m, dtype=np.intc))
    return np.asarray(x) if exitflag > 0 else None


class QPSolver:
    """min ½xᵀPx + cᵀx s.t. Gx ≤ h, lb ≤ x ≤ ub with one qpsolvers backend.

    `errors` counts the solves in which the backend raised; `first_error` and `last_error` keep the
    first and the latest exception's text (a caller compares `errors` before and after its solves)."""

    def __init__(self, solver: str = DEFAULT_SOLVER) -> None:
        if solver not in available_solvers:
            raise ValueError(
                f"QP solver {solver!r} is not installed; available: {', '.join(available_solvers)}"
            )
        self.name = solver
        self.osqp = WarmOSQP(**SOLVER_OPTIONS["osqp"]) if solver == "osqp" else None
        self.warm_start: np.ndarray | None = None
        self.errors = 0
        self.first_error: str | None = None
        self.last_error: str | None = None
        self._probe()

    def _probe(self) -> None:
        """Refuse a backend that cannot solve a 2×2 QP, naming it (before any control step)."""
        inf = np.full(2, np.inf)
        z = self.solve(PROBE_P, PROBE_C, PROBE_G, PROBE_H, -inf, inf)
        if z is None or np.abs(z - PROBE_SOLUTION).max() > PROBE_TOLERANCE:
            why = (self.errors and self.last_error) or (
                f"it returned {None if z is None else z.tolist()}, not {PROBE_SOLUTION.tolist()}"
            )
            raise ValueError(f"QP solver {self.name!r} cannot solve a 2×2 test QP: {why}")
        self.errors, self.first_error, self.last_error = 0, None, None

    def solve(
        self, P: np.ndarray, c: np.ndarray, G: np.ndarray, h: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> np.ndarray | None:
        """The minimiser, or None when the backend raises (counted) or reports infeasibility."""
        kwargs: dict[str, Any] = (
            {"problem": self.osqp} if self.osqp is not None else dict(SOLVER_OPTIONS.get(self.name, {}))
        )
        if self.name in WARM_STARTED and self.warm_start is not None and len(self.warm_start) == len(c):
            kwargs["initvals"] = self.warm_start
        if self.name in ROW_SCALED and len(h):
            largest = np.abs(G).max(axis=1)
            scale = np.where(largest > ROW_SCALE_FLOOR, largest, 1.0)
            G, h = G / scale[:, None], h / scale
        if self.name in SPARSE_ONLY:
            P, G = sparse.csc_matrix(P), sparse.csc_matrix(G)
        try:
            z = backend_solve(self.name, P, c, G, h, lb, ub, **kwargs)
        except Exception as exc:  # noqa: BLE001 — any backend failure; counted, never taken for infeasibility
            self.errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            self.first_error = self.first_error or self.last_error
            return None
        if z is None or not np.all(np.isfinite(z)):
            return None
        return z
