"""ALE mesh motion.

The mesh velocity v_m solves, on the vertices (P1),

    div(k grad v_m) = 0,   k = 1 / (element area),

with v_m = 0 on the walls and on the periodic sides, and on every particle surface

    v_m = V + ((v - V) . n) n,     V = (1/|Omega_k|) int_{Omega_k} v dA,

so the mesh follows the surface normally and translates with the particle but does not
rotate with the tank-treading material.

The material slides along the surface past the nodes (tank-treading), so the discrete
normal n decides how a shape feature of the polygon travels: a node moves by
(v . n) n, and v . n holds the term (v . t)(slope of the surface) that carries a bump
along with the material.  With the normal perpendicular to the chord between the two
neighbours (``centered``) the slope is a central difference, blind to the odd-even
(zigzag) mode of the node positions: that mode neither travels nor decays, and at the
tips of an elongated particle, where the surface material is strongly compressed
(tangential stretch ~0.6 at Ca = 0.5), it grows into a local blow-up of the stress.
``upwind`` takes the tangent of the cubic through the node, its two neighbours and the
next node upstream (relative to the material): on a smooth surface it is as accurate
(third order, against second for the chord), and it carries the zigzag along with the
material and damps it, as the material surface itself would.  Either way the polygon's
area rate is matched to the material flux through its edges by a uniform correction
along the chord normals.

A tangential velocity with zero mean relaxes the surface nodes towards the spacing that
equidistributes ``int ds / h(s)`` (``relax_time``; 0 turns it off), h the target
spacing: the base spacing, refined in narrow gaps to (gap / gap_elements)
(:func:`~almansi.geometry.gaps.surface_targets`), and, with ``mesh.surface_max_turn``, where
the surface bends so sharply that the polygon turns by more than that angle at a node.
Away from gaps and sharp bends this is equal arc-length spacing, so the tips of an
elongated particle keep their resolution; near a closing gap the nodes gather into it.
Two terms for sharp tips are there but off by default (measured in
docs/notes/2026-12-17-large-ca-step.md).  They act only where the curvature target
falls below :data:`REFINED_BELOW` times the base spacing somewhere on the surface (a
narrow gap alone does not count).  (1) With :data:`RELAX_SPEEDUP` > 1 the relaxation
time is shortened in proportion to the target h, down to 1/RELAX_SPEEDUP of
``relax_time``: the lag of a node behind its target, counted in nodes, is the
relaxation time times the rate at which the shape moves through the nodes, largest at
a sharpening tip where the nodes are finest.  At Ca = 1.5 (48 nodes) 4 cut the
remeshes of the start-up from 42 to 16 and the steps to t = 5 from 509 to 324, but at
Ca = 1.0 (64 nodes) it took 172 steps over t = 2-4 instead of 84.  (2) With
:data:`FOLLOW_STRETCH`, the tangential velocity that makes every edge grow at the same
relative rate (:func:`uniform_stretch_velocity`): normal motion alone stretches the
edges at the rate kappa v_n, large at an advancing tip.  At Ca = 1.5 it cut the
remeshes to 4 by t = 4.5, but after the fifth (t = 4.76) the step collapsed to 3e-4.
Edges stay straight: a midpoint moves with the mean of its two vertices (on curved
surfaces, ``mesh.curved_surfaces``, a surface midpoint follows the cubic through its
neighbouring vertices, almansi/curved.py). Positions
follow the time scheme of the flow,

    a0 x^{n+1} + a1 x^n + a2 x^{n-1} = v_m^{n+1},

so the discrete mesh velocity is exactly the one used in the ALE convective terms.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from almansi.geometry.curved import loop_area_rate, loop_flux
from almansi.geometry.gaps import curvature_targets, surface_targets
from almansi.geometry.mesh import Mesh, signed_areas
from almansi.config.registry import SURFACE_NORMALS

#: where the curvature target h is refined below the base spacing, the surface nodes
#: relax over ``relax_time * max(h / base, 1 / RELAX_SPEEDUP)`` (1, the default:
#: ``relax_time`` everywhere; 4 helps the start-up of Ca = 1.5 but slows that of
#: Ca = 1.0, module docstring)
RELAX_SPEEDUP = 1.0
#: where the target is refined, add the tangential velocity that keeps the node
#: distribution as the shape moves (:func:`uniform_stretch_velocity`; off: the step
#: collapsed with it at Ca = 1.5, module docstring)
FOLLOW_STRETCH = False
#: ... both only on a surface whose curvature target somewhere is below this fraction
#: of the base spacing (a sharp tip; the quick-start ellipse is not)
REFINED_BELOW = 0.5


def vertex_normals(points: np.ndarray) -> np.ndarray:
    """Outward unit normals ``(n, 2)`` at the vertices of a counter-clockwise polygon
    ``points (n, 2)``: perpendicular to the chord between the two neighbours."""
    chord = np.roll(points, -1, axis=0) - np.roll(points, 1, axis=0)
    n = np.stack([chord[:, 1], -chord[:, 0]], axis=1)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def upwind_normals(points: np.ndarray, ct: np.ndarray) -> np.ndarray:
    """Outward unit normals ``(n, 2)`` at the vertices of a counter-clockwise polygon from
    the tangent of the cubic through four consecutive vertices, one more on the upstream
    side: vertices i-2..i+1 where the tangential velocity ``ct (n,)`` of the material
    relative to the vertex runs towards increasing index (ct >= 0), i-1..i+2 otherwise.
    The parameter is the cumulative chord length."""
    n = points.shape[0]
    seg = np.linalg.norm(np.roll(points, -1, 0) - points, axis=1)        # (n,) i -> i+1
    i = np.arange(n)
    shift = np.where(ct >= 0, -2, -1)                                      # first stencil index
    idx = (i[:, None] + shift[:, None] + np.arange(4)[None, :]) % n        # (n, 4)
    # arc-length coordinates of the stencil relative to vertex i
    steps = seg[(i[:, None] + shift[:, None] + np.arange(3)[None, :]) % n]   # (n, 3)
    sj = np.concatenate([np.zeros((n, 1)), np.cumsum(steps, 1)], 1)        # (n, 4)
    si = np.take_along_axis(sj, (-shift)[:, None], 1)                      # (n, 1)
    sj = sj - si
    # derivative at 0 of the Lagrange basis on the nodes sj (one node is 0)
    d = np.zeros((n, 4))
    for a in range(4):
        others = [b for b in range(4) if b != a]
        den = np.prod([sj[:, a] - sj[:, b] for b in others], axis=0)
        num = np.zeros(n)
        for b in others:
            num += np.prod([-sj[:, c] for c in others if c != b], axis=0)
        d[:, a] = num / den
    T = np.einsum("na,nad->nd", d, points[idx])
    nrm = np.stack([T[:, 1], -T[:, 0]], axis=1)
    return nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def uniform_stretch_velocity(P: np.ndarray, n: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Tangential velocity ``(n_s, 2)`` (along the chord tangents of ``n``) that, added
    to the vertex velocities ``w (n_s, 2)`` of the polygon ``P (n_s, 2)``, makes every
    edge grow at the same relative rate, with no net rotation of the node set: the
    node distribution along the surface is kept as the shape moves (a tip that
    advances pulls its nodes along instead of stretching its edges)."""
    N = P.shape[0]
    e = np.roll(P, -1, 0) - P
    ln = np.linalg.norm(e, axis=1)
    eh = e / ln[:, None]
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    rate = np.sum((np.roll(w, -1, 0) - w) * eh, 1)                    # d l_i / dt
    i = np.arange(N)
    A = np.zeros((N + 1, N + 1))
    A[i, (i + 1) % N] += np.sum(np.roll(t, -1, 0) * eh, 1)
    A[i, i] -= np.sum(t * eh, 1)
    A[i, N] = -ln
    A[N, :N] = 1.0
    tau = np.linalg.solve(A, np.concatenate([-rate, [0.0]]))[:N]
    return tau[:, None] * t


def particle_mean_velocity(mesh: Mesh, vel_nodes: np.ndarray) -> np.ndarray:
    """Area-averaged velocity of each particle, ``(n_particles, 2)``.

    On a straight triangle int phi_i = 0 for the P2 vertex functions and |T|/3 for the
    midpoint ones, so int_T v = |T|/3 (v_3 + v_4 + v_5)."""
    A = signed_areas(mesh)
    out = np.zeros((mesh.n_particles, 2))
    for k in range(mesh.n_particles):
        t = np.flatnonzero(mesh.region == k + 1)
        s = (A[t, None] / 3.0) * vel_nodes[mesh.cells[t, 3:]].sum(1)
        out[k] = s.sum(0) / A[t].sum()
    return out


def surface_flux(mesh: Mesh, k: int, vel_nodes: np.ndarray) -> float:
    """Outward material flux through particle k's polygon, exact for P2 velocity."""
    s = mesh.surfaces[k]
    P = mesh.vertices[s]
    d = np.roll(P, -1, 0) - P                              # edge vectors (n_s, 2)
    n_len = np.stack([d[:, 1], -d[:, 0]], 1)               # outward normal * length
    va, vb = vel_nodes[s], vel_nodes[np.roll(s, -1)]
    vm = vel_nodes[mesh.surface_mid[k]]
    return float(np.sum(n_len * (va + 4 * vm + vb)) / 6.0)


class MeshMotion:
    """Mesh-velocity solver on one mesh topology (factor once per geometry update).

    Parameters
    ----------
    mesh : the mesh topology.
    relax_time : time over which surface nodes slide back to their target spacing
        (``mesh.surface_relax``; 0: they only move normally).
    normals : ``"upwind"`` or ``"centered"`` (``experimental.surface_normals``).
    base_spacing : per particle, the surface node spacing away from gaps, or None for
        equal arc-length spacing.
    gap_elements : elements across the thinnest gap (``mesh.gap_elements``; 0: none).
    max_turn : turn per surface node (degrees) above which the target spacing is refined
        (:meth:`almansi.config.schema.Case.surface_turn_limit`; 0: off).

    Every parameter is required: the values are the case's (:mod:`almansi.config.schema`).
    """

    def __init__(self, mesh: Mesh, *, relax_time: float, normals: str, base_spacing,
                 gap_elements: float, max_turn: float):
        if normals not in SURFACE_NORMALS:
            raise ValueError(f"unknown surface normal '{normals}' "
                             f"(valid: {', '.join(SURFACE_NORMALS)})")
        self.topology = mesh
        self.relax_time = relax_time
        self.normals = normals
        self.base_spacing = base_spacing
        self.gap_elements = gap_elements
        self.max_turn = max_turn
        n_v = mesh.vertices.shape[0]
        fixed = np.zeros(n_v, bool)
        fixed[mesh.wall_bottom[mesh.wall_bottom < n_v]] = True
        fixed[mesh.wall_top[mesh.wall_top < n_v]] = True
        fixed |= mesh.on_sides(mesh.vertices)       # the periodic sides (straight or winding)
        self.surface = np.concatenate(mesh.surfaces) if mesh.surfaces else np.zeros(0, int)
        fixed[self.surface] = True
        self.free = np.flatnonzero(~fixed)
        self.bound = np.flatnonzero(fixed)
        self._lu = None
        self.factored_vertices = None   # the geometry of the factored operator

    @property
    def ready(self) -> bool:
        """Whether an operator has been factored."""
        return self._lu is not None

    def refactor(self, mesh: Mesh) -> None:
        """Build and factor the k = 1/area Laplacian on the current geometry."""
        v, t = mesh.vertices, mesh.triangles
        A = signed_areas(mesh)
        p0, p1, p2 = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
        # gradients of the P1 hat functions (n_t, 3, 2)
        g = np.stack([np.stack([p1[:, 1] - p2[:, 1], p2[:, 0] - p1[:, 0]], -1),
                      np.stack([p2[:, 1] - p0[:, 1], p0[:, 0] - p2[:, 0]], -1),
                      np.stack([p0[:, 1] - p1[:, 1], p1[:, 0] - p0[:, 0]], -1)], 1)
        g /= (2 * A)[:, None, None]
        Ke = np.einsum("tid,tjd->tij", g, g) * A[:, None, None]     # int grad.grad
        Ke *= (1.0 / A)[:, None, None]                               # k = 1 / area
        n_v = v.shape[0]
        K = sp.coo_matrix((Ke.ravel(), (np.repeat(t, 3, 1).ravel(), np.tile(t, (1, 3)).ravel())),
                          shape=(n_v, n_v)).tocsr()
        self._K_fb = K[self.free][:, self.bound]
        self._lu = spla.splu(K[self.free][:, self.free].tocsc())
        self.factored_vertices = v

    def surface_velocity(self, mesh: Mesh, vel_nodes: np.ndarray) -> np.ndarray:
        """Mesh velocity at the surface vertices (concatenated loops), ``(n_surf, 2)``.

        Each vertex moves with V + ((v - V) . n) n, n from ``normals`` (upwind: the
        side is set by the material velocity relative to the node's tangential motion).
        The polygon's area changes at dA/dt = sum_i |c_i|/2 (v_m,i . n_i) (c_i the chord
        between the neighbours of vertex i, n_i its normal), while the material flux through its
        straight edges is, exactly for P2 velocity, sum_e l_e n_e . (v_a + 4 v_ab + v_b)/6
        (zero when the solid is incompressible).  A uniform normal correction makes the
        two agree, so the surface conserves the particle's area as the solid does.  On
        curved surfaces (``mesh.curved``) the same holds for the area of the quadratic
        loop, whose midpoints follow the vertices, and the flux through its edges
        (almansi/curved.py).
        """
        V = particle_mean_velocity(mesh, vel_nodes)
        targets = self._targets(mesh)
        out = []
        for k, s in enumerate(mesh.surfaces):
            P = mesh.vertices[s]
            n = vertex_normals(P)
            half_chord = 0.5 * np.linalg.norm(np.roll(P, -1, 0) - np.roll(P, 1, 0), axis=1)
            h = None if targets is None else targets[k]
            base = None if self.base_spacing is None else float(self.base_spacing[k])
            # the tips: the curvature part of the targets (a narrow gap alone is not),
            # needed only by the two tip terms, both off by default
            tip_terms = RELAX_SPEEDUP > 1 or FOLLOW_STRETCH
            hc = (curvature_targets(P, base, self.max_turn) if tip_terms and h is not None
                  and base is not None and self.max_turn > 0 else None)
            refined = hc is not None and float(np.min(hc)) < REFINED_BELOW * base
            slide = (self._spacing_velocity(P, n, h, base, hc if refined else None)
                     if self.relax_time > 0 else np.zeros_like(P))
            if self.normals == "upwind":
                tangent = np.stack([-n[:, 1], n[:, 0]], axis=1)
                ct = np.sum((vel_nodes[s] - V[k] - slide) * tangent, 1)
                nm = upwind_normals(P, ct)
            else:
                nm = n
            un = np.sum((vel_nodes[s] - V[k]) * nm, 1)
            w = V[k] + un[:, None] * nm + slide
            if mesh.curved:
                # the curved loop: its area rate (midpoints following the vertices) and
                # the flux through its quadratic edges, both linear in the velocities
                mid = mesh.surface_mid[k]
                flux = loop_flux(P, mesh.nodes[mid], vel_nodes[s], vel_nodes[mid])
                rate, per_normal = loop_area_rate(P, w), loop_area_rate(P, n)
            else:
                # area rate of the polygon: sum of half chord times the velocity along
                # the chord normal
                flux = surface_flux(mesh, k, vel_nodes)
                rate = np.sum(half_chord * np.sum((w - V[k]) * n, 1))
                per_normal = np.sum(half_chord)
            # a uniform normal correction matches the area rate to the material flux
            w += ((flux - rate) / per_normal) * n
            if FOLLOW_STRETCH and refined:
                w += uniform_stretch_velocity(P, n, w - slide)
            out.append(w)
        return np.vstack(out) if out else np.zeros((0, 2))

    def _targets(self, mesh: Mesh):
        """Target spacing at the surface nodes, or None for equal spacing."""
        if (self.base_spacing is None or self.relax_time <= 0
                or (self.gap_elements <= 0 and self.max_turn <= 0)):
            return None
        polys = [mesh.vertices[s] for s in mesh.surfaces]
        return surface_targets(polys, mesh.L, mesh.H, self.gap_elements, self.base_spacing,
                               self.max_turn)

    def _spacing_velocity(self, P: np.ndarray, n: np.ndarray, h=None,
                          base: float | None = None, tip=None) -> np.ndarray:
        """Tangential velocity that relaxes the surface nodes over ``relax_time``
        towards equidistribution of ``int ds / h`` (``h (n_s,)`` the target spacing at
        the nodes; None: equal arc length).  Node i sits at m_i = int_0^{s_i} ds / h and
        should sit at i M / N (M = m over the loop, N nodes); the offsets e_i = m_i -
        i M / N are counted in nodes, their mean (the phase of the node set, which the
        numbering fixes arbitrarily) is removed, and node i slides by (e_i - mean e) h_i
        over ``relax_time``.  So the velocity does not depend on which node is first,
        and the relaxation decays at about 1 / ``relax_time`` at a refined tip.  (The
        mean removed in arc length instead, as before 2026-12-25, left a shift of the
        phase, harmless, acting as the distortion c (h_i - mean h): with node 0 at a
        refined tip the relaxation was 6 times stiffer, and the step, which carries it
        explicitly, was rejected in bursts; tests/test_surface_relaxation.py.)
        Tangential motion leaves the shape and (to first order) the polygon area
        unchanged; it only keeps the surface resolution from collecting on the flanks
        while the tips of an elongated particle empty.  With ``tip`` (the curvature
        targets ``(n_s,)``) the relaxation time is shortened where they are below the
        ``base`` spacing, to ``relax_time * max(tip / base, 1 / RELAX_SPEEDUP)`` (module
        docstring)."""
        seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)          # edge i -> i+1
        if h is None:
            h = np.ones(P.shape[0])
        h_edge = 0.5 * (h + np.roll(h, -1))
        m = np.concatenate([[0.0], np.cumsum(seg[:-1] / h_edge[:-1])])
        target = np.arange(P.shape[0]) * (np.sum(seg / h_edge) / P.shape[0])
        e = m - target                              # offsets from the targets, in nodes
        off = (e - e.mean()) * h                    # ... in arc length, phase kept
        if tip is not None and RELAX_SPEEDUP > 1:
            off = off * np.minimum(RELAX_SPEEDUP, base / np.minimum(tip, base))
        tangent = np.stack([-n[:, 1], n[:, 0]], axis=1)
        return -(off / self.relax_time)[:, None] * tangent

    def velocity(self, mesh: Mesh, vel_nodes: np.ndarray) -> np.ndarray:
        """Mesh velocity at every vertex, ``(n_v, 2)``; ``vel_nodes (n_n, 2)``."""
        if self._lu is None:
            self.refactor(mesh)
        surf = self.surface_velocity(mesh, vel_nodes) if self.surface.size else None
        return self.extend(mesh, surf)

    def extend(self, mesh: Mesh, surface_values) -> np.ndarray:
        """The field ``(n_v, 2)`` that solves the mesh-motion equation with
        ``surface_values (n_surf, 2)`` on the surfaces (concatenated loops) and zero on
        the walls and periodic sides: a mesh velocity, or a displacement."""
        if self._lu is None:
            self.refactor(mesh)
        w = np.zeros((mesh.vertices.shape[0], 2))
        if self.surface.size:
            w[self.surface] = surface_values
        rhs = -(self._K_fb @ w[self.bound])
        w[self.free] = self._lu.solve(np.ascontiguousarray(rhs))
        return w


def node_velocity(mesh: Mesh, w_vertices: np.ndarray) -> np.ndarray:
    """Vertex velocities extended to all P2 nodes (straight edges), ``(n_n, 2)``."""
    e = mesh.edges
    return np.vstack([w_vertices, 0.5 * (w_vertices[e[:, 0]] + w_vertices[e[:, 1]])])
