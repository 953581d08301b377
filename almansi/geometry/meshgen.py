"""Conforming meshes of the periodic channel with `triangle`.

The channel ``[x0, x0 + L] x [0, H]`` (or, with a winding periodic cut x = c(y), the
cell ``c(y) <= x <= c(y) + L``: :mod:`almansi.geometry.cut`) is one region (the fluid,
attribute 0); each
particle surface is a closed polygon of the requested number of nodes and encloses its
own region (attribute k + 1).  The outer boundary nodes are placed here and triangle is
told to add none on any segment (switch ``YY``: ``Y`` alone protects only the outer
boundary, and would let triangle split a particle surface, an interior segment), so the
nodes on ``x = c(y)`` and ``x = c(y) + L`` pair up for periodicity and every surface
keeps exactly its nodes.  A winding cut's side nodes are its vertices and, between
them, nodes graded along each of its pieces; the right side is the left one shifted by
L.  Element size is graded from the surface spacing of each particle,

    h(x) = min(h_far, min_k (h_k(x) + g * dist(x, surface_k))),   h_k(x) the spacing of
    surface k at its node nearest to x,

and bounded in narrow gaps by ``h_gap`` (:mod:`almansi.geometry.gaps`), which puts
``gap_elements`` elements across every gap between particles (and their periodic
images) or between a particle and a wall.  The bound is met by refining with
per-triangle area bounds ``sqrt(3)/4 h^2`` until they hold.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import triangle as tr

from almansi.errors import MeshError  # noqa: F401 (almansi.geometry.meshgen.MeshError)
from almansi.geometry import cut as cutlib
from almansi.geometry.gaps import (SurfaceDistance, gap_size, polygon_overlap,
                                  surface_targets, thinnest_gaps)
from almansi.geometry.mesh import Mesh, build_mesh, signed_areas
from almansi.geometry.resample import resample_polygon, spacing_needs_resample


#: Smallest angle (degrees) asked of triangle's quality refinement: its termination is
#: proven up to 20.7 and it succeeds in practice up to about 33; 28 keeps a margin.
MIN_ANGLE = 28.0
#: Refinement passes that try to bring every triangle within its size bound.
MAX_SIZE_PASSES = 8
#: Side edges of a winding periodic cut are at most this times their distance to the
#: nearest particle surface (:func:`_side_nodes`).
SIDE_GAP = 1.0
#: The first periodic cut is moved off x = 0 when a particle comes closer to it than
#: this many (smallest) diameters.
CUT_CLEARANCE_AT_START = 0.05


def ellipse_axes(diameter: float, D: float) -> tuple[float, float]:
    """Semi-axes (a, b) of the ellipse with the area of the circle of ``diameter`` and
    deformation ``D`` = (a - b)/(a + b): the circle stretched by sqrt((1 + D)/(1 - D))."""
    k = (1.0 + D) / (1.0 - D)
    r = 0.5 * diameter
    return r * np.sqrt(k), r / np.sqrt(k)


@dataclass(frozen=True)
class ParticleShape:
    """A particle surface for the mesher: a closed counter-clockwise polygon."""
    points: np.ndarray      # (n_s, 2)

    @staticmethod
    def circle(center, diameter: float, n: int) -> "ParticleShape":
        th = 2 * np.pi * np.arange(n) / n
        r = 0.5 * diameter
        return ParticleShape(np.stack([center[0] + r * np.cos(th),
                                       center[1] + r * np.sin(th)], axis=1))

    @staticmethod
    def ellipse(center, diameter: float, D: float, phi: float, n: int) -> "ParticleShape":
        """``n`` points (equal steps of the parameter) on the ellipse of the circle's area
        with deformation ``D`` = (a - b)/(a + b) and its major axis at ``phi`` (radians)
        from the x axis: the circle stretched by sqrt(k) = sqrt((1 + D)/(1 - D))."""
        a, b = ellipse_axes(diameter, D)
        th = 2 * np.pi * np.arange(n) / n
        x, y = a * np.cos(th), b * np.sin(th)
        c, s = np.cos(phi), np.sin(phi)
        return ParticleShape(np.stack([center[0] + c * x - s * y,
                                       center[1] + s * x + c * y], axis=1))

    @property
    def spacing(self) -> float:
        """Typical node spacing: the median edge length."""
        d = np.diff(np.vstack([self.points, self.points[:1]]), axis=0)
        return float(np.median(np.linalg.norm(d, axis=1)))


def _size_function(shapes, h_far, grading, L, H, gap_elements):
    """Return h(points (m, 2)) -> (m,): graded from the local spacing of the nearest
    surface node (the mean of its two edges, so a surface refined into a gap is met by
    small elements there and by large ones elsewhere) and bounded by the gap size."""
    polys = [s.points for s in shapes]
    dist = SurfaceDistance(polys, L)
    local = []
    for P in polys:
        seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
        local.append(0.5 * (seg + np.roll(seg, 1)))              # (n_k,) at the vertices
    h_gap = gap_size(polys, L, H, gap_elements)

    least = [float(s.min()) for s in local]

    def h(p):
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        out = np.full(p.shape[0], h_far)
        if not polys:
            return out
        # a surface image whose bounding box is so far from a point that even its finest
        # spacing, graded over that distance, is no smaller than the size found so far
        # cannot lower it: it is not measured (the sizes are the same to the bit)
        for j in range(dist.n_images):
            k, s = dist.image(j)
            sel = np.flatnonzero(least[k] + grading * dist.box_distance(p, j) < out)
            if sel.size:
                d, i = dist.nearest(p[sel], k, s)
                out[sel] = np.minimum(out[sel], local[k][i] + grading * d)
        return np.minimum(out, np.maximum(h_gap(p, bound=out), 1e-6 * h_far))
    return h


def _graded_nodes(a: float, b: float, hfun, n_sample: int = 4001) -> np.ndarray:
    """Nodes on [a, b] with local spacing ~ hfun(s), both ends included."""
    s = np.linspace(a, b, n_sample)
    dens = 1.0 / hfun(s)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(s))])
    n = max(1, int(round(cum[-1])))
    return np.interp(np.linspace(0, cum[-1], n + 1), cum, s)


def _side_nodes(cut, L: float, H: float, hfun, hw: float, far_size: float,
                polygons=()) -> np.ndarray:
    """Nodes ``(n, 2)`` of the left side along the polyline ``cut``, bottom to top: its
    vertices and nodes graded along its arc length by the size at the side and at its
    image, and at most :data:`SIDE_GAP` times the distance to the nearest particle
    surface (a side edge longer than that would leave a surface node inside its
    diametral circle, where the mesher, which may not split it, makes thin triangles);
    each piece is graded on its own, so that its ends are nodes and no edge along it
    is much longer than the size there."""
    near = cutlib.SignedDistance(polygons, L) if len(polygons) else None
    seg = np.linalg.norm(np.diff(cut, axis=0), axis=1)
    sv = np.concatenate([[0.0], np.cumsum(seg)])                  # arc length of vertices

    def at(s):
        return np.stack([np.interp(s, sv, cut[:, 0]), np.interp(s, sv, cut[:, 1])], 1)

    def h(s):
        p = at(s)
        y = p[:, 1]
        out = np.minimum(np.minimum(hfun(p), hfun(p + np.array([L, 0.0]))),
                         np.where(np.minimum(y, H - y) < hw, hw, far_size))
        if near is not None:
            out = np.minimum(out, np.maximum(SIDE_GAP * near(p), 1e-3 * far_size))
        return out
    out = [cut[:1]]
    for k in range(cut.shape[0] - 1):                 # each piece graded on its own
        s = _graded_nodes(float(sv[k]), float(sv[k + 1]), h)
        piece = at(s[1:-1])
        out += [piece, cut[k + 1:k + 2]]
    return np.vstack(out)


def channel_mesh(L: float, H: float, shapes=(), *, far_size: float, grading: float,
                 wall_size: float | None, gap_elements: float, x0: float = 0.0,
                 min_angle: float = MIN_ANGLE, max_passes: int = MAX_SIZE_PASSES,
                 cut=None) -> Mesh:
    """Mesh the periodic channel with the given particle shapes.

    Parameters
    ----------
    L, H : channel period and height.
    shapes : sequence of :class:`ParticleShape` (surfaces must lie strictly inside
        the channel and not cross the periodic cut).
    far_size : element size far from every particle.
    grading : growth of the element size with distance from a surface.
    wall_size : element size along the walls (None: ``far_size``).
    gap_elements : elements across the thinnest gap (0: no gap refinement).
    x0 : position of the periodic cut (the channel is ``[x0, x0 + L] x [0, H]``).
    min_angle, max_passes : triangle's quality bound and the size-refinement passes.
    cut : a winding periodic cut, the polyline ``(m, 2)`` from y = 0 to y = H
        (:mod:`almansi.geometry.cut`; ``x0`` is then its x at y = 0), or None.

    The sizes are the case's ``mesh`` settings and have no default here.
    """
    shapes = list(shapes)
    if cut is not None:
        cut = np.array(cut, dtype=np.float64).reshape(-1, 2)
        if cut[0, 1] != 0.0 or cut[-1, 1] != H or np.any(np.diff(cut[:, 1]) <= 0):
            raise MeshError("the periodic cut must run from y = 0 to y = H, upwards")
        x0 = float(cut[0, 0])
    for k, s in enumerate(shapes):
        p = s.points
        if p[:, 1].min() <= 0 or p[:, 1].max() >= H:
            raise MeshError(f"particle {k} crosses a wall")
        if cut is None and (p[:, 0].min() <= x0 or p[:, 0].max() >= x0 + L):
            raise MeshError(f"particle {k} crosses the periodic cut x = {x0:g}")
        if cut is not None and not cutlib.inside_cell(p, L, cut=cut):
            raise MeshError(f"particle {k} crosses the winding periodic cut")
    hfun = _size_function(shapes, far_size, grading, L, H, gap_elements)
    hw = far_size if wall_size is None else wall_size

    def along(points):
        return hfun(points)

    # walls: bottom (y = 0) and top (y = H); sides share one y distribution
    hx_b = lambda x: np.minimum(hw, along(np.stack([x, np.zeros_like(x)], 1)))
    hx_t = lambda x: np.minimum(hw, along(np.stack([x, np.full_like(x, H)], 1)))
    hy = lambda y: np.minimum(np.minimum(along(np.stack([np.full_like(y, x0), y], 1)),
                                         along(np.stack([np.full_like(y, x0 + L), y], 1))),
                              np.where(np.minimum(y, H - y) < hw, hw, far_size))
    if cut is None:
        xb = _graded_nodes(x0, x0 + L, hx_b)
        xt = _graded_nodes(x0, x0 + L, hx_t)
        ys = _graded_nodes(0.0, H, hy)
        outer = np.vstack([
            np.stack([xb, np.zeros_like(xb)], 1)[:-1],               # bottom, left to right
            np.stack([np.full_like(ys, x0 + L), ys], 1)[:-1],        # right, upwards
            np.stack([xt[::-1], np.full_like(xt, H)], 1)[:-1],       # top, right to left
            np.stack([np.full_like(ys, x0), ys[::-1]], 1)[:-1],      # left, downwards
        ])
    else:
        xh = float(cut[-1, 0])
        xb = _graded_nodes(x0, x0 + L, hx_b)
        xt = _graded_nodes(xh, xh + L, hx_t)
        side = _side_nodes(cut, L, H, hfun, hw, far_size,              # bottom to top
                           [sh.points for sh in shapes])
        outer = np.vstack([
            np.stack([xb, np.zeros_like(xb)], 1)[:-1],               # bottom, left to right
            (side + np.array([L, 0.0]))[:-1],                        # right, upwards
            np.stack([xt[::-1], np.full_like(xt, H)], 1)[:-1],       # top, right to left
            side[::-1][:-1],                                         # left, downwards
        ])
    n_o = outer.shape[0]
    verts = [outer]
    segs = [np.stack([np.arange(n_o), (np.arange(n_o) + 1) % n_o], 1)]
    regions = [[x0 + 0.5 * (xb[1] - xb[0]), 1e-3 * min(hw, H), 0, 0]]
    offset = n_o
    for k, s in enumerate(shapes):
        n = s.points.shape[0]
        verts.append(s.points)
        segs.append(offset + np.stack([np.arange(n), (np.arange(n) + 1) % n], 1))
        regions.append([*s.points.mean(0), k + 1, 0])
        offset += n
    pslg = dict(vertices=np.vstack(verts), segments=np.vstack(segs), regions=np.array(regions))
    opts = f"pq{min_angle:g}YYAa{np.sqrt(3) / 4 * far_size ** 2:.6g}"
    t = tr.triangulate(pslg, opts)
    for _ in range(max_passes):
        v, tri = t["vertices"], t["triangles"]
        centroid = v[tri].mean(1)
        target = np.sqrt(3) / 4 * hfun(centroid) ** 2
        e1, e2 = v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        if np.all(area <= 1.5 * target):
            break
        t = tr.triangulate(dict(t, triangle_max_area=target), f"rpq{min_angle:g}YYAa")
    v = t["vertices"]
    tri = t["triangles"]
    region = np.rint(t["triangle_attributes"][:, 0]).astype(np.int64)
    # the input vertices come first and keep their indices in triangle's output
    surfaces, offset = [], n_o
    for s in shapes:
        n = s.points.shape[0]
        surfaces.append(np.arange(offset, offset + n))
        offset += n
    if not np.allclose(v[:offset], pslg["vertices"]):
        raise MeshError("triangle moved an input vertex")
    return build_mesh(v, tri, region, surfaces, L, H, x0, cut=cut)


def case_shapes(case, deformations=None) -> list[ParticleShape]:
    """The particle shapes of a case's first mesh.

    Circles (``deformations`` None): ``mesh.surface_nodes`` equally spaced nodes, or,
    where particles start close to each other or to a wall, nodes refined into the gap
    (spacing gap / ``mesh.gap_elements``) on the exact circle.  Ellipses of the circles'
    areas (``deformations``: (D, phi) of each particle, ``start.shape = "tank_treading"``):
    as many nodes, equidistributed in arc length, refined where the surface bends by more
    than ``case.surface_turn_limit()`` per node and into gaps.

    Whether the ellipses fit is :func:`ellipse_clash`'s to say, before.
    """
    m = case.mesh
    if deformations is not None:
        return _ellipse_shapes(case, deformations)
    shapes = [ParticleShape.circle(p.center, p.diameter, m.surface_nodes)
              for p in case.particles]
    if m.gap_elements <= 0 or not shapes:
        return shapes
    base = [np.pi * p.diameter / m.surface_nodes for p in case.particles]
    polys = [s.points for s in shapes]
    targets = surface_targets(polys, case.channel.L, case.channel.H, m.gap_elements, base)
    out = []
    for p, s, h, h0 in zip(case.particles, shapes, targets, base):
        if not spacing_needs_resample(s.points, h)[0]:
            out.append(s)
            continue
        # the target on a fine circle, then nodes equidistributed along it
        fine = ParticleShape.circle(p.center, p.diameter, 64 * m.surface_nodes).points
        hf = surface_targets([fine] + [q for q in polys if q is not s.points],
                             case.channel.L, case.channel.H, m.gap_elements, [h0] * len(polys))[0]
        out.append(ParticleShape(resample_polygon(fine, hf, n_min=m.surface_nodes)))
    return out


def _fine_ellipses(case, deformations) -> list[np.ndarray]:
    """The ellipses as polygons of 8x the surface nodes (the resampling interpolates
    between them by a spline and the nodes are then put on the exact curve)."""
    n = 8 * case.mesh.surface_nodes
    return [ParticleShape.ellipse(p.center, p.diameter, D, phi, n).points
            for p, (D, phi) in zip(case.particles, deformations)]


def ellipse_clash(case, deformations) -> str:
    """Why the particles of ``case`` cannot start as the ellipses of ``deformations``
    ((D, phi) of each): one comes within ``mesh.min_gap`` diameters of a wall, of another
    particle or of its own periodic image, or two overlap; empty when they fit."""
    m, c = case.mesh, case.channel
    fine = _fine_ellipses(case, deformations)
    d = [p.diameter for p in case.particles]
    for i, P in enumerate(fine):
        if np.ptp(P[:, 0]) + m.min_gap * d[i] > c.L:
            return (f"the tank-treading ellipse of particles[{i}] reaches its periodic image "
                    f"(channel.L = {c.L:g})")
    for g in thinnest_gaps(fine, c.L, c.H):
        if g.kind == "wall" and g.width < m.min_gap * d[g.a]:
            return (f"the tank-treading ellipse of particles[{g.a}] comes within "
                    f"{g.width / d[g.a]:.3g} diameters of a wall, below mesh.min_gap = "
                    f"{m.min_gap:g}")
        if g.kind == "particle" and (g.width < m.min_gap * min(d[g.a], d[g.b])
                                     or polygon_overlap(fine[g.a], fine[g.b], c.L)
                                     or polygon_overlap(fine[g.b], fine[g.a], c.L)):
            return (f"the tank-treading ellipses of particles[{g.a}] and particles[{g.b}] "
                    f"overlap or come within mesh.min_gap = {m.min_gap:g} diameters")
    return ""


def _ellipse_shapes(case, deformations) -> list[ParticleShape]:
    """:func:`case_shapes` for particles that start as ellipses."""
    m, c = case.mesh, case.channel
    fine = _fine_ellipses(case, deformations)
    base = [float(np.sum(np.linalg.norm(np.roll(P, -1, 0) - P, axis=1))) / m.surface_nodes
            for P in fine]
    targets = surface_targets(fine, c.L, c.H, m.gap_elements, base, case.surface_turn_limit())
    return [ParticleShape(_onto_ellipse(resample_polygon(P, h, n_min=m.surface_nodes),
                                        p.center, p.diameter, D, phi))
            for P, h, p, (D, phi) in zip(fine, targets, case.particles, deformations)]


def _onto_ellipse(P: np.ndarray, center, diameter: float, D: float, phi: float) -> np.ndarray:
    """``P (n, 2)`` moved radially onto the ellipse of :meth:`ParticleShape.ellipse`.

    The resampling keeps the area of the fine polygon, the ellipse's, which puts the
    vertices of the coarse one outside the curve (at 64 nodes its D is then 8e-4 below the
    ellipse's).  On the curve they are the image under F of points on the circle, as the
    vertices of a circle start are, so the polygon and the stress inside describe the same
    deformation of the same undeformed polygon."""
    a, b = ellipse_axes(diameter, D)
    c, s = np.cos(phi), np.sin(phi)
    d = P - np.asarray(center, float)
    x, y = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]        # ellipse frame
    f = 1.0 / np.sqrt((x / a) ** 2 + (y / b) ** 2)
    x, y = f * x, f * y
    return np.asarray(center, float) + np.stack([c * x - s * y, s * x + c * y], axis=1)


def initial_cut(case, shapes=None):
    """The periodic cut of a case's first mesh, ``(x0, cut)``: x = 0 unless a particle
    lies across it, else the middle of the widest x-interval free of particles, else (the
    particles cover every x) a winding cut (:func:`almansi.geometry.cut.place_cut`; cut
    None for a straight one).

    Raises
    ------
    CaseError : the particles leave no room for any periodic cut.
    """
    from almansi.errors import CaseError
    shapes = case_shapes(case) if shapes is None else shapes
    if not shapes:
        return 0.0, None
    clearance = CUT_CLEARANCE_AT_START * min(p.diameter for p in case.particles)
    base = min(np.pi * p.diameter / case.mesh.surface_nodes for p in case.particles)
    try:
        return cutlib.place_cut([s.points for s in shapes], case.channel.L, case.channel.H,
                                x0=0.0, keep_if=clearance,
                                clearance=cutlib.CLEARANCE_SPACINGS * base)
    except MeshError as exc:
        raise CaseError(f"{case.source}: {exc}") from None


def case_mesh(case, deformations=None) -> Mesh:
    """The initial mesh of a case, its particles wrapped into the channel of the cut
    chosen by :func:`initial_cut`; ``deformations`` as :func:`case_shapes`."""
    c, m = case.channel, case.mesh
    shapes = case_shapes(case, deformations)
    x0, cut = initial_cut(case, shapes)
    pts, _ = cutlib.wrap_polygons([s.points for s in shapes], c.L, x0, cut)
    return channel_mesh(c.L, c.H, [ParticleShape(P) for P in pts], far_size=m.far_size,
                        grading=m.grading, wall_size=m.wall_size, x0=x0, cut=cut,
                        gap_elements=m.gap_elements).with_curved(m.curved_surfaces)


def perturb_interior(mesh: Mesh, fraction: float, seed: int = 0) -> Mesh:
    """The same mesh with its interior vertices moved at random, for checking that a
    result does not depend on the particular triangulation.

    Every vertex that is not on a particle surface, a wall or a periodic side moves to a
    point drawn uniformly from the disk of radius ``fraction`` times its local element
    size (the length of its shortest edge) about it (``numpy.random.default_rng(seed)``);
    the others stay, so the geometry, the periodic pairing and the particle areas are
    unchanged.

    Raises
    ------
    MeshError : a triangle would invert (``fraction`` too large).
    """
    v, e = mesh.vertices, mesh.edges
    n = v.shape[0]
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    size = np.full(n, np.inf)
    np.minimum.at(size, e[:, 0], length)
    np.minimum.at(size, e[:, 1], length)
    size[~np.isfinite(size)] = 0.0                 # a vertex on no edge (none in a mesh)
    tol = 1e-9 * max(mesh.L, mesh.H)
    fixed = ((np.abs(v[:, 1]) < tol) | (np.abs(v[:, 1] - mesh.H) < tol) | mesh.on_sides(v))
    if mesh.surfaces:
        fixed[np.concatenate(mesh.surfaces)] = True
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2 * np.pi, n)
    radius = fraction * size * np.sqrt(rng.uniform(0.0, 1.0, n))
    shift = radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    shift[fixed] = 0.0
    moved = mesh.with_vertices(v + shift)
    if np.any(signed_areas(moved) <= 0):
        raise MeshError(f"moving the interior vertices by {fraction:g} of the element size "
                        "inverts a triangle")
    return moved
