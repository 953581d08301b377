"""Modified Newton iteration with factorization reuse and Anderson acceleration.

Solves R(U) = 0 by the fixed-point map U -> U + g(U), g = -J^{-1} R with J a stored
factorization.  The factorization of J is the expensive part (dozens of back-solves'
worth), so a :class:`NewtonSolver` keeps it across iterations and across calls (time
steps) and refactors only when that can help: when the iteration contracts slower than
``rho_max`` per iteration, or too slowly to meet the tolerance within the iteration
budget, and the factorization is older than the last iteration.

Convergence: the update is below ``tol`` (relative to 1 + max |U|), or the error it
leaves, estimated from the contraction rate rho of the last two updates as
rho / (1 - rho) |update|, is.

The map may contain more than the Jacobian knows about (on a moving mesh the geometry
follows the latest iterate, see :mod:`almansi.stepping.stepper`); its slow linear modes are
removed by Anderson acceleration of depth ``anderson`` (0 turns it off):

    U_{k+1} = U_k + g_k - (dU + dG) gamma,   gamma = argmin || g_k - dG gamma ||_2

with dU, dG the differences of the last iterates and updates.
"""
from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, field

import numpy as np
from almansi.errors import NewtonFailure


#: Refactor when the iteration contracts slower than this per iteration.
RHO_MAX = 0.5
#: Depth of the Anderson acceleration (0: off).
ANDERSON_DEPTH = 4
#: Refactorizations allowed in one call.
MAX_REFACTOR = 4


@dataclass
class NewtonStats:
    iterations: int = 0
    factorizations: int = 0
    residual: float = np.inf


@dataclass
class NewtonSolver:
    """The modified Newton iteration (module docstring).

    ``tol`` (on max |g| relative to 1 + max |U|) and ``max_iter`` are the case's
    (:meth:`almansi.config.schema.Case.newton_tolerance`, ``solver.newton_max_iter``)
    and have no default here; the other controls are not case settings.
    """
    linear: object                 # a linear solver with .factor(A) -> object with .solve(b)
    _: KW_ONLY
    tol: float
    max_iter: int
    rho_max: float = RHO_MAX
    reuse: bool = True             # keep the factorization across iterations and calls
    anderson: int = ANDERSON_DEPTH
    max_refactor: int = MAX_REFACTOR
    _factor: object = field(default=None, repr=False)
    _pattern_id: int = field(default=-1, repr=False)
    _matrix: object = field(default=None, repr=False)   # the matrix behind _factor
    total_factorizations: int = 0

    def invalidate(self):
        """Forget the stored factorization (new mesh or new operator)."""
        self._factor = None
        self._matrix = None

    def stored_matrix(self, pattern_id: int):
        """The matrix whose factorization is kept for the next call with ``pattern_id``
        (None when there is none), so that a restarted run can rebuild the same state."""
        if self._factor is None or not self.reuse or pattern_id != self._pattern_id:
            return None
        return self._matrix

    def adopt_matrix(self, A, pattern_id: int) -> None:
        """Factor ``A`` and keep it as the stored factorization for ``pattern_id``, as if
        it had been factored by an earlier call (counted in no statistics)."""
        self._factor, self._matrix, self._pattern_id = self.linear.factor(A), A, pattern_id

    def solve(self, assemble, U: np.ndarray, pattern_id: int = 0, shift=None):
        """Iterate from ``U`` (updated in place); ``assemble(U, jacobian: bool) -> (A, R)``
        (A may be None when the Jacobian is not asked for).

        ``shift``, optional ``(positions, values)``: added to the stored values of every
        Jacobian before it is factored (a copy; the residual is untouched, so the root
        is that of R), see :func:`almansi.solve.regularize.stokes_shift`.

        Returns :class:`NewtonStats`.  Raises :class:`NewtonFailure`.
        """
        if pattern_id != self._pattern_id:
            self._factor, self._matrix, self._pattern_id = None, None, pattern_id
        stats = NewtonStats()
        need_factor = self._factor is None or not self.reuse
        fresh = False                 # factorization made at this iteration
        g_prev = None
        hist_u, hist_g = [], []
        for it in range(1, self.max_iter + 1):
            A, R = assemble(U, need_factor)
            r = float(np.max(np.abs(R)))
            if not np.isfinite(r):
                raise NewtonFailure("residual is not finite")
            if need_factor:
                if shift is not None:
                    A = A.copy()
                    A.data[shift[0]] += shift[1]
                self._factor, self._matrix = self.linear.factor(A), A
                stats.factorizations += 1
                self.total_factorizations += 1
                hist_u, hist_g = [], []
                fresh = True
            else:
                fresh = False
            g = -self._factor.solve(R)
            stats.iterations, stats.residual = it, r
            du = float(np.max(np.abs(g)))
            if not np.isfinite(du):
                raise NewtonFailure("Newton update is not finite")
            tol_abs = self.tol * (1.0 + float(np.max(np.abs(U))))
            step = self._accelerate(U, g, hist_u, hist_g)
            U += step
            if du <= tol_abs:
                return stats
            # The iteration contracts by rho per step, so the error left after this
            # update is about rho / (1 - rho) du: stop once that meets the tolerance
            # (saves the solve that would only confirm it).
            if g_prev is not None and not fresh:
                rho = du / g_prev
                if rho < self.rho_max and rho / (1.0 - rho) * du <= tol_abs:
                    return stats
            need_factor = not self.reuse
            if g_prev is not None and not need_factor and not fresh \
                    and stats.factorizations < self.max_refactor:
                rho = du / g_prev
                if rho >= self.rho_max:
                    need_factor = True
                else:
                    remaining = np.log(tol_abs / du) / np.log(rho)
                    need_factor = it + remaining > self.max_iter - 1
            g_prev = du
        raise NewtonFailure(f"no convergence in {self.max_iter} iterations "
                            f"(last residual {stats.residual:.3e})")

    def _accelerate(self, U, g, hist_u, hist_g):
        """The Anderson-mixed update for iterate U with plain update g."""
        if self.anderson <= 0:
            return g
        hist_u.append(U.copy())
        hist_g.append(g.copy())
        if len(hist_u) > self.anderson + 1:
            hist_u.pop(0)
            hist_g.pop(0)
        if len(hist_u) < 2:
            return g
        dU = np.stack([hist_u[i + 1] - hist_u[i] for i in range(len(hist_u) - 1)], 1)
        dG = np.stack([hist_g[i + 1] - hist_g[i] for i in range(len(hist_g) - 1)], 1)
        gamma = np.linalg.lstsq(dG, g, rcond=1e-12)[0]
        return g - (dU + dG) @ gamma
