"""Sparsity pattern and element -> CSR scatter maps, built once per mesh.

Each block of the monolithic Jacobian is declared by the global row DOFs and column
DOFs of every element, ``rows (n_e, a)`` and ``cols (n_e, b)`` (-1 marks an absent
local DOF).  The CSR pattern is the union of all blocks; for each block the scatter map
``(n_e, a, b)`` gives the position in ``data`` of every local entry (-1 if absent), so an
assembly kernel adds its element matrix with ``data[map[e, i, j]] += K_e[i, j]``.  Blocks
are named (``"flow"``, ``"solid"``, ...) and so are their maps: ``pattern.maps["flow"]``.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp
from numba import njit


@dataclass(frozen=True, eq=False)
class Pattern:
    n: int                  # number of rows = columns
    indptr: np.ndarray      # (n + 1,) int32
    indices: np.ndarray     # (nnz,) int32, sorted within each row
    maps: MappingProxyType  # block name -> (n_e, a, b) int32 positions in data
    diag: np.ndarray        # (n,) int64 position of each diagonal entry (-1 if none)

    @property
    def nnz(self) -> int:
        return self.indices.size

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        """A CSR matrix sharing this pattern (no copy of ``data``)."""
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))


@njit(cache=True)
def _locate(indptr, indices, rows, cols, out):
    """Positions of (rows[e, i], cols[e, j]) in the CSR pattern by binary search.

    rows (n_e, a) int64, cols (n_e, b) int64 -> out (n_e, a, b) int32."""
    n_e, a = rows.shape
    b = cols.shape[1]
    for e in range(n_e):
        for i in range(a):
            r = rows[e, i]
            if r < 0:
                for j in range(b):
                    out[e, i, j] = -1
                continue
            lo0, hi0 = indptr[r], indptr[r + 1]
            for j in range(b):
                c = cols[e, j]
                if c < 0:
                    out[e, i, j] = -1
                    continue
                lo, hi = lo0, hi0
                while lo < hi:
                    mid = (lo + hi) >> 1
                    if indices[mid] < c:
                        lo = mid + 1
                    else:
                        hi = mid
                out[e, i, j] = lo


@njit(cache=True)
def _transpose(n, indptr, indices):
    """CSR structure of the transpose of an n x n pattern, ``indptr (n + 1,)``,
    ``indices (nnz,)`` int64; the rows of the result come out with sorted columns,
    since the rows of the input are visited in order."""
    count = np.zeros(n + 1, dtype=np.int64)
    for k in range(indptr[n]):
        count[indices[k] + 1] += 1
    t_ptr = np.cumsum(count)
    fill = t_ptr[:-1].copy()
    t_ind = np.empty(indptr[n], dtype=np.int64)
    for r in range(n):
        for k in range(indptr[r], indptr[r + 1]):
            c = indices[k]
            t_ind[fill[c]] = r
            fill[c] += 1
    return t_ptr, t_ind


@njit(cache=True)
def _row_columns(n, rows, cols):
    """CSR structure of the union of element blocks.

    rows (n_e, a), cols (n_e, b) int64, -1 padded -> (indptr (n + 1,), indices (nnz,))
    with sorted, unique columns in each row and the diagonal always present.  The
    columns of a row are gathered unsorted, then sorted by transposing twice (linear
    in nnz; no sort, whose compiled code would triple this kernel's compile time)."""
    n_e, a = rows.shape
    b = cols.shape[1]
    # elements touching each row
    count = np.zeros(n + 1, dtype=np.int64)
    for e in range(n_e):
        for i in range(a):
            r = rows[e, i]
            if r >= 0:
                count[r + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    elem = np.empty(start[-1], dtype=np.int64)
    for e in range(n_e):
        for i in range(a):
            r = rows[e, i]
            if r >= 0:
                elem[fill[r]] = e
                fill[r] += 1
    marker = np.full(n, -1, dtype=np.int64)
    indptr = np.zeros(n + 1, dtype=np.int64)
    buf = np.empty(start[-1] * b + n, dtype=np.int64)   # upper bound
    nnz = 0
    for r in range(n):
        marker[r] = r
        buf[nnz] = r
        nnz += 1
        for k in range(start[r], start[r + 1]):
            e = elem[k]
            for j in range(b):
                c = cols[e, j]
                if c >= 0 and marker[c] != r:
                    marker[c] = r
                    buf[nnz] = c
                    nnz += 1
        indptr[r + 1] = nnz
    t_ptr, t_ind = _transpose(n, indptr, buf)
    return _transpose(n, t_ptr, t_ind)


def _padded(a: np.ndarray, width: int) -> np.ndarray:
    out = np.full((a.shape[0], width), -1, dtype=np.int64)
    out[:, :a.shape[1]] = a
    return out


def build_pattern(n: int, blocks: dict) -> Pattern:
    """Union CSR pattern of the named ``blocks = {name: (rows, cols), ...}`` (diagonal
    always included) and the scatter map of each, under the same name."""
    if not blocks:
        raise ValueError("a pattern needs at least one block")
    wa = max(r.shape[1] for r, _ in blocks.values())
    wb = max(c.shape[1] for _, c in blocks.values())
    rows = np.vstack([_padded(r, wa) for r, _ in blocks.values()])
    cols = np.vstack([_padded(c, wb) for _, c in blocks.values()])
    indptr, indices = _row_columns(n, rows, cols)
    if indices.size >= 2 ** 31:
        raise ValueError("sparsity pattern too large for 32-bit indices")
    indptr = indptr.astype(np.int32)
    indices = indices.astype(np.int32)
    maps = {}
    for name, (r, c) in blocks.items():
        out = np.empty((r.shape[0], r.shape[1], c.shape[1]), dtype=np.int32)
        _locate(indptr, indices, np.ascontiguousarray(r, dtype=np.int64),
                np.ascontiguousarray(c, dtype=np.int64), out)
        maps[name] = out
    diag_rows = np.arange(n, dtype=np.int64)[:, None]
    diag = np.empty((n, 1, 1), dtype=np.int32)
    _locate(indptr, indices, diag_rows, diag_rows, diag)
    return Pattern(n=n, indptr=indptr, indices=indices, maps=MappingProxyType(maps),
                   diag=diag.ravel().astype(np.int64))
