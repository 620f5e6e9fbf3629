"""OSQP kept across control steps: one `osqp.OSQP` problem per problem size, set up once and then
only updated and re-solved from its last solution.

OSQP factorises its KKT matrix at `setup`; `update` replaces the values of P, q, A, l and u when
their sparsity pattern stays the same. A step's rows vary in number (the near pairs), so the
constraint matrix here is dense with room for `capacity` rows: the simple bounds as an identity,
then the step's rows, then unused rows with bounds ±∞ (they constrain nothing). A step with more
rows than the room sets the problem up again with twice the room.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import osqp
from scipy import sparse

SOLVED = osqp.SolverStatus.OSQP_SOLVED


class WarmOSQP:
    """min ½xᵀPx + cᵀx s.t. Gx ≤ h, lb ≤ x ≤ ub, through one persistent OSQP problem per size n."""

    def __init__(self, **settings: Any) -> None:
        self.settings = {"verbose": False, "warm_starting": True, **settings}
        self.setups: dict[int, int] = {}  # per problem size n: how often it was set up from scratch
        self._problems: dict[int, _Problem] = {}

    def solve(
        self, P: np.ndarray, c: np.ndarray, G: np.ndarray, h: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> np.ndarray | None:
        """The minimiser, or None where OSQP does not report the problem solved."""
        n, m = len(c), len(h)
        problem = self._problems.get(n)
        if problem is None or m > problem.capacity:
            problem = _Problem(n, max(m, 2 * (problem.capacity if problem else 0), 1), self.settings)
            self._problems[n] = problem
            self.setups[n] = self.setups.get(n, 0) + 1
        return problem.solve(np.asarray(P, float), c, np.asarray(G, float).reshape(m, n), h, lb, ub)


class _Problem:
    """One OSQP problem of n variables with room for `capacity` rows beyond the bounds."""

    def __init__(self, n: int, capacity: int, settings: dict[str, Any]) -> None:
        self.n, self.capacity = n, capacity
        columns, rows = np.tril_indices(n)  # the lower triangle row by row = the upper column by column
        self._upper = (rows, columns)  # P's upper triangle in the order CSC stores it
        self._A = np.zeros((n + capacity, n))
        self._A[:n] = np.eye(n)
        self._l, self._u = np.full(n + capacity, -np.inf), np.full(n + capacity, np.inf)
        self.solver = osqp.OSQP()
        P0 = sparse.csc_matrix((np.ones(len(self._upper[0])), self._upper), shape=(n, n))
        A0 = _dense_csc(self._A + 1.0)  # every entry stored: the pattern updates may fill
        self.solver.setup(P0, np.zeros(n), A0, self._l, self._u, **settings)

    def solve(
        self, P: np.ndarray, c: np.ndarray, G: np.ndarray, h: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> np.ndarray | None:
        n, m = self.n, len(h)
        self._A[n : n + m] = G
        self._A[n + m :] = 0.0
        self._l[:n], self._u[:n] = lb, ub
        self._u[n : n + m] = h
        self._u[n + m :] = np.inf
        self.solver.update(
            Px=P[self._upper],
            q=c,
            Ax=self._A.T.ravel(),
            l=self._l,
            u=self._u,  # CSC: column-major
        )
        result = self.solver.solve()
        if result.info.status_val != SOLVED:
            return None
        return np.array(result.x)


def _dense_csc(A: np.ndarray) -> sparse.csc_matrix:
    """A as CSC with every entry stored (zeros included), column by column."""
    rows, cols = A.shape
    indices = np.tile(np.arange(rows), cols)
    indptr = np.arange(0, rows * cols + 1, rows)
    return sparse.csc_matrix((A.T.ravel(), indices, indptr), shape=A.shape)
