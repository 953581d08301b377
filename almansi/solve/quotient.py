"""Quotient graphs of grouped unknowns, and the orderings they give back.

A fill-reducing ordering of a finite-element matrix may be asked to keep some unknowns
together (a node's velocity and stress, say): it then orders the quotient graph, one
vertex per group (:func:`quotient_graph`), and expands the order of the groups into an order
of the unknowns (:func:`expand_order`), inside each block by an elimination priority.  The
blocks of METIS's order are not known, so :func:`tree_chains` finds them in the elimination
tree (:func:`elimination_tree`); :func:`join_coincident` joins groups that share a position.
"""
from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

__all__ = ["quotient_graph", "expand_order", "elimination_tree", "tree_chains",
           "join_coincident"]


def quotient_graph(S: sp.csr_matrix, labels):
    """The quotient graph of ``S`` by the vertex ``labels`` ``(n,)`` (any integers), the
    group of every vertex and the group sizes (as ``almansi.solve.ordering._compress`` returns them)."""
    n = S.shape[0]
    labels = np.asarray(labels)
    if labels.shape != (n,):
        raise ValueError(f"groups must have shape ({n},), got {labels.shape}")
    _, group = np.unique(labels, return_inverse=True)
    group = np.asarray(group, np.int64).ravel()
    ng = int(group.max()) + 1 if n else 0
    G = sp.csr_matrix((np.ones(n), (np.arange(n), group)), shape=(n, ng))
    Q = (G.T @ S @ G).tocsr()
    Q.setdiag(0)
    Q.eliminate_zeros()
    Q.sort_indices()
    return Q, group, np.bincount(group, minlength=ng)


def expand_order(blocks, group, priority=None) -> np.ndarray:
    """The vertex ordering from the ordered ``blocks`` (leaves and separators, lists of
    groups): the members of a group in index order, or, with ``priority`` ``(n,)``, the
    members of each block by increasing priority and then in the blocks' order."""
    qorder = np.concatenate(blocks)
    rank = np.empty(len(qorder), np.int64)
    rank[qorder] = np.arange(len(qorder))
    if priority is None:
        return np.argsort(rank[group], kind="stable")
    block = np.empty(len(qorder), np.int64)
    block[qorder] = np.repeat(np.arange(len(blocks)), [len(b) for b in blocks])
    return np.lexsort((rank[group], np.asarray(priority), block[group]))


@numba.njit(cache=True)
def elimination_tree(ip, ix, n):  # pragma: no cover - compiled
    """Parent of every vertex in the elimination tree of the symmetric structure
    ``(ip, ix)`` taken in its own order (-1 at a root); Liu's algorithm with path
    compression."""
    parent = np.full(n, -1, np.int64)
    ancestor = np.full(n, -1, np.int64)
    for j in range(n):
        for k in range(ip[j], ip[j + 1]):
            i = ix[k]
            while i != -1 and i < j:
                nxt = ancestor[i]
                ancestor[i] = j
                if nxt == -1:
                    parent[i] = j
                i = nxt
    return parent


def tree_chains(S: sp.csr_matrix, order: np.ndarray) -> list[np.ndarray]:
    """``order`` cut into the chains of the elimination tree of ``S`` ordered by it: runs
    of vertices each of which is the only child of the next.  A separator of a nested
    dissection is such a chain, and so is every supernode."""
    P = S[order][:, order].tocsr()
    P.sort_indices()
    m = len(order)
    parent = elimination_tree(P.indptr.astype(np.int64), P.indices.astype(np.int64), m)
    children = np.bincount(parent[parent >= 0], minlength=m)
    k = np.arange(m - 1)
    joined = (parent[:-1] == k + 1) & (children[1:] == 1)
    return np.split(order, np.flatnonzero(~joined) + 1)


def join_coincident(groups, xy) -> np.ndarray:
    """The ``groups`` labels joined across unknowns at the same position ``xy``: the
    connected components of the groups and the points they share."""
    _, g = np.unique(np.asarray(groups), return_inverse=True)
    _, p = np.unique(np.asarray(xy, float), axis=0, return_inverse=True)
    g, p = np.asarray(g).ravel(), np.asarray(p).ravel()
    ng = int(g.max()) + 1
    B = sp.csr_matrix((np.ones(len(g)), (g, ng + p)), shape=(ng + p.max() + 1,) * 2)
    _, comp = csgraph.connected_components(B, directed=False)
    return comp[g]
