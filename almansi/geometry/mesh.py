"""The mesh: a frozen bundle of plain arrays, never changed in place.

A :class:`Mesh` holds the triangulation of the periodic channel
``[x0, x0 + L] x [0, H]``, or with a winding periodic cut x = c(y) the cell
``c(y) <= x <= c(y) + L`` (``cut``: the polyline, :mod:`almansi.geometry.cut`; None for
the straight cut x = x0) (straight-sided, or with quadratic particle surfaces when
``curved``: :mod:`almansi.geometry.curved`) and everything derived from it once:

* P2 nodes (vertices, then edge midpoints) and the ``(n_t, 6)`` P2 connectivity;
* periodic identification: nodes on ``x = c(y) + L`` are the same unknowns as their
  partners on ``x = c(y)`` (the mesher places matching boundary nodes);
* velocity DOFs (P2, continuous over the whole domain, periodic);
* pressure DOFs (P1, continuous inside each region, discontinuous between regions:
  a vertex on a particle surface carries one pressure value per side);
* tags: wall nodes, region of each triangle (0 = fluid, k = particle k-1 + 1),
  and each particle's surface as a counter-clockwise vertex loop.

Moving the mesh (ALE) or remeshing returns a new :class:`Mesh`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from almansi.geometry import cut as _cut
from almansi.geometry.curved import surface_midpoints
from almansi.errors import MeshError
from almansi.fem.elements import P2_EDGES


@dataclass(frozen=True, eq=False)
class Mesh:
    vertices: np.ndarray        # (n_v, 2) float64
    triangles: np.ndarray       # (n_t, 3) int64, counter-clockwise
    region: np.ndarray          # (n_t,) int64: 0 fluid, k >= 1 particle k-1
    surfaces: tuple             # per particle: (n_s,) int64 vertex loop, counter-clockwise
    L: float
    H: float
    x0: float = 0.0
    # ---- derived, filled by build_mesh ----
    nodes: np.ndarray = field(default=None)        # (n_n, 2) P2 nodes: vertices then midpoints
    cells: np.ndarray = field(default=None)        # (n_t, 6) P2 node indices
    edges: np.ndarray = field(default=None)        # (n_e, 2) vertex pairs; midpoint node = n_v + e
    node_master: np.ndarray = field(default=None)  # (n_n,) periodic representative node
    vel_dof: np.ndarray = field(default=None)      # (n_n,) velocity DOF of each node
    n_vel: int = 0                                 # number of velocity DOFs (per component)
    p_cells: np.ndarray = field(default=None)      # (n_t, 3) pressure DOF of each corner
    n_p: int = 0
    p_region: np.ndarray = field(default=None)     # (n_p,) region of each pressure DOF
    p_vertex: np.ndarray = field(default=None)     # (n_p,) a vertex carrying each pressure DOF
    wall_bottom: np.ndarray = field(default=None)  # P2 nodes on y = 0
    wall_top: np.ndarray = field(default=None)     # P2 nodes on y = H
    surface_mid: tuple = ()                        # per particle: (n_s,) P2 midpoint node
                                                   # of surface edge (s_i, s_{i+1})
    curved: bool = False                           # surface midpoints on the cubic through
                                                   # the vertices (almansi.geometry.curved)
    cut: np.ndarray = None                         # (m, 2) winding periodic cut, y from 0
                                                   # to H (None: straight, x = x0)

    @property
    def n_particles(self) -> int:
        return len(self.surfaces)

    @property
    def n_triangles(self) -> int:
        return self.triangles.shape[0]

    def cut_x(self, y) -> np.ndarray:
        """x of the periodic cut at heights ``y`` (``x0`` everywhere when it is straight)."""
        return _cut.cut_x(self.cut, y, self.x0)

    def wrap(self, points) -> np.ndarray:
        """``points (m, 2)`` shifted by whole periods into the cell ``c(y) <= x < c(y) + L``."""
        return _cut.wrap_x(points, self.L, self.x0, self.cut)

    def on_sides(self, points) -> np.ndarray:
        """Whether each of ``points (m, 2)`` lies on a periodic side, ``(m,)`` bool."""
        return _cut.on_sides(points, self.L, 1e-9 * max(self.L, self.H), self.x0, self.cut)

    def with_vertices(self, vertices: np.ndarray) -> "Mesh":
        """The same topology on moved vertices (ALE): a new mesh sharing every
        topological array.  Periodic and wall nodes must not have left their lines."""
        v = np.ascontiguousarray(vertices, dtype=np.float64)
        return replace(self, vertices=v, nodes=_p2_nodes(v, self.edges, self.surfaces,
                                                         self.surface_mid, self.curved))

    def with_curved(self, curved: bool) -> "Mesh":
        """The same mesh with curved (True) or straight (False) particle surfaces."""
        if bool(curved) == self.curved:
            return self
        return replace(self, curved=bool(curved),
                       nodes=_p2_nodes(self.vertices, self.edges, self.surfaces,
                                       self.surface_mid, bool(curved)))


def _p2_nodes(v, edges, surfaces, surface_mid, curved):
    """P2 node positions ``(n_v + n_e, 2)``: vertices, then edge midpoints (the chord
    centres, or on the curved surfaces the points of :func:`almansi.geometry.curved.surface_midpoints`)."""
    nodes = np.vstack([v, 0.5 * (v[edges[:, 0]] + v[edges[:, 1]])])
    if curved:
        for s, mid in zip(surfaces, surface_mid):
            nodes[mid] = surface_midpoints(v[s])
    return nodes


def _unique_edges(triangles: np.ndarray, n_v: int):
    """Unique undirected edges and the ``(n_t, 3)`` edge index of each local edge."""
    loc = triangles[:, P2_EDGES]                    # (n_t, 3, 2)
    a = np.minimum(loc[..., 0], loc[..., 1])
    b = np.maximum(loc[..., 0], loc[..., 1])
    key = (a * n_v + b).ravel()
    uniq, inv = np.unique(key, return_inverse=True)
    edges = np.stack([uniq // n_v, uniq % n_v], axis=1)
    return edges, inv.reshape(-1, 3)


def _periodic_master(nodes: np.ndarray, x0: float, L: float, tol: float,
                     cut=None) -> np.ndarray:
    """Map every node on ``x = c(y) + L`` to its partner on ``x = c(y)`` (same y; c the
    polyline ``cut``, or x0 where it is None)."""
    master = np.arange(nodes.shape[0])
    c = x0 if cut is None else _cut.cut_x(cut, nodes[:, 1])
    left = np.flatnonzero(np.abs(nodes[:, 0] - c) < tol)
    right = np.flatnonzero(np.abs(nodes[:, 0] - (c + L)) < tol)
    if left.size != right.size:
        raise ValueError(f"periodic sides do not match: {left.size} nodes at x = x0, "
                         f"{right.size} at x = x0 + L")
    lo = left[np.argsort(nodes[left, 1])]
    ro = right[np.argsort(nodes[right, 1])]
    if np.max(np.abs(nodes[lo, 1] - nodes[ro, 1]), initial=0.0) > tol:
        raise ValueError("periodic sides do not match: node heights differ")
    if cut is not None and np.max(np.abs(nodes[ro, 0] - nodes[lo, 0] - L), initial=0.0) > tol:
        raise ValueError("periodic sides do not match: a right node is not its left "
                         "partner shifted by L")
    master[ro] = lo
    return master


def build_mesh(vertices, triangles, region, surfaces, L, H, x0=0.0, curved=False,
               cut=None) -> Mesh:
    """Derive P2 topology, periodic DOF maps and tags from a plain triangulation;
    ``curved``: quadratic particle surfaces (:mod:`almansi.geometry.curved`); ``cut``:
    the polyline ``(m, 2)`` of a winding periodic cut (None: straight at x0)."""
    if cut is not None:
        cut = np.array(cut, dtype=np.float64).reshape(-1, 2)
        x0 = float(cut[0, 0])
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    triangles = np.ascontiguousarray(triangles, dtype=np.int64)
    region = np.ascontiguousarray(region, dtype=np.int64)
    n_v = vertices.shape[0]
    edges, tri_edge = _unique_edges(triangles, n_v)
    nodes = np.vstack([vertices, 0.5 * (vertices[edges[:, 0]] + vertices[edges[:, 1]])])
    cells = np.hstack([triangles, n_v + tri_edge])                     # (n_t, 6)
    tol = 1e-9 * max(L, H)
    master = _periodic_master(nodes, x0, L, tol, cut)
    uniq, vel_dof = np.unique(master, return_inverse=True)
    # pressure: one DOF per (periodic vertex, region)
    n_regions = int(region.max()) + 1 if region.size else 1
    corner_master = master[triangles]                                  # (n_t, 3)
    key = corner_master * n_regions + region[:, None]
    pkeys, p_inv = np.unique(key.ravel(), return_inverse=True)
    p_cells = p_inv.reshape(-1, 3)
    ekey = edges[:, 0] * n_v + edges[:, 1]
    surface_mid = []
    for k, s in enumerate(surfaces):
        s = np.asarray(s, dtype=np.int64)
        a, b = s, np.roll(s, -1)
        skey = np.minimum(a, b) * n_v + np.maximum(a, b)
        pos = np.minimum(np.searchsorted(ekey, skey), ekey.size - 1)
        if np.any(ekey[pos] != skey):
            raise MeshError(f"surface {k} is not a loop of mesh edges "
                             f"({np.count_nonzero(ekey[pos] != skey)} edges missing)")
        surface_mid.append(n_v + pos)
    wall_bottom = np.flatnonzero(np.abs(nodes[:, 1]) < tol)
    wall_top = np.flatnonzero(np.abs(nodes[:, 1] - H) < tol)
    if curved:
        nodes = _p2_nodes(vertices, edges, surfaces, surface_mid, True)
    return Mesh(vertices=vertices, triangles=triangles, region=region,
                surfaces=tuple(np.asarray(s, dtype=np.int64) for s in surfaces),
                L=float(L), H=float(H), x0=float(x0), nodes=nodes, cells=cells, edges=edges,
                node_master=master, vel_dof=vel_dof.astype(np.int64), n_vel=int(uniq.size),
                p_cells=p_cells.astype(np.int64), n_p=int(pkeys.size),
                p_region=(pkeys % n_regions).astype(np.int64),
                p_vertex=(pkeys // n_regions).astype(np.int64),
                wall_bottom=wall_bottom, wall_top=wall_top, surface_mid=tuple(surface_mid),
                curved=bool(curved), cut=cut)


def signed_areas(mesh_or_vertices, triangles=None) -> np.ndarray:
    """Signed triangle areas ``(n_t,)``; negative means inverted."""
    if triangles is None:
        v, t = mesh_or_vertices.vertices, mesh_or_vertices.triangles
    else:
        v, t = mesh_or_vertices, triangles
    p0, p1, p2 = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    return 0.5 * ((p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1])
                  - (p2[:, 0] - p0[:, 0]) * (p1[:, 1] - p0[:, 1]))
