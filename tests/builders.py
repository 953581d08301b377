"""The objects of the lower layers (meshes, the solid, solvers, the stepper) built with
the settings of a case, by default the default ``Case()`` of :mod:`almansi.config.schema`.

The lower layers have no defaults of their own for what a case sets; a test that builds
them directly takes the values from here, so that it builds what the command line builds
unless it says otherwise (a keyword override of one setting).
"""
from __future__ import annotations

import numpy as np

from almansi.config.schema import Case
from almansi.geometry import meshgen
from almansi.geometry import remesh as _remesh
from almansi.geometry.ale import MeshMotion
from almansi.physics.constitutive import law
from almansi.physics.problem import Solid
from almansi.solve.interface import make_solver
from almansi.solve.newton import NewtonSolver
from almansi.stepping.stepper import Stepper

#: The case whose settings the builders use unless given another.
DEFAULT = Case()


def solid(ca, *, case: Case = DEFAULT, **overrides) -> Solid:
    """The elastic particles of capillary numbers ``ca`` with the case's law and stress
    discretization; ``overrides`` replace fields of :class:`Solid`."""
    lw = law(case.flow.law)
    values = dict(ca=tuple(ca), lower=lw.lower, upper=lw.upper, supg=case.experimental.supg,
                  cip=case.solver.stress_jump_penalty,
                  surface_term=case.experimental.surface_term, trace=case.solver.stress_trace,
                  viscosity=case.flow.viscosity_ratio)
    values.update(overrides)
    return Solid(**values)


def linear_solver(name: str | None = None, *, case: Case = DEFAULT, **overrides):
    """The case's linear solver (``name`` overrides ``machine.linear_solver``), its
    SuperLU factors in ``machine.factor_precision``; ``overrides`` are backend options."""
    name = case.machine.linear_solver if name is None else name
    opts = {"precision": case.machine.factor_precision} if name == "superlu" else {}
    opts.update(overrides)
    return make_solver(name, **opts)


def newton(linear=None, *, case: Case = DEFAULT, **overrides) -> NewtonSolver:
    """The case's Newton iteration on ``linear`` (default :func:`linear_solver`)."""
    values = dict(tol=case.newton_tolerance(), max_iter=case.solver.newton_max_iter)
    values.update(overrides)
    return NewtonSolver(linear_solver(case=case) if linear is None else linear, **values)


def mesh_sizes(*, case: Case = DEFAULT, **overrides) -> dict:
    """The element sizes of the case's mesh, as keyword arguments of
    :func:`almansi.geometry.meshgen.channel_mesh` and :func:`almansi.geometry.remesh.remesh`."""
    m = case.mesh
    values = dict(far_size=m.far_size, grading=m.grading, wall_size=m.wall_size,
                  gap_elements=m.gap_elements)
    values.update(overrides)
    return values


def channel_mesh(L: float, H: float, shapes=(), *, case: Case = DEFAULT, x0: float = 0.0,
                 **overrides):
    """:func:`almansi.geometry.meshgen.channel_mesh` with the case's element sizes."""
    return meshgen.channel_mesh(L, H, shapes, x0=x0, **mesh_sizes(case=case, **overrides))


def remesh(mesh, X, *, case: Case = DEFAULT, plan=None, **overrides):
    """:func:`almansi.geometry.remesh.remesh` with the case's element sizes."""
    return _remesh.remesh(mesh, X, plan=plan, **mesh_sizes(case=case, **overrides))


def remesh_criteria(*, case: Case = DEFAULT, **overrides) -> dict:
    """The case's element-quality bounds, as keyword arguments of
    :func:`almansi.geometry.remesh.needs_remesh`."""
    m = case.mesh
    values = dict(min_angle=m.remesh_min_angle, min_radius_ratio=m.remesh_radius_ratio,
                  max_area_change=m.remesh_area_change)
    values.update(overrides)
    return values


def surface_spacing(mesh) -> tuple:
    """Per particle, the mean edge length of its surface polygon: the base spacing a
    case gives a circle of that many nodes (pi d / n), to O(1/n^2)."""
    out = []
    for s in mesh.surfaces:
        P = mesh.vertices[s]
        out.append(float(np.mean(np.linalg.norm(np.roll(P, -1, 0) - P, axis=1))))
    return tuple(out)


def motion_settings(mesh, *, case: Case = DEFAULT, **overrides) -> dict:
    """The case's mesh-motion settings, as keyword arguments of
    :class:`almansi.geometry.ale.MeshMotion` (base spacing: :func:`surface_spacing`)."""
    values = dict(relax_time=case.mesh.surface_relax,
                  normals=case.experimental.surface_normals,
                  base_spacing=surface_spacing(mesh), gap_elements=case.mesh.gap_elements,
                  max_turn=case.surface_turn_limit())
    values.update(overrides)
    return values


def mesh_motion(mesh, *, case: Case = DEFAULT, **overrides) -> MeshMotion:
    """The case's mesh-motion solver on ``mesh``."""
    return MeshMotion(mesh, **motion_settings(mesh, case=case, **overrides))


def stepper(problem, newton_solver=None, *, case: Case = DEFAULT, **overrides) -> Stepper:
    """The case's stepper of ``problem`` with ``newton_solver`` (default :func:`newton`)."""
    motion = motion_settings(problem.mesh, case=case)
    values = dict(scheme_name=case.time.scheme, geometry=case.solver.geometry,
                  surface_relax=motion["relax_time"], surface_normals=motion["normals"],
                  base_spacing=motion["base_spacing"], gap_elements=motion["gap_elements"],
                  max_turn=motion["max_turn"])
    values.update(overrides)
    return Stepper(problem, newton(case=case) if newton_solver is None else newton_solver,
                   **values)


def grid_graph(m: int):
    """The 9-point graph of an m x m grid (P1 on squares), ``(m^2, m^2)`` int8 CSR,
    and its points ``(m^2, 2)``."""
    import scipy.sparse as sp
    i = np.arange(m * m)
    x, y = i % m, i // m
    rows, cols = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            if dx == dy == 0:
                continue
            xx, yy = x + dx, y + dy
            ok = (xx >= 0) & (xx < m) & (yy >= 0) & (yy < m)
            rows.append(i[ok])
            cols.append((yy * m + xx)[ok])
    r, c = np.concatenate(rows), np.concatenate(cols)
    S = sp.csr_matrix((np.ones(r.size, np.int8), (r, c)), shape=(m * m, m * m))
    return S, np.stack([x, y], axis=1).astype(float)
