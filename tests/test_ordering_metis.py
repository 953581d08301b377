"""Tests of METIS on the quotient graph of the ordering hints
(almansi.solve.ordering.metis_ordering) and of its parts."""
import numpy as np
import pytest
import scipy.sparse as sp

import builders
from almansi.solve import ordering, quotient
from almansi.solve.interface import make_solver



def _three_per_point(m):
    """Three unknowns at every point of an m x m grid, all coupled to the neighbours'
    (a P1 system with three fields): the structure, the points, the point of every
    unknown and a priority 0, 1, 2 by field."""
    S, xy = builders.grid_graph(m)
    B = sp.kron(S + sp.identity(m * m), np.ones((3, 3)), format="csr")
    n = B.shape[0]
    point = np.arange(n) // 3
    return ordering.symmetric_structure(B), xy[point], point, np.tile([2, 0, 1], m * m)


def _cholesky_fill(S, perm):
    """nnz(L + U) of an SPD matrix with the structure S ordered by perm (no pivoting)."""
    n = S.shape[0]
    A = (S.astype(float) + sp.identity(n) * (S.sum(axis=1).max() + 1)).tocsr()
    P = A[perm][:, perm].tocsc()
    lu = sp.linalg.splu(P, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                        options=dict(SymmetricMode=True))
    return lu.L.nnz + lu.U.nnz


def _etree_dense(S):
    """The elimination tree of a small structure by dense symbolic Cholesky."""
    n = S.shape[0]
    F = (S.toarray() != 0) | np.eye(n, dtype=bool)
    parent = np.full(n, -1)
    for j in range(n):
        below = np.flatnonzero(F[j + 1:, j]) + j + 1
        if below.size:
            parent[j] = below[0]
            F[np.ix_(below, below)] = True
    return parent


def test_etree_matches_dense_symbolic_factorization():
    rng = np.random.default_rng(3)
    for n in (1, 7, 40):
        R = sp.random(n, n, density=0.08, random_state=rng, format="csr")
        S = ordering.symmetric_structure(R + R.T)
        got = quotient.elimination_tree(S.indptr.astype(np.int64), S.indices.astype(np.int64), n)
        assert np.array_equal(got, _etree_dense(S))
    path = ordering.symmetric_structure(sp.diags([np.ones(9), np.ones(9)], [-1, 1]))
    chains = quotient.tree_chains(path, np.arange(10))
    assert [c.tolist() for c in chains] == [list(range(10))]


def test_join_coincident_unites_groups_sharing_a_point():
    groups = np.array([0, 0, 1, 2, 3, 3, 4])
    xy = np.array([[0, 0], [1, 0], [1, 0], [2, 0], [3, 0], [4, 0], [4, 0.0]])
    joined = quotient.join_coincident(groups, xy)
    # 0 and 1 share (1, 0); 3 and 4 share (4, 0); 2 stays alone
    assert joined[0] == joined[1] == joined[2]
    assert joined[4] == joined[5] == joined[6]
    assert len({joined[0], joined[3], joined[4]}) == 3


def test_quotient_metis_is_a_permutation_that_keeps_groups_and_priorities():
    S, xy, point, priority = _three_per_point(14)
    n = S.shape[0]
    perm = ordering.metis_ordering(S, groups=point)
    assert np.array_equal(np.sort(perm), np.arange(n))
    pos = np.empty(n, int)
    pos[perm] = np.arange(n)
    # without a priority each group is eliminated as one block, in index order
    by_point = pos.reshape(-1, 3)
    assert np.all(np.diff(by_point, axis=1) == 1)
    perm = ordering.metis_ordering(S, groups=point, priority=priority)
    assert np.array_equal(np.sort(perm), np.arange(n))
    pos[perm] = np.arange(n)
    by_point = pos.reshape(-1, 3)
    # inside every group: field 1 (priority 0), then field 2, then field 0
    assert np.all(by_point[:, 1] < by_point[:, 2])
    assert np.all(by_point[:, 2] < by_point[:, 0])
    # and the priority holds inside every chain of the quotient's elimination tree
    Q, group, _ = quotient.quotient_graph(S, point)
    qfirst = np.array([pos[group == g].min() for g in range(Q.shape[0])])
    qorder = np.argsort(qfirst)
    for chain in quotient.tree_chains(Q, qorder):
        members = np.sort(np.concatenate([np.flatnonzero(group == g) for g in chain]))
        seq = priority[perm[np.sort(pos[members])]]
        assert np.all(np.diff(seq) >= 0)


def test_quotient_metis_fill_is_close_to_plain_metis_and_beats_the_graph_only_one():
    S, xy, point, priority = _three_per_point(24)
    plain = _cholesky_fill(S, ordering.metis_ordering(S))
    quotient = _cholesky_fill(S, ordering.metis_ordering(S, groups=point, priority=priority,
                                                         xy=xy))
    graph_only = _cholesky_fill(S, ordering.nested_dissection(S, groups=point,
                                                             priority=priority))
    assert quotient <= 1.05 * plain            # measured: 172980 against 176094
    assert quotient <= 0.9 * graph_only        # and 235662


def test_auto_is_metis_and_uses_the_hints():
    S, xy, point, priority = _three_per_point(10)
    n = S.shape[0]
    A = (S.astype(float) + 9.0 * sp.identity(n)).tocsr()
    solver = make_solver("superlu", precision="double")
    solver.set_coordinates(xy, groups=point, priority=priority)
    lu = solver.factor(A)
    assert lu.ordering == "metis"
    expected, used = ordering.fill_reducing_ordering(A, "auto", xy=xy, groups=point,
                                                     priority=priority)
    assert used == "metis"
    assert np.array_equal(lu._maps.perm, expected)
    b = np.arange(n, dtype=float)
    assert np.linalg.norm(A @ lu.solve(b) - b) <= 1e-10 * np.linalg.norm(b)


def test_the_geometric_ordering_is_gone():
    from almansi.errors import LinearSolverError

    S, xy, _, _ = _three_per_point(4)
    with pytest.raises(LinearSolverError, match="unknown ordering"):
        ordering.fill_reducing_ordering(S, "geometric", xy=xy)
