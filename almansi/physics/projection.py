"""Projecting the state onto a new mesh after a remesh (:mod:`almansi.geometry.remesh`).

Each new node is located in the old mesh at its current vertex positions (after
wrapping it into the old channel):

* velocity (P2, continuous): P2 interpolation, one value per periodic DOF;
* pressure (P1 per region, discontinuous at surfaces): inside old triangles of the
  *same* region, so the jump at a surface is kept;
* solid stress (P2 inside each particle): inside old triangles of the same particle,
  so it is never smeared across the interface.

Kept surface vertices and midpoints take the old values exactly, by index.  Fields that
are P2 (velocity, stress) or region-wise P1 (pressure) polynomials are reproduced to
round-off.

Every time level the schemes keep is projected with the same interpolation weights: a
level ``(U_j, X_j)`` of the old mesh becomes ``U_j`` interpolated as above and
``X_j' = X' + I(X_j - X)``, the old mesh's displacement from that level interpolated
(P1) to the new vertices.  The new mesh then moves, between the levels, with the motion
of the old one, so ``a0 x^{n+1} + a1 x^n + a2 x^{n-1}`` and the values at the mesh
nodes stay consistent and BDF2 continues across a remesh without a restart.

P1 interpolation creates no new extrema but smooths; P2 interpolation is not bounded by
the nodal values, so many remeshes back and forth between the *same* two meshes can
amplify mesh-scale noise.  Remeshes after motion give meshes that differ, and there the
error stays small (tests/test_remesh.py: 100 cycles).  Dirichlet values are not
re-imposed: the caller applies ``new_problem.impose(U, t)``.
"""
from __future__ import annotations

import numpy as np

from almansi.fem.elements import p2_values
from almansi.geometry.locate import TriangleLocator
from almansi.geometry.mesh import Mesh
from almansi.geometry.remesh import RemeshPlan
from almansi.physics.problem import FlowProblem


def _pressure_keys(mesh: Mesh, n_reg: int) -> np.ndarray:
    """Sorted key ``vertex * n_reg + region`` of every pressure DOF, ``(n_p,)``."""
    return mesh.p_vertex * n_reg + mesh.p_region


def _pressure_dof(keys: np.ndarray, n_reg: int, vertices: np.ndarray, region: int):
    """Pressure DOFs of ``(vertex, region)`` pairs (vertices are their own masters)."""
    k = vertices * n_reg + region
    i = np.searchsorted(keys, k)
    if np.any(i >= keys.size) or np.any(keys[np.minimum(i, keys.size - 1)] != k):
        raise ValueError("a surface vertex has no pressure DOF in the region")
    return i


def _node_to_stress(mesh: Mesh, stress_node: np.ndarray) -> np.ndarray:
    """Stress node of each P2 node (-1 for fluid-only nodes), ``(n_n,)``."""
    out = np.full(mesh.nodes.shape[0], -1, dtype=np.int64)
    out[stress_node] = np.arange(stress_node.size)
    return out


def _surface_pairs(old: Mesh, new: Mesh, kept):
    """Per kept particle: (old nodes, new nodes) of its surface vertices and midpoints."""
    pairs = []
    for k in range(old.n_particles):
        if not kept[k]:
            continue
        so, sn = old.surfaces[k], new.surfaces[k]
        if so.size != sn.size:
            raise ValueError(f"surface {k} has {sn.size} nodes on the new mesh, {so.size} before")
        pairs.append((k, np.concatenate([so, old.surface_mid[k]]),
                      np.concatenate([sn, new.surface_mid[k]])))
    return pairs


# ---------------------------------------------------------------------- projection
class Projector:
    """Interpolation of unknowns and vertex levels from an old mesh onto a new one.

    The weights are computed once (at the old mesh's current vertices ``X``) and applied
    to every time level (module docstring).

    Parameters
    ----------
    old_problem : problem of the mesh the state lives on.
    X : ``(n_v_old, 2)`` current vertex positions of the old mesh.
    new_problem : problem on the new mesh (same particles).
    plan : the :class:`~almansi.geometry.remesh.RemeshPlan` the new mesh was built
        from (default: nothing shifted, every surface kept).
    """

    def __init__(self, old_problem: FlowProblem, X: np.ndarray, new_problem: FlowProblem,
                 plan: RemeshPlan | None = None):
        self.old_problem, self.new_problem = old_problem, new_problem
        old = old_problem.mesh.with_vertices(X)
        new = new_problem.mesh
        self.old, self.new = old, new
        n_part = old.n_particles
        self.shifts = (np.zeros(n_part, dtype=np.int64) if plan is None
                       else np.asarray(plan.shifts, dtype=np.int64))
        kept = (True,) * n_part if plan is None else plan.kept
        self.pairs = _surface_pairs(old, new, kept)
        loc = TriangleLocator(old.vertices, old.triangles)
        wrap = old.wrap                         # into the old cell (straight or winding cut)
        self.n_reg = n_reg = int(max(old.region.max(), new.region.max())) + 1

        # velocity: P2 at one node per new velocity DOF
        _, rep = np.unique(new.vel_dof, return_index=True)         # (n_vel_new,)
        tri, bary = loc.locate(wrap(new.nodes[rep]))
        self._vel = (p2_values(bary), old.vel_dof[old.cells[tri]])  # (m, 6), (m, 6)

        # pressure: P1 inside the same region
        self._p = []
        for r in range(n_reg):
            sel = np.flatnonzero(new.p_region == r)                 # (m_r,)
            if sel.size == 0:
                continue
            tri, bary = loc.locate(wrap(new.vertices[new.p_vertex[sel]]), old.region == r)
            if np.any(tri < 0):
                raise ValueError(f"region {r} has no triangles on the old mesh")
            self._p.append((sel, bary, old.p_cells[tri]))
        keys_o, keys_n = _pressure_keys(old, n_reg), _pressure_keys(new, n_reg)
        self._p_pairs = []
        for k, so, sn in self.pairs:
            so, sn = old.surfaces[k], new.surfaces[k]
            for r in (0, k + 1):
                self._p_pairs.append((_pressure_dof(keys_n, n_reg, sn, r),
                                      _pressure_dof(keys_o, n_reg, so, r)))

        # solid stress: P2 inside the same particle
        self._tau = None
        if new_problem.solid is not None and old_problem.solid is not None:
            so_, sn_ = old_problem.stress, new_problem.stress
            node_tau_o = _node_to_stress(old, so_.node)
            node_tau_n = _node_to_stress(new, sn_.node)
            node_reg = np.zeros(new.nodes.shape[0], dtype=np.int64)
            node_reg[new.cells[sn_.tris]] = new.region[sn_.tris][:, None]
            reg = node_reg[sn_.node]                                 # (n_tau_new,)
            groups = []
            for r in range(1, n_reg):
                sel = np.flatnonzero(reg == r)
                if sel.size == 0:
                    continue
                tri, bary = loc.locate(wrap(new.nodes[sn_.node[sel]]), old.region == r)
                groups.append((sel, p2_values(bary), node_tau_o[old.cells[tri]]))
            tau_pairs = [(node_tau_n[nn], node_tau_o[no]) for _, no, nn in self.pairs]
            self._tau = (groups, tau_pairs, sn_.node.size)

        # vertices: P1 displacement in any triangle
        tri, bary = loc.locate(wrap(new.vertices))
        self._vert = (bary, old.triangles[tri])                     # (n_v_new, 3) each
        # walls and periodic sides do not move in the new mesh at any level
        y = new.vertices[:, 1]
        tol = 1e-9 * max(new.L, new.H)
        self._fixed = (np.abs(y) < tol) | (np.abs(y - new.H) < tol) | new.on_sides(new.vertices)

    def unknowns(self, U: np.ndarray) -> np.ndarray:
        """One level of unknowns on the old layout -> ``(new_problem.n,)``."""
        old, new = self.old, self.new
        U = np.asarray(U, dtype=np.float64)
        U_new = np.zeros(self.new_problem.n)
        nvo, nvn = old.n_vel, new.n_vel
        phi, dof = self._vel
        U_new[:nvn] = np.einsum("mi,mi->m", phi, U[dof])
        U_new[nvn:2 * nvn] = np.einsum("mi,mi->m", phi, U[nvo + dof])
        for _, no, nn in self.pairs:
            U_new[new.vel_dof[nn]] = U[old.vel_dof[no]]
            U_new[nvn + new.vel_dof[nn]] = U[nvo + old.vel_dof[no]]
        po, pn = 2 * nvo, 2 * nvn
        for sel, bary, cells in self._p:
            U_new[pn + sel] = np.einsum("mi,mi->m", bary, U[po + cells])
        for dn, do in self._p_pairs:
            U_new[pn + dn] = U[po + do]
        if self._tau is not None:
            groups, tau_pairs, n_tau = self._tau
            so_, sn_ = self.old_problem.stress, self.new_problem.stress
            tau_o = U[so_.offset:so_.offset + so_.n].reshape(-1, 3)    # (n_tau_old, 3)
            tau_n = np.zeros((n_tau, 3))                               # (n_tau_new, 3)
            for sel, phi_t, idx in groups:
                tau_n[sel] = np.einsum("mi,mia->ma", phi_t, tau_o[idx])
            for tn, to in tau_pairs:
                tau_n[tn] = tau_o[to]
            U_new[sn_.offset:sn_.offset + sn_.n] = tau_n.ravel()
        return U_new

    def vertices(self, X_level: np.ndarray) -> np.ndarray:
        """Vertex positions of an old time level -> the new mesh's at that level,
        ``(n_v_new, 2)``: the new vertices plus the old displacement interpolated."""
        old, new = self.old, self.new
        disp = np.asarray(X_level, dtype=np.float64) - old.vertices    # (n_v_old, 2)
        bary, tri = self._vert
        out = new.vertices + np.einsum("mi,mid->md", bary, disp[tri])
        out[self._fixed] = new.vertices[self._fixed]
        for k, so, sn in self.pairs:
            so, sn = old.surfaces[k], new.surfaces[k]
            out[sn] = X_level[so] - np.array([self.shifts[k] * old.L, 0.0])
        return out


def project_state(old_problem: FlowProblem, state, new_problem: FlowProblem,
                  plan: RemeshPlan | None = None) -> np.ndarray:
    """Interpolate a state's unknowns onto a new mesh (:class:`Projector`).

    ``state`` is any object with the unknowns ``U`` ``(old_problem.n,)`` and the vertex
    positions ``X`` ``(n_v_old, 2)`` of one time level (a
    :class:`~almansi.stepping.stepper.State`).

    Returns
    -------
    U_new : (new_problem.n,) unknowns on the new layout.
    """
    return Projector(old_problem, state.X, new_problem, plan).unknowns(state.U)
