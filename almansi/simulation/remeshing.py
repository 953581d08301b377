"""When and how a running simulation regenerates its mesh.

:func:`remesh_reason` says why the current mesh must go ('' when it need not): poor
element quality (``mesh.remesh_min_angle``, ``remesh_radius_ratio``,
``remesh_area_change``), a particle near the periodic cut (straight, or winding between
the particles where no straight cut is clear: :mod:`almansi.geometry.cut`), or a surface whose node
spacing no longer follows its target (a narrow gap, a stretched surface).  The quality
bounds are those of the case, but never above :data:`MADE_QUALITY_FRACTION` times what
the mesher achieved on the current mesh: where a surface leaves `triangle` no better
than the bound (it may not split surface edges), a remesh would make the same mesh
again, and the trigger would fire at every step.
:func:`remesh_now` plans the new mesh (the cut, which surfaces are redistributed), makes
it with `triangle` around the current surfaces, and projects every kept time level onto
it (:class:`~almansi.physics.projection.Projector`), so that BDF2 continues without a restart.
"""
from __future__ import annotations

import logging
from collections import deque

import numpy as np

from almansi.errors import MeshError, SolverFailure
from almansi.geometry import cut as cutlib
from almansi.geometry.gaps import surface_targets
from almansi.geometry.mesh import signed_areas
from almansi.geometry.quality import min_angles, radius_ratios
from almansi.geometry.remesh import needs_remesh, plan_remesh, remesh
from almansi.physics.projection import Projector
from almansi.simulation.setup import build_problem
from almansi.stepping.stepper import State

log = logging.getLogger("almansi.run")

#: a particle this close to the periodic cut (in diameters) triggers a remesh ...
CUT_TRIGGER = 0.1
#: ... which keeps the cut only if the clearance is at least this (in diameters)
CUT_KEEP = 0.5
#: a surface edge this many times longer than its target triggers a remesh
SPACING_TRIGGER = 2.0
#: the quality bounds are at most this fraction of the current mesh's as made (0: the
#: case's bounds alone)
MADE_QUALITY_FRACTION = 0.9


def made_quality(sim) -> tuple[float, float]:
    """Smallest angle (degrees) and radius ratio of the current mesh as it was made."""
    mesh = sim.problem.mesh
    cached = getattr(sim, "_made_quality", None)
    if cached is None or cached[0] is not mesh:
        cached = (mesh, float(min_angles(mesh).min()), float(radius_ratios(mesh).min()))
        sim._made_quality = cached
    return cached[1], cached[2]


def quality_bounds(sim) -> tuple[float, float]:
    """The smallest angle and radius ratio below which the current mesh is remeshed."""
    m = sim.case.mesh
    if MADE_QUALITY_FRACTION <= 0:
        return m.remesh_min_angle, m.remesh_radius_ratio
    angle, ratio = made_quality(sim)
    return (min(m.remesh_min_angle, MADE_QUALITY_FRACTION * angle),
            min(m.remesh_radius_ratio, MADE_QUALITY_FRACTION * ratio))


def remesh_reason(sim) -> str:
    """Why the current mesh of ``sim`` must be regenerated ('' when it need not be)."""
    m = sim.case.mesh
    if not sim.stepper.moving:
        return ""
    mesh = sim.stepper.mesh_at(sim.state)
    if m.remesh_min_angle > 0 or m.remesh_radius_ratio > 0 or m.remesh_area_change > 0:
        min_angle, min_ratio = quality_bounds(sim)
        bad, why = needs_remesh(mesh, min_angle=min_angle, min_radius_ratio=min_ratio,
                                areas0=sim.areas_made, max_area_change=m.remesh_area_change)
        if bad:
            return why
    polys = [mesh.vertices[s] for s in mesh.surfaces]
    c = cutlib.clearance_of(polys, mesh.L, mesh.H, mesh.x0, mesh.cut)
    winding = winding_clearance(sim)
    trigger = (CUT_TRIGGER * sim.diameters.min() if mesh.cut is None
               else 0.5 * cutlib.KEEP_FRACTION * winding)
    if c < trigger:
        try:
            x0, cut = cutlib.place_cut(polys, mesh.L, mesh.H, x0=mesh.x0, cut=mesh.cut,
                                       keep_if=CUT_KEEP * sim.diameters.min(),
                                       clearance=winding)
        except ValueError as exc:       # no straight and no winding cut is clear
            raise SolverFailure(f"{exc} (t = {sim.state.t:.6g})") from exc
        if cutlib.clearance_of(polys, mesh.L, mesh.H, x0, cut) > 2 * c:   # only if it helps
            where = (f"x = {mesh.x0:.4g}" if mesh.cut is None else
                     f"(winding, from x = {mesh.x0:.4g})")
            return f"a particle is {c:.3g} from the periodic cut {where}"
    max_turn = sim.case.surface_turn_limit()
    if m.gap_elements > 0 or max_turn > 0:
        targets = surface_targets(polys, mesh.L, mesh.H, m.gap_elements, sim.base_spacing,
                                  max_turn)
        for k, (P, h) in enumerate(zip(polys, targets)):
            seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
            worst = float(np.max(seg / (0.5 * (h + np.roll(h, -1)))))
            if worst > SPACING_TRIGGER:
                return (f"surface {k} spacing is {worst:.2f} x its target "
                        f"(narrow gap or stretched surface)")
    return ""


def winding_clearance(sim) -> float:
    """The clearance a winding periodic cut keeps from the surfaces:
    :data:`~almansi.geometry.cut.CLEARANCE_SPACINGS` times the smallest base spacing."""
    return cutlib.CLEARANCE_SPACINGS * float(np.min(sim.base_spacing))


def remesh_now(sim, reason: str = "forced", resample_all: bool = False) -> None:
    """Remesh ``sim`` from its current surfaces (moving the periodic cut and
    redistributing surface nodes where needed, or, with ``resample_all``, on every
    surface) and project every kept time level onto the new mesh.

    Raises
    ------
    SolverFailure
        When no mesh can be made around the surfaces, also with every surface
        redistributed (the state is the last good one: the run stops cleanly)."""
    old_triangles = sim.problem.mesh.n_triangles
    try:
        plan, new_mesh = _new_mesh(sim, resample_all)
    except MeshError as exc:
        if resample_all:
            raise SolverFailure(f"the remesh at t = {sim.state.t:.6g} failed: {exc}") from None
        # a degenerate stretch of a surface (nodes crowded into a sharpening tip) can
        # leave `triangle` unable to keep every surface edge: once more with every
        # surface redistributed at its target spacing
        log.info("remesh at t = %.6g failed (%s); again with every surface redistributed",
                 sim.state.t, exc)
        try:
            plan, new_mesh = _new_mesh(sim, True)
        except MeshError as exc2:
            raise SolverFailure(f"the remesh at t = {sim.state.t:.6g} failed: {exc2} "
                                f"(and first: {exc})") from None
        reason += "; every surface redistributed after a failed remesh"
    new_problem = build_problem(sim.case, new_mesh)
    proj = Projector(sim.problem, sim.state.X, new_problem, plan)
    new_stepper = sim.make_stepper(new_problem)
    state = project_levels(sim.state, proj)
    new_problem.impose(state.U, state.t)
    sim.newton.invalidate()
    # The scheme keeps its previous level; the error estimate and the predictor restart
    # from levels computed on the new mesh, since the projected levels carry the old
    # mesh's discretization error, which an extrapolation across the remesh would read
    # as a large local error.
    sim.adopt(new_problem, new_stepper, state, history=deque([], maxlen=3))
    sim.wraps = sim.wraps + plan.shifts
    sim.remeshes += 1
    reason = reason + (f"; {plan.reason}" if plan.reason else "")
    sim.remesh_log.append((sim.state.t, reason))
    sim.last_remesh_reason = reason
    log.info("remesh %d at t = %.6g (step %d): %s; %d -> %d triangles", sim.remeshes,
             state.t, state.step, reason, old_triangles, new_mesh.n_triangles)


def _new_mesh(sim, resample_all: bool):
    """The plan and the new mesh around the current surfaces of ``sim``."""
    m = sim.case.mesh
    mesh = sim.stepper.mesh_at(sim.state)
    plan = plan_remesh(mesh, base_spacing=sim.base_spacing, gap_elements=m.gap_elements,
                       cut_clearance=CUT_KEEP * sim.diameters.min(),
                       max_turn=sim.case.surface_turn_limit(),
                       resample_all=resample_all, winding_clearance=winding_clearance(sim))
    return plan, remesh(sim.problem.mesh, sim.state.X, far_size=m.far_size,
                        grading=m.grading, wall_size=m.wall_size, plan=plan,
                        gap_elements=m.gap_elements)


def project_levels(st: State, proj: Projector) -> State:
    """The state and its previous level on the new mesh (:class:`Projector`: the new
    vertices follow the old mesh's motion between the levels).  Measured on two particles
    passing each other, extending the surface history into the new mesh by its own
    mesh-motion equation instead made no difference to the step sizes after a remesh."""
    prev = (None, None) if st.U_prev is None else (proj.unknowns(st.U_prev),
                                                  proj.vertices(st.X_prev))
    return State(t=st.t, step=st.step, U=proj.unknowns(st.U), X=proj.new.vertices.copy(),
                 U_prev=prev[0], X_prev=prev[1], dt_prev=st.dt_prev)


def remesh_if_needed(sim) -> None:
    """The remeshing callback (after every accepted step): end a refined start-up at
    ``mesh.startup_time``, else remesh when :func:`remesh_reason` says so."""
    if sim.startup_pending and sim.state.t >= sim.case.mesh.startup_time - 1e-12:
        n_fine = sim.surface_nodes
        sim.startup_pending = False
        remesh_now(sim, f"start-up refinement ends ({n_fine} -> "
                        f"{sim.case.mesh.surface_nodes} surface nodes)", resample_all=True)
        return
    why = remesh_reason(sim)
    if why:
        remesh_now(sim, why)
