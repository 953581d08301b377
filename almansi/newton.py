"""Modified Newton iteration with factorization reuse.

Solves R(U) = 0 by U <- U - J^{-1} R.  The factorization of J is the expensive part
(dozens of back-solves' worth), so a :class:`NewtonSolver` keeps it across iterations
and across calls (time steps) and refactors only when the iteration stops contracting
fast: when the update shrinks by less than rho_max per iteration, or so slowly that
the tolerance would not be reached within the iteration budget, or at a new pattern.  With a fresh Jacobian every iteration this is plain Newton.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class NewtonFailure(RuntimeError):
    """Newton did not converge in the allowed iterations."""


@dataclass
class NewtonStats:
    iterations: int = 0
    factorizations: int = 0
    residual: float = np.inf


@dataclass
class NewtonSolver:
    linear: object                 # a linear solver with .factor(A) -> object with .solve(b)
    tol: float = 1e-9              # on max |dU| relative to 1 + max |U|
    max_iter: int = 12
    rho_max: float = 0.5           # refactor when the iteration contracts slower
    reuse: bool = True
    _factor: object = field(default=None, repr=False)
    _pattern_id: int = field(default=-1, repr=False)
    total_factorizations: int = 0

    def invalidate(self):
        """Forget the stored factorization (new mesh or new operator)."""
        self._factor = None

    def solve(self, assemble, U: np.ndarray, pattern_id: int = 0):
        """Iterate from ``U`` (updated in place); ``assemble(U) -> (A csr, R)``.

        Returns :class:`NewtonStats`.  Raises :class:`NewtonFailure`.
        """
        if pattern_id != self._pattern_id:
            self._factor, self._pattern_id = None, pattern_id
        stats = NewtonStats()
        need_factor = self._factor is None or not self.reuse
        du_prev = None
        for it in range(1, self.max_iter + 1):
            A, R = assemble(U)
            r = float(np.max(np.abs(R)))
            if not np.isfinite(r):
                raise NewtonFailure("residual is not finite")
            if need_factor:
                self._factor = self.linear.factor(A)
                stats.factorizations += 1
                self.total_factorizations += 1
            dU = self._factor.solve(R)
            U -= dU
            stats.iterations, stats.residual = it, r
            du = float(np.max(np.abs(dU)))
            if not np.isfinite(du):
                raise NewtonFailure("Newton update is not finite")
            tol_abs = self.tol * (1.0 + float(np.max(np.abs(U))))
            if du <= tol_abs:
                return stats
            need_factor = not self.reuse
            if du_prev is not None and not need_factor:
                rho = du / du_prev
                if rho >= self.rho_max:
                    need_factor = True
                else:
                    # iterations this contraction still needs to reach the tolerance
                    remaining = np.log(tol_abs / du) / np.log(rho)
                    need_factor = it + remaining > self.max_iter - 1
            du_prev = du
        raise NewtonFailure(f"no convergence in {self.max_iter} iterations "
                            f"(last residual {stats.residual:.3e})")
