"""The SuperLU backend: :func:`scipy.sparse.linalg.splu` on a symmetrically permuted,
equilibrated matrix (registered as ``"superlu"``, always available).

The fill-reducing permutation is a nested dissection of the graph of ``A + A^T``
(:mod:`almansi.solve.ordering`): METIS, on the quotient graph of the problem's groups of
unknowns when :meth:`LinearSolver.set_coordinates` gave them (the Stokes scene).  The matrix is scaled by a few Ruiz equilibration sweeps
(:mod:`almansi.solve.equilibrate`) before factoring, so that the small threshold ``diag_pivot_thresh=0.001`` keeps nearly all
pivots on the diagonal (off-diagonal pivots destroy the nested-dissection ordering).
The first solve after every factorization checks the residual; a failed check switches
that sparsity pattern to the safe setting (COLAMD with partial pivoting) for good.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from almansi.config.registry import FACTOR_PRECISIONS
from almansi.errors import LinearSolverError
from almansi.solve.equilibrate import ruiz_scaling
from almansi.solve.interface import Factorization, LinearSolver, linear_solvers, residual_check
from almansi.solve.ordering import BALANCE, LEAF_SIZE, SYMMETRIC_ORDERINGS, fill_reducing_ordering

__all__ = ["SuperLUSolver", "PRECISIONS"]

#: Floating-point precisions of the SuperLU factors.
PRECISIONS = FACTOR_PRECISIONS

#: Relative pivoting threshold of the symmetric-ordering path: small enough that, on
#: the equilibrated matrix, nearly every pivot stays on the diagonal.
DIAG_PIVOT_THRESH = 0.001
#: Ruiz equilibration sweeps before factoring.
RUIZ_SWEEPS = 2
#: Largest relative error of a single-precision solve (one refinement step measures it)
#: before the matrix is refactored in double precision.  The error only adds to the
#: contraction rate of the modified Newton iteration (which refactors above 0.5); the
#: Stokes scene's matrices, with the pseudo-mass of almansi.solve.regularize, measure
#: 7e-5 to 5e-3 at 64-150 surface nodes (docs/notes/2026-12-17-stokes-cost.md), those of
#: Re > 0 about 1e-5.
SINGLE_RTOL = 1e-2


class _SuperLUMaps:
    """Pattern-only index maps of the SuperLU backend."""

    def __init__(self, A: sp.csr_matrix, perm: np.ndarray):
        self.perm = perm
        # structure of P A P^T in CSC and where each of its entries comes from
        pos = sp.csr_matrix((np.arange(A.nnz, dtype=np.int64), A.indices, A.indptr),
                            shape=A.shape)
        pp = pos[perm][:, perm].tocsc()
        pp.sort_indices()
        self.src = pp.data.astype(np.int64)
        self.p_indices = pp.indices
        self.p_indptr = pp.indptr
        self.fallback = False   # set when the threshold-pivoting check failed
        self.double = False     # set when a single-precision factorization was not enough


@linear_solvers.register("superlu")
class SuperLUSolver(LinearSolver):
    """scipy's SuperLU with a cached symmetric nested-dissection ordering.

    Options
    -------
    ordering : ``"auto"`` (default: METIS, with the groups, priorities and positions
        :meth:`set_coordinates` gave; ``"nd"`` if pymetis cannot be imported),
        ``"metis"``, ``"nd"``, ``"rcm"``, ``"natural"`` — a
        symmetric permutation applied
        as ``P A P^T`` then ``splu(permc_spec="NATURAL", options={"SymmetricMode": True})``;
        or ``"colamd"``: SuperLU's own column ordering with its default options (the
        plain ``splu(A)``), also the fallback after a failed residual check.
    diag_pivot_thresh : threshold of the symmetric-ordering path (default
        :data:`DIAG_PIVOT_THRESH`).
    scale : Ruiz equilibration sweeps before factoring (default :data:`RUIZ_SWEEPS`;
        0 disables).
    precision : required, the case's ``machine.factor_precision``: ``"double"`` or
        ``"single"``: the factors are computed and
        applied in float32 (half the memory traffic of a back-solve; solutions to about
        1e-5 relative on almansi's matrices).  Meant for a modified Newton iteration,
        whose double-precision residual corrects the solve's error at the next
        iteration.  The check of the first solve after a factorization then takes one
        step of iterative refinement, whose correction measures the relative error of
        the float32 solve (the solve itself is returned unrefined).  Above
        ``single_rtol`` (default :data:`SINGLE_RTOL`; an ill-conditioned matrix) the matrix is
        refactored in double precision, and so is every later one of its pattern.
    leaf_size, balance : options of :func:`almansi.solve.ordering.nested_dissection`.
    check, rtol, btol : residual check of the first solve after each factorization
        (see :func:`almansi.solve.interface.residual_check`); a failure refactors with
        COLAMD and partial pivoting and remembers that choice for the pattern.
    """

    name = "superlu"
    ORDERINGS = SYMMETRIC_ORDERINGS + ("colamd",)

    def __init__(self, *, precision: str, ordering: str = "auto",
                 diag_pivot_thresh: float = DIAG_PIVOT_THRESH, scale: int = RUIZ_SWEEPS,
                 leaf_size: int = LEAF_SIZE, balance: float = BALANCE,
                 single_rtol: float = SINGLE_RTOL, **common):
        super().__init__(**common)
        if ordering not in self.ORDERINGS:
            raise LinearSolverError(f"unknown SuperLU ordering '{ordering}' "
                                    f"(valid: {', '.join(self.ORDERINGS)})")
        if precision not in PRECISIONS:
            raise LinearSolverError(f"unknown precision '{precision}' "
                                    f"(valid: {', '.join(PRECISIONS)})")
        self.precision = precision
        self.single_rtol = float(single_rtol)
        self.ordering = ordering
        self.diag_pivot_thresh = float(diag_pivot_thresh)
        self.scale = int(scale)
        self.nd_opts = dict(leaf_size=leaf_size, balance=balance)

    def options(self) -> dict:
        opts = super().options()
        opts.update(precision=self.precision, ordering=self.ordering,
                    diag_pivot_thresh=self.diag_pivot_thresh, scale=self.scale,
                    single_rtol=self.single_rtol, **self.nd_opts)
        return opts

    def _maps(self, A, pattern) -> tuple[_SuperLUMaps, float]:
        key = ("superlu", self.ordering, tuple(sorted(self.nd_opts.items())))
        maps = pattern.data.get(key)
        if maps is not None:
            return maps, 0.0
        t0 = time.perf_counter()
        if self.ordering == "colamd":
            perm, used = np.arange(A.shape[0]), "colamd"
        else:
            n = A.shape[0]
            hints = {k: v for k, v in (("groups", self.groups), ("priority", self.priority))
                     if v is not None and v.shape == (n,)}
            perm, used = fill_reducing_ordering(A, self.ordering, xy=self.coordinates,
                                                **hints, **self.nd_opts)
        maps = _SuperLUMaps(A, np.asarray(perm, np.int64))
        maps.ordering = used
        maps.fallback = self.ordering == "colamd"
        seconds = time.perf_counter() - t0
        pattern.data[key] = maps
        self.n_orderings += 1
        self.ordering_seconds += seconds
        return maps, seconds

    def _factor(self, A, pattern):
        maps, seconds = self._maps(A, pattern)
        return _SuperLUFactorization(self, A, pattern, maps, seconds)


class _SuperLUFactorization(Factorization):

    def __init__(self, solver: SuperLUSolver, A, pattern, maps, ordering_seconds):
        super().__init__()
        self.solver = solver
        self.shape = A.shape
        self.ordering_seconds = ordering_seconds
        self._set(A, pattern, maps)

    def _set(self, A, pattern, maps):
        self._pattern = pattern
        self._maps = maps
        self._numeric(A)

    def _numeric(self, A):
        s, m = self.solver, self._maps
        n = A.shape[0]
        self._A = sp.csr_matrix((A.data.copy(), self._pattern.indices, self._pattern.indptr),
                                shape=A.shape)
        if s.scale > 0 and A.nnz:
            dr, dc, data = ruiz_scaling(A.data, self._pattern.indptr, self._pattern.indices,
                                        n, s.scale)
        else:
            dr = dc = None
            data = A.data
        single = s.precision == "single" and not m.double
        M = sp.csc_matrix((data[m.src].astype(np.float32) if single else data[m.src],
                           m.p_indices, m.p_indptr), shape=A.shape)
        self.precision = "single" if single else "double"
        if m.fallback:
            kw = dict(permc_spec="COLAMD", diag_pivot_thresh=1.0)
            self.ordering = "colamd"
        else:
            kw = dict(permc_spec="NATURAL", diag_pivot_thresh=s.diag_pivot_thresh,
                      options=dict(SymmetricMode=True))
            self.ordering = m.ordering
        try:
            lu = sla.splu(M, **kw)
        except RuntimeError as exc:
            if single:          # singular in float32 only, perhaps: try double
                m.double = True
                return self._numeric(A)
            raise LinearSolverError(f"SuperLU failed: {exc} (the matrix is singular)") from exc
        self._lu, self._dr, self._dc = lu, dr, dc
        self._nnz_factor = None
        self._pending_check = s.check

    @property
    def nnz_factor(self) -> int:
        """nnz(L) + nnz(U), computed on first access (it extracts the factors)."""
        if self._nnz_factor is None:
            self._nnz_factor = int(self._lu.L.nnz + self._lu.U.nnz)
        return self._nnz_factor

    def _apply(self, b):
        m = self._maps
        rhs = b if self._dr is None else (self._dr * b.T).T
        rhs = rhs[m.perm]
        if self.precision == "single":
            y = self._lu.solve(np.ascontiguousarray(rhs, dtype=np.float32)).astype(np.float64)
        else:
            y = self._lu.solve(np.ascontiguousarray(rhs))
        x = np.empty_like(y)
        x[m.perm] = y
        if self._dc is not None:
            x = (self._dc * x.T).T
        return x

    def _solve(self, b):
        x = self._apply(b)
        if self._pending_check and np.any(b):
            single = self.precision == "single"
            if single:
                # one step of refinement measures the error of the float32 solve:
                # |d| / |x| is what the modified Newton iteration would see as its
                # contraction rate with an exact Jacobian.  The solve is returned
                # unrefined, so that every solve with these factors is the same
                # function of b (a restored run repeats the original bit for bit).
                d = self._apply(b - self._A @ x)
                err = float(np.max(np.abs(d)) / max(float(np.max(np.abs(x))), 1e-300))
                _, rel, bwd = residual_check(self._A, x, b, self.solver.rtol, self.solver.btol)
                ok = bool(np.isfinite(err) and err <= self.solver.single_rtol)
            else:
                ok, rel, bwd = residual_check(self._A, x, b, self.solver.rtol,
                                               self.solver.btol)
            self.last_residual, self.last_backward_error = rel, bwd
            if not ok and single:
                # single precision is not enough for this matrix: double from now on
                self._maps.double = True
                x, ok, rel, bwd = self._refactor_and_solve(b)
            if not ok and not self._maps.fallback:
                # the small pivoting threshold was not safe for this matrix: remember that
                # for the pattern and refactor with COLAMD and partial pivoting.
                self._maps.fallback = True
                x, ok, rel, bwd = self._refactor_and_solve(b)
            if not ok:
                raise LinearSolverError(
                    f"SuperLU solve inaccurate: relative residual {rel:.2e}, backward "
                    f"error {bwd:.2e} (the matrix is singular or nearly so)")
            self._pending_check = False
        return x

    def _refactor_and_solve(self, b):
        """Refactor the stored matrix with the pattern's current choices (precision,
        pivoting) and solve ``b`` again, checked: ``(x, ok, rel, bwd)``."""
        t0 = time.perf_counter()
        self._numeric(self._A)
        self.factor_seconds += time.perf_counter() - t0
        self.n_factor += 1
        x = self._apply(b)
        ok, rel, bwd = residual_check(self._A, x, b, self.solver.rtol, self.solver.btol)
        self.last_residual, self.last_backward_error = rel, bwd
        return x, ok, rel, bwd

    def _refactor(self, A):
        if self._pattern.matches(A):
            self._numeric(A)
        else:
            pattern = self.solver._pattern_for(A)
            maps, seconds = self.solver._maps(A, pattern)
            self.ordering_seconds += seconds
            self.shape = A.shape
            self._set(A, pattern, maps)

