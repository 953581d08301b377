"""The incompressible flow problem on a fixed mesh: steady Stokes and Navier-Stokes.

Unknown vector layout ``U = [ux (n_vel), uy (n_vel), p (n_p), tau (3 n_tau)]``; the
solid stress block is present only when the particles are elastic solids.  Velocity is P2 and
periodic in x; pressure is P1, continuous inside each region and discontinuous between
regions.  Walls carry Dirichlet velocity (rows replaced by identity rows); one fluid
pressure DOF is pinned, because the pressure of the periodic channel is defined only up
to a constant.  Each particle region's pressure level is left free: the continuity
constraint on that region fixes it.

This module is the *problem* (assemble and solve one state); the clock lives in
:mod:`almansi.simulation.engine`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from almansi.geometry.curved import surface_midpoints
from almansi.fem.elements import p2_dbary, p2_values
from almansi.physics.kernels.flow import assemble_flow
from almansi.physics.kernels.solid import assemble_solid
from almansi.physics.kernels.stress_jumps import assemble_stress_jumps, interior_edge_pairs, patch_dofs
from almansi.physics.kernels.surface import GAUSS_S, GAUSS_W, assemble_surface, surface_edges
from almansi.geometry.mesh import Mesh
from almansi.fem.pattern import build_pattern
from almansi.fem.quadrature import BARY5, W5, triangle_rule

_PHI5 = p2_values(BARY5)       # (7, 6)
_DPHI5 = p2_dbary(BARY5)       # (7, 6, 3)
# Without inertia and body force every fluid integrand is at most quadratic on a
# straight triangle (grad P2 . grad P2, P1 div P2), and the 3-point rule is exact.
_BARY2, _W2 = triangle_rule(2)
_RULE2 = (_BARY2, _W2, p2_values(_BARY2), p2_dbary(_BARY2))
_RULE5 = (BARY5, W5, _PHI5, _DPHI5)
_NO_BULGE = np.zeros((0, 3, 2))


@dataclass(frozen=True, eq=False)
class FlowDofs:
    """Global DOF numbering of the flow unknowns on one mesh."""
    n_vel: int
    n_p: int
    edofs: np.ndarray      # (n_t, 15): ux (6), uy (6), p (3)

    @property
    def n(self) -> int:
        return 2 * self.n_vel + self.n_p

    @staticmethod
    def of(mesh: Mesh) -> "FlowDofs":
        vd = mesh.vel_dof[mesh.cells]                                   # (n_t, 6)
        ed = np.hstack([vd, mesh.n_vel + vd, 2 * mesh.n_vel + mesh.p_cells])
        return FlowDofs(mesh.n_vel, mesh.n_p, np.ascontiguousarray(ed, dtype=np.int64))

    def velocity(self, U: np.ndarray) -> np.ndarray:
        """Velocity at every velocity DOF, ``(n_vel, 2)``."""
        return np.stack([U[:self.n_vel], U[self.n_vel:2 * self.n_vel]], axis=1)

    def pressure(self, U: np.ndarray) -> np.ndarray:
        return U[2 * self.n_vel:]


@dataclass(frozen=True, eq=False)
class StressDofs:
    """Solid stress DOFs: three P2 components on the nodes of every solid triangle.

    Global index of component a (xx, xy, yy) at stress node j: ``offset + 3 j + a``.
    Particles never share a node, so each node belongs to one particle."""
    offset: int
    node: np.ndarray        # (n_tau,) P2 node of each stress node
    tris: np.ndarray        # (n_s,) solid triangles
    sdofs: np.ndarray       # (n_s, 30): vx (6), vy (6), tau_xx (6), tau_xy (6), tau_yy (6)

    @property
    def n(self) -> int:
        return 3 * self.node.size

    @staticmethod
    def of(mesh: Mesh, flow: FlowDofs) -> "StressDofs":
        tris = np.flatnonzero(mesh.region > 0)
        node, local = np.unique(mesh.cells[tris], return_inverse=True)
        local = local.reshape(-1, 6)
        tau = flow.n + 3 * local[:, None, :] + np.arange(3)[None, :, None]   # (n_s, 3, 6)
        sd = np.hstack([flow.edofs[tris, :12], tau.reshape(-1, 18)])
        return StressDofs(flow.n, node, tris, np.ascontiguousarray(sd, dtype=np.int64))

    def stress(self, U: np.ndarray) -> np.ndarray:
        """(tau_xx, tau_xy, tau_yy) at every stress node, ``(n_tau, 3)``."""
        return U[self.offset:self.offset + self.n].reshape(-1, 3)


@dataclass(frozen=True, kw_only=True)
class Solid:
    """The elastic particles of a problem: capillary number per particle, a law and the
    discretization of the stress transport.

    Every field is required: the values are the case's (:mod:`almansi.config.schema`,
    the only home of their defaults)."""
    ca: tuple               # per particle
    lower: float            # law weights, see almansi.physics.constitutive
    upper: float
    supg: float             # SUPG coefficient of the stress transport (0: Galerkin)
    cip: float              # gradient-jump penalty of the stress, kernels/stress_jumps.py
    surface_term: bool      # skew surface term, almansi.physics.kernels.surface
    trace: str              # "transported", or "constrained": det B = 1, kernels/solid.py
    viscosity: float        # of the solid over the fluid's (0: purely elastic)


class FlowProblem:
    """Assembles R(U) and J(U) of the flow equations on a mesh.

    Parameters
    ----------
    mesh : the mesh.
    Re : Reynolds number (0 selects the Stokes problem: no inertia terms are assembled).
    viscosity : per-region viscosity, ``(n_regions,)`` (1 for the fluid).
    wall_velocity : function ``(x (m,), y (m,), t) -> (m, 2)`` of the wall values.
    force : optional body force ``(x (..), y (..), t) -> (.., 2)``.
    solid : optional :class:`Solid`: the particle regions are elastic solids (extra
        stress unknowns) of viscosity ``solid.viscosity`` (0: none); without it they
        are fluid of ``viscosity``.
    """

    def __init__(self, mesh: Mesh, Re: float, viscosity=None, wall_velocity=None,
                 force=None, solid: Solid | None = None):
        self.mesh = mesh
        self.Re = float(Re)
        self.dofs = FlowDofs.of(mesh)
        self.solid = solid if (solid is not None and mesh.n_particles) else None
        n_reg = int(mesh.region.max()) + 1
        visc = np.ones(n_reg) if viscosity is None else np.asarray(viscosity, float)
        # the blocks of the Jacobian, each with its own scatter map (fem/pattern.py)
        blocks = {"flow": (self.dofs.edofs, self.dofs.edofs)}
        self.n = self.dofs.n
        if self.solid is not None:
            visc = np.concatenate([visc[:1], np.full(n_reg - 1, float(self.solid.viscosity))])
            self.stress = StressDofs.of(mesh, self.dofs)
            blocks["solid"] = (self.stress.sdofs, self.stress.sdofs)
            self.n += self.stress.n
            ca = np.asarray(self.solid.ca, float)
            self._ca = ca[mesh.region[self.stress.tris] - 1]            # (n_s,)
            self._solid_tris = np.ascontiguousarray(mesh.triangles[self.stress.tris])
            self._edge_tri, self._edge_loc = surface_edges(mesh, self.stress.tris)
            if self.solid.cip > 0:
                self._pair_tri, self._pair_loc = interior_edge_pairs(mesh, self.stress.tris)
                pd = patch_dofs(self.stress.sdofs, self._pair_tri)
                blocks["stress_jumps"] = (pd, pd)
            self._det_sign = 0.0
            if self.solid.trace == "constrained":
                s = self.solid
                if (s.lower, s.upper) not in ((1.0, 0.0), (0.0, 1.0)):
                    raise ValueError("a constrained trace needs the almansi or the "
                                     "neo_hookean law")
                self._det_sign = -1.0 if s.lower == 1.0 else 1.0
        self.pattern = build_pattern(self.n, blocks)
        self.mu = visc[mesh.region]                                     # (n_t,)
        # curved surfaces: (triangle, local edge, index into the concatenated surface
        # midpoints) of every triangle edge on a particle surface
        self._curved_edges = None
        if mesh.curved and mesh.n_particles:
            mids = np.concatenate(mesh.surface_mid)
            where = np.full(mesh.nodes.shape[0], -1, dtype=np.int64)
            where[mids] = np.arange(mids.size)
            t, j = np.nonzero(where[mesh.cells[:, 3:]] >= 0)
            self._curved_edges = (t, j, where[mesh.cells[t, 3 + j]])
        # the degree-2 rule is exact for the Stokes terms on straight triangles only
        self._fluid_rule = (_RULE2 if (self.Re == 0 and force is None and not mesh.curved)
                            else _RULE5)
        self.wall_velocity = wall_velocity
        self.force = force
        # Dirichlet rows: both components on both walls, and one pinned fluid pressure
        wall_nodes = np.concatenate([mesh.wall_bottom, mesh.wall_top])
        vd = mesh.vel_dof[wall_nodes]
        self._wall_nodes = wall_nodes
        fluid_p = np.flatnonzero(mesh.p_region == 0)
        self.pinned_p = 2 * mesh.n_vel + int(fluid_p[0])
        self.dirichlet_rows = np.concatenate([vd, mesh.n_vel + vd, [self.pinned_p]])
        ip = self.pattern.indptr
        self._dir_pos = np.concatenate([np.arange(ip[r], ip[r + 1]) for r in self.dirichlet_rows])
        self._dir_diag = self.pattern.diag[self.dirichlet_rows]
        self._no_force = np.zeros((0, W5.size, 2))
        self._zeros = np.zeros(self.n)

    # ---------------------------------------------------------------- boundary data
    def dof_coordinates(self) -> np.ndarray:
        """Position of every unknown on the mesh as made, ``(n, 2)``: velocity at its
        node (a periodic pair at one of the two), pressure at its vertex, stress at its
        node.  The METIS ordering joins the groups of unknowns that share a point."""
        m = self.mesh
        vel = np.zeros((m.n_vel, 2))
        vel[m.vel_dof] = m.nodes
        parts = [vel, vel, m.vertices[m.p_vertex]]
        if self.solid is not None:
            parts.append(np.repeat(m.nodes[self.stress.node], 3, axis=0))
        xy = np.vstack(parts)
        assert xy.shape[0] == self.n
        return xy

    def ordering_hints(self) -> dict:
        """What the fill-reducing ordering should know of the unknowns, as keyword
        arguments of :meth:`almansi.solve.interface.LinearSolver.set_coordinates`:

        * ``xy`` ``(n, 2)``: :meth:`dof_coordinates`;
        * ``priority`` ``(n,)``: stress 0, velocity 1, pressure 2.  Inside each block of
          the nested dissection the stress unknowns are then eliminated first: that
          fills in the velocity diagonal of a solid's momentum rows (``div tau``) before
          a velocity is eliminated, and the velocity block before a pressure;
        * ``groups`` ``(n,)``, only when a solid has no velocity diagonal of its own
          (Re = 0: no inertia, and a solid with no viscosity): the velocity and the
          stress unknowns of one node share a label, so that a separator never takes a
          node's stress without its velocity.  Without it about 1 in 10 solid
          velocities finds its diagonal still zero when its turn comes, and the
          threshold pivoting that follows doubles the fill (``tools/bench/bench_orderings.py
          --re 0``).  With inertia the diagonal is there and the finer merge of
          identical neighbourhoods orders better.
        """
        m = self.mesh
        nv, n_p = m.n_vel, m.n_p
        priority = np.concatenate([np.ones(2 * nv, np.int8), np.full(n_p, 2, np.int8)]
                                  + ([np.zeros(self.stress.n, np.int8)] if self.solid is not None else []))
        hints = dict(xy=self.dof_coordinates(), priority=priority)
        if self.solid is not None and self.Re == 0 and self.solid.viscosity == 0:
            v = np.arange(nv)
            hints["groups"] = np.concatenate([v, v, nv + np.arange(n_p),
                                              np.repeat(m.vel_dof[self.stress.node], 3)])
        return hints

    def dirichlet_values(self, t: float) -> np.ndarray:
        """Values of the Dirichlet rows at time t, ``(n_dirichlet,)``."""
        xy = self.mesh.nodes[self._wall_nodes]
        if self.wall_velocity is None:
            g = np.zeros((xy.shape[0], 2))
        else:
            g = np.asarray(self.wall_velocity(xy[:, 0], xy[:, 1], t), float).reshape(-1, 2)
        return np.concatenate([g[:, 0], g[:, 1], [0.0]])

    def impose(self, U: np.ndarray, t: float) -> None:
        """Set the Dirichlet DOFs of U to their values at time t."""
        U[self.dirichlet_rows] = self.dirichlet_values(t)

    def force_at_quadrature(self, t: float) -> np.ndarray:
        """Body force at the quadrature points, ``(n_t, n_q, 2)``."""
        if self.force is None:
            return self._no_force
        v = self.mesh.vertices[self.mesh.triangles]                     # (n_t, 3, 2)
        xq = np.einsum("qk,tkd->tqd", BARY5, v)                         # (n_t, n_q, 2)
        f = np.asarray(self.force(xq[..., 0], xq[..., 1], t), float)
        return np.ascontiguousarray(f.reshape(xq.shape))

    # ---------------------------------------------------------------- assembly
    def element_bulges(self, vertices) -> np.ndarray:
        """Offsets of the midpoint nodes from the edge centres, ``(n_t, 3, 2)``, on
        the geometry ``vertices``; ``(0, 3, 2)`` when every triangle is straight."""
        if self._curved_edges is None:
            return _NO_BULGE
        m = self.mesh
        t, j, idx = self._curved_edges
        mid = np.vstack([surface_midpoints(vertices[s]) for s in m.surfaces])
        a = m.triangles[t, j]
        b = m.triangles[t, (j + 1) % 3]
        bulge = np.zeros((m.n_triangles, 3, 2))
        bulge[t, j] = mid[idx] - 0.5 * (vertices[a] + vertices[b])
        return bulge

    def assemble(self, U, t, a0=0.0, hist=None, mesh_velocity=None, inertia=None,
                 force_q=None, vertices=None, jacobian=True):
        """Residual and Jacobian at U.  ``du/dt ~ a0 U + hist`` (also for the stress).

        ``vertices`` overrides the mesh geometry (ALE iterations on a fixed topology).
        Returns ``(A csr_matrix, R (N,))`` with Dirichlet rows replaced by identity rows
        and residual ``U - g`` there; ``A`` is None when ``jacobian`` is False.
        """
        m = self.mesh
        verts = m.vertices if vertices is None else vertices
        inertia = self.Re > 0 if inertia is None else inertia
        hist = self._zeros if hist is None else hist
        wm = self._zeros if mesh_velocity is None else mesh_velocity
        data = np.zeros(self.pattern.nnz if jacobian else 0)
        jac = bool(jacobian)
        R = np.zeros(self.n)
        fq = self.force_at_quadrature(t) if force_q is None else force_q
        rule = self._fluid_rule if not inertia else _RULE5
        bulge = self.element_bulges(verts)
        sbulge = bulge                                                  # (n_s, 3, 2) solid
        if bulge.shape[0] and self.solid is not None:
            sbulge = np.ascontiguousarray(bulge[self.stress.tris])
        assemble_flow(verts, m.triangles, bulge, self.dofs.edofs, self.mu, U, hist, wm,
                      fq, self.Re, float(a0), bool(inertia), *rule,
                      self.pattern.maps["flow"], data, R, jac)
        if self.solid is not None:
            assemble_solid(verts, self._solid_tris, sbulge, self.stress.sdofs, self._ca,
                           self.solid.lower, self.solid.upper, U, hist, wm, float(a0),
                           W5, _PHI5, _DPHI5, self.pattern.maps["solid"], data, R, jac,
                           float(self.solid.supg), self._det_sign)
            if self.solid.surface_term:
                if bulge.shape[0]:
                    raise ValueError("experimental.surface_term is not available with "
                                     "mesh.curved_surfaces")
                assemble_surface(verts, self._solid_tris, self.stress.sdofs, self._ca,
                                 self._edge_tri, self._edge_loc, U, wm, GAUSS_S, GAUSS_W,
                                 self.pattern.maps["solid"], data, R, jac,
                                 self._det_sign != 0.0)
            if self.solid.cip > 0:
                assemble_stress_jumps(verts, self._solid_tris, sbulge, self.stress.sdofs,
                                      self._ca, self._pair_tri, self._pair_loc, U, wm,
                                      float(self.solid.cip), GAUSS_S, GAUSS_W,
                                      self.pattern.maps["stress_jumps"], data, R, jac,
                                      self._det_sign != 0.0)
        R[self.dirichlet_rows] = U[self.dirichlet_rows] - self.dirichlet_values(t)
        if not jacobian:
            return None, R
        data[self._dir_pos] = 0.0
        data[self._dir_diag] = 1.0
        return self.pattern.matrix(data), R

    # ---------------------------------------------------------------- solves
    def solve_steady(self, newton, U=None, t=0.0):
        """Steady state (Stokes when Re = 0, Navier-Stokes otherwise).

        Parameters
        ----------
        newton : a nonlinear solver: any object whose ``solve(assemble, U, pattern_id)``
            iterates ``U`` in place to a root of ``assemble(U, jacobian) -> (A, R)`` and
            returns its statistics (:class:`almansi.solve.newton.NewtonSolver`).
        U : optional first iterate ``(n,)`` (default: zero); it is copied.
        t : time of the boundary data and body force.

        Returns
        -------
        (U, stats) : the steady state and what ``newton.solve`` returned.
        """
        U = np.zeros(self.n) if U is None else U.copy()
        self.impose(U, t)
        fq = self.force_at_quadrature(t)
        stats = newton.solve(lambda V, jac=True: self.assemble(V, t, force_q=fq, jacobian=jac),
                             U, id(self.pattern))
        return U, stats
