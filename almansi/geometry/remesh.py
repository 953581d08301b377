"""Regenerating the mesh when ALE motion has spoiled it.

A remesh has three parts; the first two are here, on the geometry alone.

1. *The plan* (:func:`plan_remesh`): where the periodic cut goes and what the particle
   surfaces are.  The cut x = x0 stays unless a surface node has come within
   ``cut_clearance`` of it; then it moves to the middle of the widest x-interval free of
   particles (:func:`~almansi.geometry.gaps.choose_cut`), or, where the particles leave
   no clear straight cut, it becomes a winding cut x = c(y)
   (:func:`~almansi.geometry.cut.place_cut`; a winding cut stays while it keeps half its
   clearance), and each surface is shifted by a whole period into the new cell
   ``c(y) <= x <= c(y) + L``.  A surface keeps its nodes exactly
   unless their spacing has drifted from its target (the base spacing, refined in
   narrow gaps, :func:`~almansi.geometry.gaps.surface_targets`); then it is redistributed along a
   spline at the target spacing with its area kept (:mod:`almansi.geometry.resample`).
2. *The mesh* (:func:`remesh`): :func:`~almansi.geometry.meshgen.channel_mesh` from the planned
   surfaces, which the mesher keeps exactly, graded and refined in the gaps.
3. *The projection* of the state onto the new mesh, which needs the problems' unknowns:
   :mod:`almansi.physics.projection`.

:func:`needs_remesh` says when the element quality calls for a remesh.
"""
from __future__ import annotations

import numpy as np

from dataclasses import dataclass

from almansi.geometry import cut as cutlib
from almansi.geometry.gaps import surface_targets
from almansi.geometry.mesh import Mesh, build_mesh, signed_areas
from almansi.geometry.meshgen import ParticleShape, channel_mesh
from almansi.geometry.quality import min_angles, radius_ratios
from almansi.geometry.resample import resample_polygon, spacing_needs_resample


def needs_remesh(mesh: Mesh, *, min_angle: float, min_radius_ratio: float,
                 max_area_change: float, areas0: np.ndarray | None = None) -> tuple[bool, str]:
    """Whether the mesh is too distorted to continue on.

    Parameters
    ----------
    mesh : the (moved) mesh.
    min_angle : smallest acceptable interior angle, degrees.
    min_radius_ratio : smallest acceptable ``2 r_in / r_circ``.
    max_area_change : largest acceptable growth or shrinkage factor of a triangle's area
        against ``areas0`` (0: not checked).
    areas0 : ``(n_t,)`` triangle areas when the mesh was made (None: the area change
        is not checked).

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
    if areas0 is not None and max_area_change > 0:
        ratio = signed_areas(mesh) / areas0
        worst = float(max(ratio.max(), 1.0 / ratio.min()))
        if worst > max_area_change:
            return True, f"a triangle's area changed {worst:.3g}-fold > {max_area_change:g}"
    return False, ""


@dataclass(frozen=True)
class RemeshPlan:
    """What a remesh builds: the cut, the surfaces, and how they relate to the old ones."""
    x0: float
    polygons: tuple                 # per particle: (n_k, 2) surface in the new channel
    shifts: np.ndarray              # (n_particles,) int: new = old - shifts[k] * L
    kept: tuple                     # per particle: whether its old nodes are kept
    reason: str = ""
    cut: np.ndarray | None = None   # (m, 2) winding cut (None: straight at x0)


def plan_remesh(mesh: Mesh, *, base_spacing, gap_elements: float, cut_clearance: float,
                max_turn: float, resample: bool = True,
                resample_all: bool = False, winding_clearance: float | None = None) -> RemeshPlan:
    """Plan a remesh of ``mesh`` (at its current vertex positions).

    Parameters
    ----------
    mesh : the moved mesh.
    base_spacing : per particle, the surface node spacing away from gaps.
    gap_elements : elements across the thinnest gap (0: no gap refinement).
    cut_clearance : move the periodic cut when a surface node is closer than this.
    resample : whether surfaces whose spacing has drifted are redistributed.
    max_turn : largest turn of a surface polygon at a node (degrees) before its spacing
        is refined there (0: none; :func:`~almansi.geometry.gaps.surface_targets`).
    resample_all : redistribute every surface at its target spacing, drifted or not
        (at the end of a refined start-up).
    winding_clearance : the clearance a winding cut keeps from the surfaces (default
        :data:`~almansi.geometry.cut.CLEARANCE_SPACINGS` times the smallest base
        spacing).

    Raises
    ------
    MeshError : no periodic cut can be placed (:func:`~almansi.geometry.cut.place_cut`).
    """
    polys = [mesh.vertices[s].copy() for s in mesh.surfaces]
    if winding_clearance is None:
        winding_clearance = (cutlib.CLEARANCE_SPACINGS * float(np.min(base_spacing))
                             if len(polys) else 0.0)
    x0, cut = cutlib.place_cut(polys, mesh.L, mesh.H, x0=mesh.x0, cut=mesh.cut,
                               keep_if=cut_clearance, clearance=winding_clearance)
    polys, shifts = cutlib.wrap_polygons(polys, mesh.L, x0, cut)
    if cut is not None and cut is not mesh.cut:
        why = [f"winding periodic cut placed ({cut.shape[0] - 1} pieces, from x = {x0:.4g})"]
    else:
        why = [] if (x0 == mesh.x0 and cut is mesh.cut) else [f"periodic cut moved to x = {x0:.4g}"]
    kept = [True] * len(polys)
    if (resample or resample_all) and polys:
        targets = surface_targets(polys, mesh.L, mesh.H, gap_elements, base_spacing, max_turn)
        for k, (P, h) in enumerate(zip(polys, targets)):
            bad, reason = spacing_needs_resample(P, h)
            if resample_all:
                bad, reason = True, reason or "asked for"
            if bad:
                polys[k] = resample_polygon(P, h, n_min=16)
                kept[k] = False
                why.append(f"surface {k} redistributed ({reason}; {P.shape[0]} -> "
                           f"{polys[k].shape[0]} nodes)")
    return RemeshPlan(x0=float(x0), polygons=tuple(polys), shifts=shifts, kept=tuple(kept),
                      reason="; ".join(why), cut=cut)


def remesh(mesh: Mesh, X: np.ndarray, *, far_size: float, grading: float,
           wall_size: float | None, gap_elements: float,
           plan: RemeshPlan | None = None) -> Mesh:
    """A fresh mesh of the channel around the current particle surfaces.

    Parameters
    ----------
    mesh : the current mesh (for its topology, channel and curved-surface setting).
    X : ``(n_v, 2)`` current vertex positions of ``mesh``.
    far_size, grading, wall_size, gap_elements : element sizes, as in
        :func:`~almansi.geometry.meshgen.channel_mesh`.
    plan : the :class:`RemeshPlan` (default: same cut, every surface kept).

    Returns
    -------
    Mesh whose surface k is ``plan.polygons[k]``, node for node.
    """
    X = np.asarray(X, dtype=np.float64)                       # (n_v, 2)
    if plan is None:
        plan = RemeshPlan(x0=mesh.x0, polygons=tuple(X[s].copy() for s in mesh.surfaces),
                          shifts=np.zeros(mesh.n_particles, dtype=np.int64),
                          kept=(True,) * mesh.n_particles, cut=mesh.cut)
    shapes = [ParticleShape(np.asarray(P, dtype=np.float64)) for P in plan.polygons]
    new = channel_mesh(mesh.L, mesh.H, shapes, far_size=far_size, grading=grading,
                       wall_size=wall_size, x0=plan.x0, gap_elements=gap_elements,
                       cut=plan.cut)
    # the mesher keeps input nodes; make the copies bit-identical regardless
    v = new.vertices
    if any(not np.array_equal(v[sn], s.points) for sn, s in zip(new.surfaces, shapes)):
        v = v.copy()
        for sn, s in zip(new.surfaces, shapes):
            v[sn] = s.points
        new = build_mesh(v, new.triangles, new.region, new.surfaces, new.L, new.H, new.x0,
                         cut=new.cut)
    return new.with_curved(mesh.curved)
