"""Symmetric fill-reducing orderings of sparse matrices.

The structure ordered is that of ``A + A^T`` without the diagonal
(:func:`symmetric_structure`).  :func:`fill_reducing_ordering` chooses among:

``"metis"``
    :func:`metis_ordering`: METIS nested dissection through ``pymetis``, on the
    quotient graph of the problem's groups of unknowns when it gives them (the Stokes
    scene), on the graph itself otherwise;
``"nd"``
    :func:`nested_dissection`: a graph-only nested dissection with numpy and scipy, by
    breadth-first level sets (about 2x METIS's fill);
``"rcm"``, ``"natural"``
    reverse Cuthill-McKee, and no permutation;
``"auto"``
    METIS (``"nd"`` only if pymetis cannot be imported).

almansi's own geometric nested dissection (straight cuts through the positions of the
unknowns) was removed: on every measured scene METIS gives less fill, orders in half
the time and runs as fast end to end, within the noise of a shared machine
(docs/notes/2026-12-18-metis-default.md).

Every ordering is returned as ``perm`` with ``perm[k]`` = the vertex eliminated k-th.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from almansi.errors import LinearSolverError
from almansi.solve.quotient import expand_order, join_coincident, quotient_graph, tree_chains

__all__ = [
    "symmetric_structure",
    "nested_dissection",
    "metis_ordering",
    "fill_reducing_ordering",
    "SYMMETRIC_ORDERINGS",
    "LEAF_SIZE",
    "BALANCE",
]

#: Subgraphs of at most this weight are not dissected further but ordered by reverse
#: Cuthill-McKee: below it a separator saves less fill than the recursion costs.
LEAF_SIZE = 64
#: Smallest share of the weight either side of a level-set separator of
#: :func:`nested_dissection` must keep.
BALANCE = 0.3


def symmetric_structure(A) -> sp.csr_matrix:
    """The adjacency graph of ``A + A^T`` without the diagonal (unit int8 values, sorted).

    Stored zeros count as structural entries.
    """
    A = sp.csr_matrix(A)
    n = A.shape[0]
    P = sp.csr_matrix((np.ones(A.nnz, np.int8), A.indices, A.indptr), shape=(n, n))
    S = (P + P.T).tocsr()
    S.setdiag(0)
    S.eliminate_zeros()
    S.sort_indices()
    S.data[:] = 1
    return S


# ---------------------------------------------------------------------------------------
# nested dissection with numpy/scipy only
# ---------------------------------------------------------------------------------------

def _compress(S: sp.csr_matrix):
    """Merge indistinguishable vertices (identical closed neighbourhoods).

    Returns the quotient graph, the group of every vertex and the group sizes.  Groups
    are found by a random 64-bit hash of the closed neighbourhood; a collision could only
    merge two vertices that are not indistinguishable, which costs ordering quality, never
    correctness.
    """
    n = S.shape[0]
    rng = np.random.default_rng(0x5EED)
    r = rng.integers(1, 2**63, n, dtype=np.uint64)
    deg = np.diff(S.indptr)
    h = r.copy()
    nz = deg > 0
    if S.nnz:
        with np.errstate(over="ignore"):
            h[nz] += np.add.reduceat(r[S.indices], S.indptr[:-1][nz])
    key = np.stack([h, deg.astype(np.uint64)], axis=1)
    _, group = np.unique(key, axis=0, return_inverse=True)
    group = np.asarray(group).ravel()
    ng = int(group.max()) + 1 if n else 0
    weight = np.bincount(group, minlength=ng)
    if ng == n:
        return S, np.arange(n), weight
    G = sp.csr_matrix((np.ones(n), (np.arange(n), group)), shape=(n, ng))
    Q = (G.T @ S @ G).tocsr()
    Q.setdiag(0)
    Q.eliminate_zeros()
    Q.sort_indices()
    return Q, group, weight


def _graph(indptr, indices, n) -> sp.csr_matrix:
    return sp.csr_matrix((np.ones(len(indices), np.int8), indices, indptr), shape=(n, n))


def _gather_rows(indptr, indices, rows):
    """Concatenated neighbour lists of ``rows`` and the row count of each."""
    starts = indptr[rows]
    lens = indptr[rows + 1] - starts
    total = int(lens.sum())
    offsets = np.repeat(starts - (np.cumsum(lens) - lens), lens)
    return indices[np.arange(total) + offsets], lens


def _subgraph(indptr, indices, n, part):
    """The subgraph induced by the sorted vertex list ``part`` (local numbering)."""
    local = np.full(n, -1, np.int64)
    local[part] = np.arange(len(part))
    nbr, lens = _gather_rows(indptr, indices, part)
    cols = local[nbr]
    keep = cols >= 0
    rowid = np.repeat(np.arange(len(part)), lens)
    counts = np.bincount(rowid[keep], minlength=len(part))
    ip = np.zeros(len(part) + 1, np.int64)
    np.cumsum(counts, out=ip[1:])
    return ip, cols[keep]


def _bfs_levels(indptr, indices, n, root):
    """Breadth-first level of every vertex reachable from ``root`` (-1 elsewhere)."""
    order, pred = csgraph.breadth_first_order(_graph(indptr, indices, n), root,
                                              directed=True, return_predecessors=True)
    m = len(order)
    pos = np.empty(n, np.int64)
    pos[order] = np.arange(m)
    # positions (in BFS order) of the parents of order[1:], a non-decreasing sequence:
    # level l+1 starts at the first vertex whose parent lies in level l.
    ppos = pos[pred[order[1:]]]
    bounds = [0, 1]
    while bounds[-1] < m:
        bounds.append(1 + int(np.searchsorted(ppos, bounds[-1], side="left")))
    bounds = np.asarray(bounds)
    lev = np.full(n, -1, np.int64)
    lev[order] = np.repeat(np.arange(len(bounds) - 1), np.diff(bounds))
    return lev, order


def nested_dissection(S, *, leaf_size: int = LEAF_SIZE, balance: float = BALANCE,
                      compress: bool = True, groups=None, priority=None) -> np.ndarray:
    """A nested-dissection fill-reducing ordering using only numpy and scipy.

    ``S`` is a symmetric adjacency structure (e.g. :func:`symmetric_structure`).
    Indistinguishable vertices are merged first (the two velocity components of a node);
    each subgraph is then bisected by a level set of a breadth-first search started at a
    pseudo-peripheral vertex: among the levels leaving at least ``balance`` of the weight
    on either side the lightest is taken, trimmed to the vertices that actually touch the
    next level.  Both halves are ordered recursively, the separator last; subgraphs of
    weight at most ``leaf_size`` are ordered by reverse Cuthill-McKee.

    ``groups`` ``(n,)``, optional: labels of unknowns that must be eliminated together
    (the merge then uses these labels instead of identical neighbourhoods).
    ``priority`` ``(n,)``, optional: inside every leaf and every separator the unknowns
    are eliminated by increasing priority (ties in the nested-dissection order).  A
    saddle-point or stress-velocity system needs this: an unknown whose own equation has
    no diagonal (a pressure; a solid's velocity when nothing but its stress acts on it)
    must come after the unknowns whose elimination fills that diagonal in, or threshold
    pivoting leaves the fill-reducing order.

    Returns ``perm`` with ``perm[k]`` = the vertex eliminated k-th (so the permuted
    matrix is ``A[perm][:, perm]``).
    """
    S = sp.csr_matrix(S)
    n = S.shape[0]
    if n == 0:
        return np.zeros(0, np.int64)
    if groups is not None:
        Q, group, weight = quotient_graph(S, groups)
    elif compress:
        Q, group, weight = _compress(S)
    else:
        Q, group, weight = S, np.arange(n), np.ones(n, np.int64)
    out: list[np.ndarray] = []

    def leaf(ip, ix, ids):
        m = len(ids)
        if m > 2:
            out.append(ids[csgraph.reverse_cuthill_mckee(_graph(ip, ix, m),
                                                         symmetric_mode=True)])
        else:
            out.append(ids)

    def split(ip, ix, ids, w):
        m = len(ids)
        total = w.sum()
        if total <= leaf_size or m <= 2:
            leaf(ip, ix, ids)
            return
        deg = np.diff(ip)
        lev, order = _bfs_levels(ip, ix, m, int(np.argmin(deg)))
        if len(order) < m:          # disconnected: the component found, then the rest
            rest = np.flatnonzero(lev < 0)
            for part in (np.sort(order), rest):
                sip, six = _subgraph(ip, ix, m, part)
                split(sip, six, ids[part], w[part])
            return
        ecc = lev.max()
        for _ in range(4):          # walk to a pseudo-peripheral vertex
            last = np.flatnonzero(lev == ecc)
            cand = int(last[np.argmin(deg[last])])
            lev2, _ = _bfs_levels(ip, ix, m, cand)
            if lev2.max() <= ecc:
                break
            lev, ecc = lev2, lev2.max()
        if ecc < 2:
            leaf(ip, ix, ids)
            return
        lw = np.bincount(lev, weights=w, minlength=ecc + 1)
        cum = np.cumsum(lw)
        k = np.arange(1, ecc)
        side = np.minimum(cum[k - 1], total - cum[k])
        ok = side >= balance * total
        if not ok.any():
            ok = side >= 0.5 * side.max()
        kk = int(k[np.argmin(np.where(ok, lw[k], np.inf))])
        level = np.flatnonzero(lev == kk)
        nbr, lens = _gather_rows(ip, ix, level)
        rowid = np.repeat(np.arange(len(level)), lens)
        touches = np.bincount(rowid[lev[nbr] == kk + 1], minlength=len(level)) > 0
        sep = level[touches]
        in_sep = np.zeros(m, bool)
        in_sep[sep] = True
        for part in (np.flatnonzero((lev <= kk) & ~in_sep),
                     np.flatnonzero((lev > kk) & ~in_sep)):
            if len(part):
                sip, six = _subgraph(ip, ix, m, part)
                split(sip, six, ids[part], w[part])
        out.append(ids[sep])

    split(Q.indptr.astype(np.int64), Q.indices.astype(np.int64),
          np.arange(Q.shape[0]), weight.astype(np.float64))
    return expand_order(out, group, priority)


def _have_pymetis() -> bool:
    try:
        import pymetis  # noqa: F401
    except ImportError:
        return False
    return True


def _metis_perm(pymetis, ip, ix, weights=None) -> np.ndarray:
    """METIS_NodeND of the graph ``(ip, ix)``, optionally with integer vertex weights."""
    xadj = np.ascontiguousarray(ip, dtype=np.int64)
    adjncy = np.ascontiguousarray(ix, dtype=np.int64)
    kw = {} if weights is None else {"vweights": np.ascontiguousarray(weights, np.int64)}
    perm, _ = pymetis.nested_dissection(pymetis.CSRAdjacency(xadj, adjncy), **kw)
    return np.asarray(perm, dtype=np.int64)


def metis_ordering(S, groups=None, priority=None, xy=None) -> np.ndarray:
    """METIS nested dissection (through ``pymetis``) of the symmetric structure ``S``.

    Without ``groups`` the graph goes to METIS as it is (METIS merges indistinguishable
    vertices itself), and ``priority`` and ``xy`` are not used.  With ``groups`` ``(n,)``
    (labels of unknowns to eliminate together, as in :func:`nested_dissection`), joined across unknowns at the same position
    when ``xy`` ``(n, 2)`` is given (a pressure then goes with the velocity and stress of
    its vertex), METIS orders the quotient graph, one vertex per group weighted by its
    size, so that no separator splits a group.  The groups are then expanded in that
    order, the unknowns of each chain of the quotient's elimination tree (a separator, a
    supernode) by increasing ``priority`` ``(n,)``, ties in METIS's order (as
    :func:`nested_dissection` treats its leaves and separators): at Re = 0 a solid's
    stresses come before the velocities whose diagonal they fill in, the velocities
    before the pressures.  On the Stokes scene's Newton matrices (with the pseudo-mass of
    :mod:`almansi.solve.regularize`) this keeps the factors in single precision, where
    METIS on the plain graph pivots off the diagonal 210-1900 times and needs double
    (docs/notes/2026-12-18-metis-default.md).

    Returns ``perm`` with ``perm[k]`` = the vertex eliminated k-th.
    """
    try:
        import pymetis
    except ImportError as exc:
        raise LinearSolverError("ordering 'metis' needs pymetis, a dependency of "
                                "almansi: pip install pymetis") from exc
    S = sp.csr_matrix(S)
    n = S.shape[0]
    if n == 0:
        return np.zeros(0, np.int64)
    if groups is None:
        return _metis_perm(pymetis, S.indptr, S.indices)
    if xy is not None:
        groups = join_coincident(groups, xy)
    Q, group, weight = quotient_graph(S, groups)
    qperm = _metis_perm(pymetis, Q.indptr, Q.indices,
                        weight if weight.max() > 1 else None)
    if priority is None:
        return expand_order([qperm], group)
    return expand_order(tree_chains(Q, qperm), group, priority)


#: Symmetric fill-reducing orderings :func:`fill_reducing_ordering` computes.
SYMMETRIC_ORDERINGS = ("auto", "metis", "nd", "rcm", "natural")


def fill_reducing_ordering(A, method: str = "auto", xy=None, groups=None, priority=None,
                           **nd_opts) -> tuple[np.ndarray, str]:
    """A symmetric fill-reducing permutation of ``A`` and the name of the method used.

    ``method``: ``"auto"`` (METIS; ``"nd"`` if pymetis cannot be imported), ``"metis"``
    (:func:`metis_ordering`), ``"nd"`` (:func:`nested_dissection`), ``"rcm"`` (reverse
    Cuthill-McKee) or ``"natural"``.  The structure used is that of ``A + A^T`` without
    the diagonal.  ``groups`` and ``priority`` are used by ``"metis"`` and ``"nd"``, the
    positions ``xy`` ``(n, 2)`` of the unknowns by ``"metis"`` (with ``groups``).
    """
    if method not in SYMMETRIC_ORDERINGS:
        raise LinearSolverError(f"unknown ordering '{method}' "
                                f"(valid: {', '.join(SYMMETRIC_ORDERINGS)})")
    n = A.shape[0]
    if method == "natural":
        return np.arange(n), "natural"
    if method == "auto":
        method = "metis" if _have_pymetis() else "nd"
    S = symmetric_structure(A)
    if method == "metis":
        has_xy = xy is not None and np.shape(xy) == (n, 2)
        return metis_ordering(S, groups=groups, priority=priority,
                              xy=xy if has_xy else None), "metis"
    if method == "rcm":
        return np.asarray(csgraph.reverse_cuthill_mckee(S, symmetric_mode=True),
                          np.int64), "rcm"
    return nested_dissection(S, groups=groups, priority=priority, **nd_opts), "nd"
