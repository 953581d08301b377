"""Regenerating the mesh when ALE motion has spoiled it, and projecting the state.

A new mesh is made by :func:`~almansi.meshgen.channel_mesh` from the *current* particle
surfaces: each surface polygon (its vertices at the state's positions, in loop order) is
given to the mesher, which keeps those nodes exactly, so the surface nodes, the surface
edges and therefore the particle shapes are unchanged by a remesh.  The channel (L, H,
x0) is the same.

:func:`project_state` carries the unknowns over to the new mesh by interpolation on the
old mesh at its current vertex positions:

* velocity (P2, continuous): P2 interpolation at every new P2 node, in whatever
  triangle contains it (one value per periodic velocity DOF);
* pressure (P1 per region, discontinuous at surfaces): each new pressure DOF, a
  (vertex, region) pair, by P1 interpolation inside old triangles of the *same* region,
  so the jump at a surface is kept;
* solid stress (P2 inside each particle): each new stress node by P2 interpolation
  inside old triangles of the same particle.

Nodes that coincide with old ones, the kept surface vertices and the midpoints of the kept
surface edges, take the old values exactly (velocity, the pressure on each side, the
stress), by index rather than by location.  Fields that are P2 (velocity, stress) or
region-wise P1 (pressure) polynomials are reproduced to round-off.  P1 interpolation
creates no new extrema but smooths; P2 interpolation is not bounded by the nodal values,
so many remeshes back and forth between the *same* two meshes can amplify mesh-scale
noise.  Remeshes after motion give meshes that differ, and there the error stays small
(tests/test_remesh.py: 100 cycles).

The projected vector is a state on the new mesh at the same time; the time history
(``U_prev``, ``X_prev``, ``dt_prev``) is not projected, so the caller restarts the time
scheme after a remesh (a one-step start, as at t = 0).  Dirichlet values are not
re-imposed: the caller applies ``new_problem.impose(U, t)``.
"""
from __future__ import annotations

import numpy as np

from .elements import p2_values
from .flow import FlowProblem
from .kernels.locate import TriangleLocator
from .mesh import Mesh, build_mesh, signed_areas
from .meshgen import ParticleShape, channel_mesh
from .quality import min_angles, radius_ratios


def needs_remesh(mesh: Mesh, min_angle: float = 15.0,
                 min_radius_ratio: float = 0.2) -> tuple[bool, str]:
    """Whether the mesh is too distorted to continue on.

    Parameters
    ----------
    mesh : the (moved) mesh.
    min_angle : smallest acceptable interior angle, degrees.
    min_radius_ratio : smallest acceptable ``2 r_in / r_circ``.

    Returns
    -------
    (flag, reason) : reason is empty when no remesh is needed.
    """
    n_inv = int(np.count_nonzero(signed_areas(mesh) <= 0))
    if n_inv:
        return True, f"{n_inv} inverted triangle(s)"
    a = float(min_angles(mesh).min())
    if a < min_angle:
        return True, f"minimum angle {a:.3g} deg < {min_angle:g} deg"
    r = float(radius_ratios(mesh).min())
    if r < min_radius_ratio:
        return True, f"minimum radius ratio {r:.3g} < {min_radius_ratio:g}"
    return False, ""


def remesh(problem: FlowProblem, state, far_size: float, grading: float,
           wall_size: float | None = None) -> Mesh:
    """A fresh mesh of the channel around the current particle surfaces.

    Parameters
    ----------
    problem : the problem of the current mesh (for its topology and channel).
    state : the current :class:`~almansi.stepper.State` (vertex positions ``X``).
    far_size, grading, wall_size : element sizes, as in
        :func:`~almansi.meshgen.channel_mesh`.

    Returns
    -------
    Mesh whose surface k has the same vertices, in the same order, as the current one.
    """
    mesh = problem.mesh
    X = np.asarray(state.X, dtype=np.float64)                 # (n_v, 2)
    shapes = [ParticleShape(X[s].copy()) for s in mesh.surfaces]
    new = channel_mesh(mesh.L, mesh.H, shapes, far_size=far_size, grading=grading,
                       wall_size=wall_size, x0=mesh.x0)
    # the mesher keeps input nodes; make the copies bit-identical regardless
    v = new.vertices
    if any(not np.array_equal(v[sn], X[so]) for sn, so in zip(new.surfaces, mesh.surfaces)):
        v = v.copy()
        for sn, so in zip(new.surfaces, mesh.surfaces):
            v[sn] = X[so]
        new = build_mesh(v, new.triangles, new.region, new.surfaces, new.L, new.H, new.x0)
    return new


# ---------------------------------------------------------------------- helpers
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


def _surface_pairs(old: Mesh, new: Mesh):
    """Per particle: (old nodes, new nodes) of the kept surface vertices and midpoints."""
    pairs = []
    for k in range(old.n_particles):
        so, sn = old.surfaces[k], new.surfaces[k]
        if so.size != sn.size:
            raise ValueError(f"surface {k} has {sn.size} nodes on the new mesh, {so.size} before")
        pairs.append((np.concatenate([so, old.surface_mid[k]]),
                      np.concatenate([sn, new.surface_mid[k]])))
    return pairs


# ---------------------------------------------------------------------- projection
def project_state(old_problem: FlowProblem, state, new_problem: FlowProblem) -> np.ndarray:
    """Interpolate a state's unknowns onto a new mesh.

    Parameters
    ----------
    old_problem : problem of the mesh the state lives on.
    state : the :class:`~almansi.stepper.State`; the old mesh is taken at ``state.X``.
    new_problem : problem on the new mesh (same particles, surfaces kept).

    Returns
    -------
    U_new : (new_problem.n,) unknowns on the new layout.
    """
    old = old_problem.mesh.with_vertices(state.X)
    new = new_problem.mesh
    U = np.asarray(state.U, dtype=np.float64)
    U_new = np.zeros(new_problem.n)
    loc = TriangleLocator(old.vertices, old.triangles)
    pairs = _surface_pairs(old, new)
    nvo, nvn = old.n_vel, new.n_vel

    # velocity: P2 at one node per new velocity DOF
    _, rep = np.unique(new.vel_dof, return_index=True)            # (n_vel_new,)
    tri, bary = loc.locate(new.nodes[rep])
    phi = p2_values(bary)                                          # (n_vel_new, 6)
    dof = old.vel_dof[old.cells[tri]]                              # (n_vel_new, 6)
    U_new[:nvn] = np.einsum("mi,mi->m", phi, U[dof])
    U_new[nvn:2 * nvn] = np.einsum("mi,mi->m", phi, U[nvo + dof])
    for no, nn in pairs:
        U_new[new.vel_dof[nn]] = U[old.vel_dof[no]]
        U_new[nvn + new.vel_dof[nn]] = U[nvo + old.vel_dof[no]]

    # pressure: P1 inside the same region
    po, pn = 2 * nvo, 2 * nvn
    n_reg = int(max(old.region.max(), new.region.max())) + 1
    for r in range(n_reg):
        sel = np.flatnonzero(new.p_region == r)                    # (m_r,)
        if sel.size == 0:
            continue
        tri, bary = loc.locate(new.vertices[new.p_vertex[sel]], old.region == r)
        if np.any(tri < 0):
            raise ValueError(f"region {r} has no triangles on the old mesh")
        U_new[pn + sel] = np.einsum("mi,mi->m", bary, U[po + old.p_cells[tri]])
    keys_o, keys_n = _pressure_keys(old, n_reg), _pressure_keys(new, n_reg)
    for k, (so, sn) in enumerate(zip(old.surfaces, new.surfaces)):
        for r in (0, k + 1):
            U_new[pn + _pressure_dof(keys_n, n_reg, sn, r)] = \
                U[po + _pressure_dof(keys_o, n_reg, so, r)]

    # solid stress: P2 inside the same particle
    if new_problem.solid is not None and old_problem.solid is not None:
        so_, sn_ = old_problem.stress, new_problem.stress
        tau_o = U[so_.offset:so_.offset + so_.n].reshape(-1, 3)        # (n_tau_old, 3)
        tau_n = np.zeros((sn_.node.size, 3))                           # (n_tau_new, 3)
        node_tau_o = _node_to_stress(old, so_.node)
        node_tau_n = _node_to_stress(new, sn_.node)
        node_reg = np.zeros(new.nodes.shape[0], dtype=np.int64)
        node_reg[new.cells[sn_.tris]] = new.region[sn_.tris][:, None]
        reg = node_reg[sn_.node]                                       # (n_tau_new,)
        for r in range(1, n_reg):
            sel = np.flatnonzero(reg == r)
            if sel.size == 0:
                continue
            tri, bary = loc.locate(new.nodes[sn_.node[sel]], old.region == r)
            idx = node_tau_o[old.cells[tri]]                           # (m, 6)
            tau_n[sel] = np.einsum("mi,mia->ma", p2_values(bary), tau_o[idx])
        for no, nn in pairs:
            tau_n[node_tau_n[nn]] = tau_o[node_tau_o[no]]
        U_new[sn_.offset:sn_.offset + sn_.n] = tau_n.ravel()
    return U_new
