"""The incompressible flow problem on a fixed mesh: steady Stokes and Navier-Stokes.

Unknown vector layout ``U = [ux (n_vel), uy (n_vel), p (n_p)]``.  Velocity is P2 and
periodic in x; pressure is P1, continuous inside each region and discontinuous between
regions.  Walls carry Dirichlet velocity (rows replaced by identity rows); one fluid
pressure DOF is pinned, because the pressure of the periodic channel is defined only up
to a constant.  Each particle region's pressure level is left free: the continuity
constraint on that region fixes it.

This module is the *problem* (assemble and solve one state); the clock lives in
:mod:`almansi.simulation`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .elements import p2_dbary, p2_values
from .kernels.flow import assemble_flow
from .mesh import Mesh
from .newton import NewtonSolver
from .pattern import build_pattern
from .quadrature import BARY5, W5

_PHI5 = p2_values(BARY5)       # (7, 6)
_DPHI5 = p2_dbary(BARY5)       # (7, 6, 3)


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


class FlowProblem:
    """Assembles R(U) and J(U) of the flow equations on a mesh.

    Parameters
    ----------
    mesh : the mesh.
    Re : Reynolds number (0 selects the Stokes problem: no inertia terms are assembled).
    viscosity : per-region viscosity, ``(n_regions,)`` (1 for the fluid).
    wall_velocity : function ``(x (m,), y (m,), t) -> (m, 2)`` of the wall values.
    force : optional body force ``(x (..), y (..), t) -> (.., 2)``.
    """

    def __init__(self, mesh: Mesh, Re: float, viscosity=None, wall_velocity=None,
                 force=None):
        self.mesh = mesh
        self.Re = float(Re)
        self.dofs = FlowDofs.of(mesh)
        self.pattern = build_pattern(self.dofs.n, [(self.dofs.edofs, self.dofs.edofs)])
        n_reg = int(mesh.region.max()) + 1
        visc = np.ones(n_reg) if viscosity is None else np.asarray(viscosity, float)
        self.mu = visc[mesh.region]                                     # (n_t,)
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
        self._zeros = np.zeros(self.dofs.n)

    # ---------------------------------------------------------------- boundary data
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
    def assemble(self, U, t, a0=0.0, hist=None, mesh_velocity=None, inertia=None,
                 force_q=None):
        """Residual and Jacobian at U.  ``du/dt ~ a0 U + hist``.

        Returns ``(A csr_matrix, R (N,))`` with Dirichlet rows replaced by identity rows
        and residual ``U - g`` there.
        """
        m = self.mesh
        inertia = self.Re > 0 if inertia is None else inertia
        data = np.zeros(self.pattern.nnz)
        R = np.zeros(self.dofs.n)
        fq = self.force_at_quadrature(t) if force_q is None else force_q
        assemble_flow(m.vertices, m.triangles, self.dofs.edofs, self.mu, U,
                      self._zeros if hist is None else hist,
                      self._zeros if mesh_velocity is None else mesh_velocity,
                      fq, self.Re, float(a0), bool(inertia), BARY5, W5, _PHI5, _DPHI5,
                      self.pattern.maps[0], data, R)
        data[self._dir_pos] = 0.0
        data[self._dir_diag] = 1.0
        R[self.dirichlet_rows] = U[self.dirichlet_rows] - self.dirichlet_values(t)
        return self.pattern.matrix(data), R

    # ---------------------------------------------------------------- solves
    def solve_steady(self, newton: NewtonSolver, U=None, t=0.0):
        """Steady state (Stokes when Re = 0, Navier-Stokes otherwise)."""
        U = np.zeros(self.dofs.n) if U is None else U.copy()
        self.impose(U, t)
        fq = self.force_at_quadrature(t)
        stats = newton.solve(lambda V: self.assemble(V, t, force_q=fq), U, id(self.pattern))
        return U, stats

    def step(self, newton: NewtonSolver, U_now, U_prev, t_new, coeffs):
        """One implicit step to ``t_new``: du/dt ~ a0 U + a1 U_now + a2 U_prev."""
        a0, a1, a2 = coeffs
        hist = a1 * U_now + (a2 * U_prev if a2 != 0.0 else 0.0)
        U = U_now.copy()
        self.impose(U, t_new)
        fq = self.force_at_quadrature(t_new)
        stats = newton.solve(lambda V: self.assemble(V, t_new, a0, hist, force_q=fq),
                             U, id(self.pattern))
        return U, stats
