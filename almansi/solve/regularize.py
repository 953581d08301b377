"""A Jacobian-only pseudo-mass for the Stokes scene (Re = 0 with elastic particles).

Without inertia the velocity rows of a node inside a solid have no diagonal: the solid
has no viscosity, and the ``rho / dt M`` of Re > 0 is not there.  The diagonal only
appears in the LU once the stress unknowns around the node are eliminated, and for
about 1 row in 15 it is still zero (below 1e-7 of its column) when the row's turn
comes.  SuperLU then pivots off the diagonal, leaves the fill-reducing order (1.5-1.9x
the fill of Re = 0.125 on the same mesh), and single-precision factors of that matrix
fail their accuracy check, so the pattern is factored in double precision from then on.

:func:`stokes_shift` gives those rows a small pseudo-mass, ``PSEUDO_MASS`` times the
diagonal of the P2 mass matrix, which :class:`almansi.solve.newton.NewtonSolver` adds
to the matrix it factors but not to the residual.  The root of the Newton iteration
(the converged step) is the one of the exact residual; only the contraction of the
modified Newton iteration, which already runs with stale factors, changes
(docs/notes/2026-12-17-stokes-cost.md: the choice of ``PSEUDO_MASS``).
"""
from __future__ import annotations

import numpy as np

from almansi.fem.elements import p2_values
from almansi.fem.quadrature import triangle_rule

__all__ = ["PSEUDO_MASS", "stokes_shift", "mass_diagonal"]

#: Pseudo-mass of the velocity rows without a diagonal, per unit area (in units of
#: fluid viscosity x shear rate / (gamma d)^2: Re / dt would be the inertia's).  Large
#: enough that all but a few pivots stay on the diagonal (0, 6 and 36 of 22k, 36k and
#: 67k unknowns at 64, 100 and 150 surface nodes), small enough that the modified
#: Newton iteration still contracts by 0.15-0.3 in its slowest mode, which Anderson
#: acceleration removes.
PSEUDO_MASS = 0.1

_B4, _W4 = triangle_rule(4)
_P4 = p2_values(_B4)
#: Diagonal of the P2 mass matrix of a straight triangle, over its area.
_MASS_DIAG = np.einsum("q,qi,qi->i", _W4, _P4, _P4)


def mass_diagonal(mesh, vertices=None) -> np.ndarray:
    """Diagonal of the P2 mass matrix at every velocity DOF, ``(n_vel,)``, on the
    straight triangles of ``vertices`` (default: the mesh as made)."""
    v = (mesh.vertices if vertices is None else vertices)[mesh.triangles]
    area = 0.5 * np.abs((v[:, 1, 0] - v[:, 0, 0]) * (v[:, 2, 1] - v[:, 0, 1])
                        - (v[:, 2, 0] - v[:, 0, 0]) * (v[:, 1, 1] - v[:, 0, 1]))
    dof = mesh.vel_dof[mesh.cells]                                     # (n_t, 6)
    return np.bincount(dof.ravel(), weights=(area[:, None] * _MASS_DIAG).ravel(),
                       minlength=mesh.n_vel)


def stokes_shift(problem, pseudo_mass: float | None = None):
    """``(positions, values)`` to add to the stored values of ``problem``'s Jacobian
    (CSR in its pattern) before it is factored, or None when every velocity row has a
    diagonal (Re > 0, or no region without viscosity).

    The rows are both velocity components of every P2 node all of whose triangles have
    no viscosity (the inside of a solid), Dirichlet rows left out; the values are
    ``pseudo_mass`` (default :data:`PSEUDO_MASS`) times the mass-matrix diagonal on the
    mesh as made (so a problem rebuilt from a checkpoint gets the same shift).
    """
    pseudo_mass = PSEUDO_MASS if pseudo_mass is None else float(pseudo_mass)
    if problem.Re > 0 or pseudo_mass <= 0:
        return None
    m = problem.mesh
    viscous = np.zeros(m.n_vel, bool)
    viscous[m.vel_dof[m.cells[problem.mu > 0]].ravel()] = True
    nodes = np.flatnonzero(~viscous)
    if nodes.size == 0:
        return None
    rows = np.concatenate([nodes, m.n_vel + nodes])
    rows = rows[~np.isin(rows, problem.dirichlet_rows)]
    md = mass_diagonal(m)
    pos = problem.pattern.diag[rows]
    return pos, pseudo_mass * md[rows % m.n_vel]
