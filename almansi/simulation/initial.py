"""The solid's state at the start of a run: unstressed circles, or the exact steady
tank-treading state of unbounded shear (``start.shape = "tank_treading"``).

The solid's state is its left Cauchy-Green tensor B, which the stress unknowns stand for
through the law (:mod:`almansi.physics.constitutive`):

    almansi      B^-1 = I - Ca tau      ->  tau = (I - B^-1) / Ca
    neo_hookean  B    = I + Ca tau      ->  tau = (B - I) / Ca

A tank-treading start gives each particle the ellipse and the uniform B of
:func:`almansi.physics.exact.tank_treading` at its capillary number times the shear rate
(the wall speed): B = F F^T with F = B^(1/2), which maps the particle's undeformed circle
onto the ellipse, so the state is one the particle reaches from its circle exactly (its
memory holds the circle, det B = 1) and only the confinement's and the neighbours'
correction is left to the run.
"""
from __future__ import annotations

import numpy as np

from almansi.config import Case, CaseError
from almansi.geometry.meshgen import ellipse_clash
from almansi.geometry.shape import fit_ellipse
from almansi.physics.constitutive import law
from almansi.physics.exact import tank_treading


#: a mesh handed to the run whose particle D is off the tank-treading D by more than this
#: fraction has not been made for a tank-treading start
MESH_D_MISMATCH = 0.25


def start_shape(case: Case, given=None) -> tuple[str, str]:
    """The shape the particles of ``case`` start in, ``"circle"`` or ``"tank_treading"``,
    and why (``start.shape = "auto"``: tank-treading unless the walls are oscillatory,
    the run continues another one, or the ellipses do not fit).  ``given``: the mesh the
    run starts on when it was not made from the case; the stress must describe its
    shapes, so circles on it start unstressed.

    Raises
    ------
    CaseError : ``start.shape = "tank_treading"`` on a ``given`` mesh of circles, or where
        the ellipses clash (:func:`~almansi.geometry.meshgen.ellipse_clash`).
    """
    shape = case.start.shape
    if given is not None and shape != "circle" and case.particles:
        D_mesh = [fit_ellipse(given.vertices[s]).D for s in given.surfaces]
        D_tt = [D for D, _ in _deformations(case)]
        if any(abs(a - b) > MESH_D_MISMATCH * b for a, b in zip(D_mesh, D_tt)):
            if shape == "tank_treading":
                raise CaseError(f"{case.source}: start.shape: 'tank_treading', but the mesh "
                                "the run was given has the particles' circles")
            return "circle", "the mesh the run was given has circles"
    if shape == "circle":
        return shape, "asked for"
    if shape == "tank_treading":
        why = ellipse_clash(case, _deformations(case)) if case.particles else ""
        if why:
            raise CaseError(f"{case.source}: start.shape: {why}")
        return shape, "asked for"
    if not case.particles:
        return "circle", "no particles"
    if case.start.from_run is not None:
        return "circle", "the state of start.from_run"
    if case.channel.wall_motion == "oscillatory":
        return "circle", "oscillatory walls have no steady state"
    why = ellipse_clash(case, _deformations(case))
    if why:
        return "circle", why
    return "tank_treading", "the steady state of unbounded shear fits"


def _deformations(case: Case):
    s = case.channel.wall_speed
    return [tank_treading(case.particle_ca(i) * s)[:2] for i in range(len(case.particles))]


def start_deformations(case: Case, shape: str | None = None):
    """``[(D, phi)]`` of each particle's first shape (phi in radians), or None for
    circles; ``shape`` the start already decided (default: :func:`start_shape`'s)."""
    shape = start_shape(case)[0] if shape is None else shape
    return _deformations(case) if shape == "tank_treading" else None


def node_particles(problem) -> np.ndarray:
    """The particle (0, 1, ...) of every stress node of ``problem``, ``(n_tau,)``."""
    mesh, sd = problem.mesh, problem.stress
    owner = np.zeros(len(mesh.nodes), np.int64)
    owner[mesh.cells[sd.tris]] = mesh.region[sd.tris][:, None]     # region k + 1: particle k
    return owner[sd.node] - 1


def tank_treading_stress(case: Case, problem, U: np.ndarray) -> np.ndarray:
    """``U`` (a copy) with each particle's stress that of its tank-treading B."""
    U = np.array(U, dtype=np.float64, copy=True)
    if problem.solid is None:
        return U
    lw = law(case.flow.law)
    sign = lw.upper - lw.lower                     # +1: B = I + Ca tau; -1: B^-1 = I - Ca tau
    s = case.channel.wall_speed
    rows = []
    for i in range(len(case.particles)):
        ca = case.particle_ca(i)
        B = tank_treading(ca * s)[2]
        M = B if sign > 0 else np.linalg.inv(B)
        t = sign * (M - np.eye(2)) / ca
        rows.append((t[0, 0], t[0, 1], t[1, 1]))
    sd = problem.stress
    tau = U[sd.offset:sd.offset + sd.n].reshape(-1, 3)                     # view into U
    tau[:] = np.asarray(rows)[node_particles(problem)]
    return U
