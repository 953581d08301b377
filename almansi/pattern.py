"""Sparsity pattern and element -> CSR scatter maps, built once per mesh.

Each block of the monolithic Jacobian is declared by the global row DOFs and column
DOFs of every element, ``rows (n_e, a)`` and ``cols (n_e, b)`` (-1 marks an absent
local DOF).  The CSR pattern is the union of all blocks; for each block the scatter map
``(n_e, a, b)`` gives the position in ``data`` of every local entry (-1 if absent), so an
assembly kernel adds its element matrix with ``data[map[e, i, j]] += K_e[i, j]``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit


@dataclass(frozen=True, eq=False)
class Pattern:
    n: int                  # number of rows = columns
    indptr: np.ndarray      # (n + 1,) int32
    indices: np.ndarray     # (nnz,) int32, sorted within each row
    maps: tuple             # per block: (n_e, a, b) int32 positions in data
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


def build_pattern(n: int, blocks, extra_diagonal: bool = True) -> Pattern:
    """Union CSR pattern of ``blocks = [(rows, cols), ...]`` and one scatter map each."""
    keys = []
    for rows, cols in blocks:
        r = np.repeat(rows[:, :, None], cols.shape[1], axis=2)
        c = np.repeat(cols[:, None, :], rows.shape[1], axis=1)
        ok = (r >= 0) & (c >= 0)
        keys.append(r[ok].astype(np.int64) * n + c[ok])
    if extra_diagonal:
        keys.append(np.arange(n, dtype=np.int64) * (n + 1))
    key = np.unique(np.concatenate(keys))
    row = key // n
    indices = (key % n).astype(np.int32)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, row + 1, 1)
    indptr = np.cumsum(indptr).astype(np.int32)
    maps = []
    for rows, cols in blocks:
        out = np.empty((rows.shape[0], rows.shape[1], cols.shape[1]), dtype=np.int32)
        _locate(indptr, indices, np.ascontiguousarray(rows, dtype=np.int64),
                np.ascontiguousarray(cols, dtype=np.int64), out)
        maps.append(out)
    diag_rows = np.arange(n, dtype=np.int64)[:, None]
    diag = np.empty((n, 1, 1), dtype=np.int32)
    _locate(indptr, indices, diag_rows, diag_rows, diag)
    return Pattern(n=n, indptr=indptr, indices=indices, maps=tuple(maps),
                   diag=diag.ravel().astype(np.int64))
