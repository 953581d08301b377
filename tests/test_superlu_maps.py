"""The SuperLU backend's pattern maps and equilibration against their definitions."""
import numpy as np
import scipy.sparse as sp

from almansi.solve.equilibrate import ruiz_scaling
from almansi.solve.superlu import _SuperLUMaps


def _matrix(n=1500, seed=2):
    A = (sp.random(n, n, density=0.004, random_state=seed, format="csr") * 1e3
         + sp.diags(np.linspace(1e-3, 1e4, n))).tolil()
    A[7, :] = 0.0                      # an empty row
    A = A.tocsr()
    A.eliminate_zeros()
    A.sort_indices()
    return A


def test_permuted_structure_is_P_A_Pt_in_sorted_csc():
    A = _matrix()
    perm = np.random.default_rng(0).permutation(A.shape[0])
    m = _SuperLUMaps(A, perm)
    pos = sp.csr_matrix((np.arange(A.nnz, dtype=np.int64), A.indices, A.indptr), shape=A.shape)
    ref = pos[perm][:, perm].tocsc()
    ref.sort_indices()
    assert np.array_equal(m.src, ref.data)
    assert np.array_equal(m.p_indices, ref.indices)
    assert np.array_equal(m.p_indptr, ref.indptr)
    M = sp.csc_matrix((A.data[m.src], m.p_indices, m.p_indptr), shape=A.shape)
    assert (M != A[perm][:, perm]).nnz == 0


def test_ruiz_sweeps_as_written_out():
    A = _matrix()
    n = A.shape[0]
    dr, dc, scaled = ruiz_scaling(A.data, A.indptr, A.indices, n, 2)
    rows = np.repeat(np.arange(n), np.diff(A.indptr))
    r, c = np.ones(n), np.ones(n)
    for _ in range(2):
        S = sp.csr_matrix((np.abs(A.data) * r[rows] * c[A.indices], A.indices, A.indptr),
                          shape=A.shape)
        rmax = S.max(axis=1).toarray().ravel()
        cmax = S.max(axis=0).toarray().ravel()
        r /= np.sqrt(np.where(rmax == 0, 1.0, rmax))
        c /= np.sqrt(np.where(cmax == 0, 1.0, cmax))
    assert np.array_equal(dr, r) and np.array_equal(dc, c)
    assert np.array_equal(scaled, A.data * r[rows] * c[A.indices])
    # each sweep brings the row and column maxima closer to 1, never above it
    spreads = []
    for sweeps in (0, 1, 2, 3):
        _, _, d = ruiz_scaling(A.data, A.indptr, A.indices, n, sweeps)
        M = abs(sp.csr_matrix((d, A.indices, A.indptr), shape=A.shape))
        rm, cm = M.max(axis=1).toarray().ravel(), M.max(axis=0).toarray().ravel()
        spreads.append(max(rm.max() / rm[rm > 0].min(), cm.max() / cm[cm > 0].min()))
        if sweeps:
            assert rm.max() <= 1 + 1e-12 and cm.max() <= 1 + 1e-12
    assert spreads[0] > 20 and spreads[1] > spreads[2] > spreads[3] and spreads[2] < 2.0
