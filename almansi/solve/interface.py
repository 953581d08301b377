"""The interface of the sparse direct solvers of the monolithic Newton systems.

The systems are saddle-point matrices ``[[K, B^T], [B, 0]]`` (P2 velocity / P1 pressure,
plus any extra fields), non-symmetric in value, structurally symmetric, with a zero
pressure diagonal and a few Dirichlet rows replaced by identity rows.  A backend is a
:class:`LinearSolver` subclass registered in :data:`linear_solvers` under one of the
names of :data:`almansi.config.registry.LINEAR_SOLVERS` (:mod:`almansi.solve.superlu`,
:mod:`almansi.solve.pardiso`); :func:`make_solver` creates one by name.

Usage::

    solver = make_solver("superlu", precision="double")   # once per run: it caches orderings
    lu = solver.factor(J)                    # J: scipy.sparse CSR
    dx = lu.solve(-r)
    lu.refactor(J_new)                       # new values, same pattern
    dx = lu.solve(-r_new)

Orderings (and, for SuperLU, the permutation/scaling index maps) are cached per sparsity
pattern inside the solver object, keyed on shape, nnz and a CRC of ``indptr``/``indices``
(verified against the stored pattern), so a new Jacobian on the same mesh never pays for
the ordering again.  The first solve after every factorization is checked
(:func:`residual_check`); what a backend does when the check fails is its own.
"""
from __future__ import annotations

import time
import zlib
from collections import OrderedDict

import numpy as np
import scipy.sparse as sp

from almansi.config.registry import Registry
from almansi.errors import LinearSolverError

__all__ = [
    "LinearSolverError",
    "LinearSolver",
    "Factorization",
    "linear_solvers",
    "make_solver",
    "residual_check",
]

#: Accepted relative residual of a checked solve (:func:`residual_check`).
RTOL = 1e-8
#: Accepted normwise backward error of a checked solve on an ill-conditioned matrix.
BTOL = 1e-12
#: Sparsity patterns whose orderings a solver keeps (a remesh brings a new one; the
#: old ones are dropped least recently used first).
PATTERN_CACHE_SIZE = 4

#: Registry of linear-solver backends (name -> LinearSolver subclass).  The backends
#: register themselves when :mod:`almansi.solve` is imported.
linear_solvers = Registry("linear solver")


def make_solver(name: str, **opts) -> "LinearSolver":
    """Create the linear solver registered under ``name`` with backend options ``opts``.

    An unknown name raises :class:`almansi.config.registry.UnknownName` listing the valid names.
    """
    cls = linear_solvers.get(name)
    return cls(**opts)


# ---------------------------------------------------------------------------------------
# sparsity patterns
# ---------------------------------------------------------------------------------------

def _as_csr(A) -> sp.csr_matrix:
    if not sp.issparse(A):
        raise LinearSolverError(f"expected a scipy.sparse matrix, got {type(A).__name__}")
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise LinearSolverError(f"matrix must be square, got shape {A.shape}")
    if A.format != "csr":
        A = sp.csr_matrix(A)
    if A.dtype != np.float64:
        if np.iscomplexobj(A.data):
            raise LinearSolverError("complex matrices are not supported")
        A = A.astype(np.float64)
    if not A.has_canonical_format:
        A = A.copy()
        A.sum_duplicates()          # also sorts the column indices
    return A


def _pattern_key(A: sp.csr_matrix) -> tuple:
    ip = np.ascontiguousarray(A.indptr)
    ix = np.ascontiguousarray(A.indices)
    return (A.shape, A.nnz, zlib.crc32(ip.view(np.uint8)), zlib.crc32(ix.view(np.uint8)))


class _Pattern:
    """Everything that depends on a sparsity pattern only (not on the values)."""

    def __init__(self, key, A: sp.csr_matrix):
        self.key = key
        self.indptr = A.indptr.copy()
        self.indices = A.indices.copy()
        self.data: dict = {}        # backend-specific cached objects
        self.ordering_seconds = 0.0

    def matches(self, A: sp.csr_matrix) -> bool:
        return (np.array_equal(self.indptr, A.indptr)
                and np.array_equal(self.indices, A.indices))


class _PatternCache:
    """A small LRU cache of :class:`_Pattern` objects."""

    def __init__(self, maxsize: int):
        self.maxsize = maxsize
        self._items: OrderedDict = OrderedDict()
        self.hits = 0
        self.misses = 0

    def lookup(self, A: sp.csr_matrix) -> tuple[_Pattern, bool]:
        key = _pattern_key(A)
        pat = self._items.get(key)
        if pat is not None and pat.matches(A):
            self._items.move_to_end(key)
            self.hits += 1
            return pat, True
        self.misses += 1
        pat = _Pattern(key, A)
        self._items[key] = pat
        while len(self._items) > self.maxsize:
            self._items.popitem(last=False)
        return pat, False

    def __len__(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        self._items.clear()


# ---------------------------------------------------------------------------------------
# the residual check and the common interface
# ---------------------------------------------------------------------------------------

def residual_check(A, x, b, rtol, btol):
    """(ok, relative residual, normwise backward error) of a solution of A x = b.

    A solve is accepted when the relative residual ``|r|_2 / |b|_2`` is at most ``rtol``,
    or, on an ill-conditioned matrix where that is out of reach, when it is at most
    ``100 rtol`` and the normwise backward error ``|r|_inf / (|A|_inf |x|_inf + |b|_inf)``
    is at most ``btol`` (pivot growth shows as a large backward error; ill-conditioning
    alone does not).  A singular matrix gives a huge solution with a tiny backward error
    but a large residual, and is rejected.
    """
    if not np.all(np.isfinite(x)):
        return False, np.inf, np.inf
    r = A @ x - b
    nb = np.linalg.norm(b)
    rel = np.linalg.norm(r) / nb if nb > 0 else np.linalg.norm(r)
    anorm = abs(A).sum(axis=1).max() if A.nnz else 0.0
    denom = anorm * np.abs(x).max() + np.abs(b).max()
    bwd = np.abs(r).max() / denom if denom > 0 else 0.0
    ok = rel <= rtol or (rel <= 100.0 * rtol and bwd <= btol)
    return bool(ok), float(rel), float(bwd)


class Factorization:
    """A factorized matrix.  Created by :meth:`LinearSolver.factor`.

    Attributes
    ----------
    shape, nnz_factor
        Matrix shape; entries stored in the factors (SuperLU: nnz(L) + nnz(U); PARDISO:
        its reported factor size).
    factor_seconds, solve_seconds
        Cumulative wall-clock time of all numeric factorizations (first and refactors)
        and of all solves.
    n_factor, n_refactor, n_solve
        Number of numeric factorizations (including refactorizations), of those done by
        :meth:`refactor`, and of solves (a 2-D right-hand side counts once).
    ordering, ordering_seconds
        Fill-reducing ordering used and the time spent computing it for this object
        (0 when it came from the solver's pattern cache).
    last_residual, last_backward_error
        Relative residual and normwise backward error of the checked first solve after
        the latest factorization (``None`` until then).
    precision
        ``"double"`` or ``"single"``: the floating-point type of the factors.
    """

    shape: tuple
    nnz_factor: int
    precision: str = "double"

    def __init__(self):
        self.factor_seconds = 0.0
        self.solve_seconds = 0.0
        self.n_factor = 0
        self.n_refactor = 0
        self.n_solve = 0
        self.ordering = ""
        self.ordering_seconds = 0.0
        self.last_residual = None
        self.last_backward_error = None

    def solve(self, b) -> np.ndarray:
        """Solve ``A x = b`` for a 1-D ``b`` (n,) or a 2-D ``b`` (n, k)."""
        b = np.asarray(b)
        if b.ndim not in (1, 2) or b.shape[0] != self.shape[0]:
            raise LinearSolverError(f"right-hand side of shape {b.shape} does not match "
                                    f"a matrix of shape {self.shape}")
        if np.iscomplexobj(b):
            raise LinearSolverError("complex right-hand sides are not supported")
        b = np.asarray(b, dtype=np.float64)
        t0 = time.perf_counter()
        x = self._solve(b)
        self.solve_seconds += time.perf_counter() - t0
        self.n_solve += 1
        return x

    def refactor(self, A) -> "Factorization":
        """Refactor in place with new values ``A`` on the same sparsity pattern.

        Reuses the ordering and symbolic data (PARDISO: numeric phase only).  A matrix
        with a different pattern is accepted too and gets a full factorization (the
        solver's pattern cache still applies; the shape may change).  Returns ``self``.
        """
        A = _as_csr(A)
        t0 = time.perf_counter()
        self._refactor(A)
        self.factor_seconds += time.perf_counter() - t0
        self.n_factor += 1
        self.n_refactor += 1
        return self

    def _solve(self, b):  # pragma: no cover - abstract
        raise NotImplementedError

    def _refactor(self, A):  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return (f"<{type(self).__name__} n={self.shape[0]} fill={self.nnz_factor} "
                f"ordering={self.ordering} factors={self.n_factor} solves={self.n_solve}>")


class LinearSolver:
    """A sparse direct solver backend; caches orderings per sparsity pattern.

    Attributes ``n_orderings`` (orderings computed), ``ordering_seconds`` (time spent on
    them) and ``cache_hits`` (factorizations that reused a cached pattern).
    """

    name = ""

    def __init__(self, *, check: bool = True, rtol: float = RTOL, btol: float = BTOL,
                 cache_size: int = PATTERN_CACHE_SIZE):
        self.check = check
        self.rtol = rtol
        self.btol = btol
        self._patterns = _PatternCache(cache_size)
        self.n_orderings = 0
        self.ordering_seconds = 0.0
        self.coordinates = None
        self.groups = None
        self.priority = None

    def set_coordinates(self, xy, *, groups=None, priority=None) -> None:
        """Positions ``(n, 2)`` of the unknowns of the matrices to come, and optionally
        their ``groups`` and elimination ``priority`` ``(n,)`` (see
        :func:`almansi.solve.ordering.metis_ordering`): the fill-reducing ordering
        uses them for a matrix of that size (an ordering once made for a pattern is
        kept)."""
        self.coordinates = None if xy is None else np.asarray(xy, float)
        self.groups = None if groups is None else np.asarray(groups)
        self.priority = None if priority is None else np.asarray(priority)

    def options(self) -> dict:
        """The settings this solver was made with (name -> value), as
        :func:`make_solver` would take them."""
        return dict(check=self.check, rtol=self.rtol, btol=self.btol,
                    cache_size=self._patterns.maxsize)

    @property
    def cache_hits(self) -> int:
        return self._patterns.hits

    def clear_cache(self) -> None:
        """Forget all cached orderings."""
        self._patterns.clear()

    def factor(self, A) -> Factorization:
        """Factor the square sparse matrix ``A`` (converted to CSR float64 if needed)."""
        A = _as_csr(A)
        pattern, _ = self._patterns.lookup(A)
        t0 = time.perf_counter()
        f = self._factor(A, pattern)
        f.factor_seconds += time.perf_counter() - t0 - f.ordering_seconds
        f.n_factor += 1
        return f

    def _pattern_for(self, A: sp.csr_matrix) -> _Pattern:
        return self._patterns.lookup(A)[0]

    def _factor(self, A, pattern) -> Factorization:  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<{type(self).__name__} '{self.name}'>"

