"""Ruiz max-norm equilibration of a CSR matrix, in one jitted pass per sweep.

Each sweep scales the rows and the columns of ``D_r A D_c`` by the inverse square roots
of their largest entries,

    d_r,i <- d_r,i / sqrt(max_j |d_r,i a_ij d_c,j|),
    d_c,j <- d_c,j / sqrt(max_i |d_r,i a_ij d_c,j|),

(an empty or all-zero row or column keeps its factor), so that after a few sweeps every
row and column of the scaled matrix has a largest entry close to 1 (D. Ruiz, "A scaling
algorithm to equilibrate both rows and columns norms in matrices", 2001).  The row and
column maxima of a sweep come from one pass over the entries in CSR order: no
column-major copy of the matrix is needed.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def ruiz_scaling(data, indptr, indices, n, sweeps):
    """Row and column factors after ``sweeps`` sweeps, and the scaled entries.

    data : (nnz,) float64, indptr : (n + 1,) int, indices : (nnz,) int, a CSR matrix of
    order n.  Returns dr (n,), dc (n,) and scaled (nnz,) = data * dr[row] * dc[col].
    """
    dr = np.ones(n)
    dc = np.ones(n)
    rmax = np.empty(n)
    cmax = np.empty(n)
    for _ in range(sweeps):
        rmax[:] = 0.0
        cmax[:] = 0.0
        for i in range(n):
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                v = abs(data[k]) * dr[i] * dc[j]
                if v > rmax[i]:
                    rmax[i] = v
                if v > cmax[j]:
                    cmax[j] = v
        for i in range(n):
            if rmax[i] == 0.0:
                rmax[i] = 1.0
            if cmax[i] == 0.0:
                cmax[i] = 1.0
            dr[i] /= np.sqrt(rmax[i])
            dc[i] /= np.sqrt(cmax[i])
    scaled = np.empty_like(data)
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            scaled[k] = data[k] * dr[i] * dc[indices[k]]
    return dr, dc, scaled
