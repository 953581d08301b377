"""Gaps between particles and walls in the periodic channel, and the sizes they ask for.

Distances.  ``d_k(p)`` is the distance from a point p to the surface polygon of
particle k, or of one of its periodic images (shifted by -L, 0, +L, each counted as a
surface of its own so that a particle near its own image also has a gap);
``d_w(p) = min(y, H - y)`` is the distance to the nearer wall.

Gap width through a point.  Between two boundaries a and b, a point p of the gap has
``d_a(p) + d_b(p)`` about equal to the local width of the gap.  To put ``n`` elements
across every gap the element size must not exceed

    h_gap(p) = min( d_(1)(p) + d_(2)(p),  d_(1)(p) + d_w(p) ) / n,

with d_(1) <= d_(2) the two smallest surface distances (from different surfaces or
images).  Far from any gap both sums are large and h_gap does not bind.  On a surface
node (d_(1) = 0) this is the gap measured from that node, so the same expression gives
the target spacing of the surface nodes (:func:`surface_targets`).

Curvature.  Where a surface bends sharply (the tips of a strongly elongated particle)
the base spacing may leave the polygon turning by a large angle at a node.  With a
largest turn theta_max (``max_turn``), the target spacing is also at most

    h_turn = theta_max / kappa,
    kappa_i = |turn_(i-1) + 2 turn_i + turn_(i+1)| / 4 / ((l_(i-1) + l_i) / 2),

(turn_i the signed angle between the two edges at node i, l_i the length of edge
i -> i+1; the (1, 2, 1) weights keep an odd-even zigzag from reading as curvature),
but not below :data:`CURVATURE_FLOOR` times the base spacing, so that a corner the
polygon cannot resolve does not ask for unbounded refinement.

Grading.  The curvature spacing is graded along the surface: it grows by at most
:data:`TARGET_GRADING` times the arc length from any node, h_i <= h_j + g s_ij, as the
mesher's element size grows away from the surface (the gap term is left as it is: it
grows with the gap, smoothly).  Without it the target at the tip
of an elongated particle fell from the base spacing to its floor within one or two
nodes, so the polygon held edges 4x longer next to the refined ones: the tip ran out
of its refined nodes as it sharpened, turned by 25-140 degrees at a node and the
triangles there went below the remesh angle (docs/notes/2026-12-17-large-ca-step.md).

The periodic cut.  The mesh is periodic across the line x = x0; :func:`choose_cut`
places x0 in the widest x-interval that no particle polygon covers, so that no particle
is ever cut by it.  Where the particles cover every x, the cut winds between them
(:mod:`almansi.geometry.cut`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

#: the curvature spacing is at least this times the base spacing (module docstring)
CURVATURE_FLOOR = 0.125
#: growth of the target spacing per unit arc length (0: no grading; module docstring)
TARGET_GRADING = 0.3


@dataclass(frozen=True)
class Gap:
    """The thinnest gap of one pair: ``kind`` 'particle' or 'wall', particles ``a`` and
    ``b`` (``b`` = -1 for the bottom wall, -2 for the top wall), its ``width`` and the
    point of ``a``'s surface where it is thinnest."""
    kind: str
    a: int
    b: int
    width: float
    point: tuple


def _point_segment_distance(p, a, b):
    """Distance from points ``p (m, 2)`` to segments ``a -> b`` (each ``(m, 2)``)."""
    ab = b - a
    t = np.clip(np.einsum("md,md->m", p - a, ab) / np.maximum(np.einsum("md,md->m", ab, ab),
                                                               1e-300), 0.0, 1.0)
    return np.linalg.norm(p - a - t[:, None] * ab, axis=1)


class SurfaceDistance:
    """Distances from points to every particle surface and its periodic images.

    Parameters
    ----------
    polygons : sequence of ``(n_k, 2)`` closed counter-clockwise polygons.
    L : period in x.
    """

    SHIFTS = (-1, 0, 1)

    def __init__(self, polygons, L: float):
        self.polygons = [np.asarray(P, dtype=np.float64) for P in polygons]
        self.L = float(L)
        self._trees = [cKDTree(P) for P in self.polygons]
        # bounding box of every surface image j (see :meth:`image`): (3 n_particles, 2)
        lo = [P.min(axis=0) for P in self.polygons]
        hi = [P.max(axis=0) for P in self.polygons]
        shift = [np.array([s * self.L, 0.0]) for s in self.SHIFTS]
        self._lo = np.array([lo[k] + sh for k in range(len(lo)) for sh in shift]).reshape(-1, 2)
        self._hi = np.array([hi[k] + sh for k in range(len(hi)) for sh in shift]).reshape(-1, 2)

    def box_distance(self, points: np.ndarray, j: int) -> np.ndarray:
        """A lower bound ``(m,)`` of the distances from ``points (m, 2)`` to surface
        image ``j`` (:meth:`image`): the distance to its bounding box, shrunk by a
        relative 1e-9 so that round-off never lifts it above the distance
        :meth:`nearest` computes.  Used to skip the images too far away to matter."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        gap = np.maximum(np.maximum(self._lo[j] - p, p - self._hi[j]), 0.0)     # (m, 2)
        return np.hypot(gap[:, 0], gap[:, 1]) * (1.0 - 1e-9)

    @property
    def n_images(self) -> int:
        """Number of surfaces counted (each particle three times)."""
        return 3 * len(self.polygons)

    def image(self, j: int) -> tuple[int, int]:
        """(particle, shift) of surface image ``j``."""
        return j // 3, self.SHIFTS[j % 3]

    def nearest(self, points: np.ndarray, k: int, shift: int = 0):
        """Distance ``(m,)`` from ``points (m, 2)`` to polygon ``k`` shifted by
        ``shift * L``, and the nearest vertex ``(m,)``.

        The nearest vertex is found with a k-d tree; the distance is then the smaller of
        the distances to the two polygon edges at that vertex."""
        P = self.polygons[k]
        q = np.asarray(points, dtype=np.float64) - np.array([shift * self.L, 0.0])
        _, i = self._trees[k].query(q)
        n = P.shape[0]
        d1 = _point_segment_distance(q, P[i], P[(i + 1) % n])
        d2 = _point_segment_distance(q, P[(i - 1) % n], P[i])
        return np.minimum(d1, d2), i

    def to_polygon(self, points: np.ndarray, k: int, shift: int = 0) -> np.ndarray:
        """Distance ``(m,)`` from ``points (m, 2)`` to polygon ``k`` shifted by ``shift * L``."""
        return self.nearest(points, k, shift)[0]

    def all(self, points: np.ndarray) -> np.ndarray:
        """Distances ``(m, 3 n_particles)`` to every surface image (see :meth:`image`)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        out = np.empty((pts.shape[0], self.n_images))
        for j in range(self.n_images):
            k, s = self.image(j)
            out[:, j] = self.to_polygon(pts, k, s)
        return out


def wall_distance(points: np.ndarray, H: float) -> np.ndarray:
    """Distance ``(m,)`` to the nearer wall."""
    y = np.asarray(points, dtype=np.float64).reshape(-1, 2)[:, 1]
    return np.minimum(y, H - y)


def gap_size(polygons, L: float, H: float, n_across: float):
    """The size bound ``h_gap(points (m, 2)) -> (m,)`` that puts ``n_across`` elements
    across every gap (module docstring)."""
    if not len(polygons) or n_across <= 0:
        return lambda p, bound=None: np.full(np.asarray(p).reshape(-1, 2).shape[0], np.inf)
    dist = SurfaceDistance(polygons, L)

    def h(points, bound=None):
        """``bound (m,)``, optional: the value is needed only where it is below it; it is
        then exact there and at least ``bound`` elsewhere (the surfaces whose bounding
        box is too far from a point to bring its gap below ``bound`` are not measured)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if bound is None:
            d = np.sort(dist.all(pts), axis=1)
        else:
            # a gap below bound has its nearest surface within n_across * bound, and its
            # second one too, or else the wall term is the smaller
            reach = n_across * np.asarray(bound, dtype=np.float64) * (1.0 + 1e-9)
            d = np.full((pts.shape[0], dist.n_images), np.inf)
            for j in range(dist.n_images):
                sel = np.flatnonzero(dist.box_distance(pts, j) < reach)
                if sel.size:
                    d[sel, j] = dist.to_polygon(pts[sel], *dist.image(j))
            d = np.sort(d, axis=1)
        width = np.minimum(d[:, 0] + d[:, 1], d[:, 0] + wall_distance(pts, H))
        return width / n_across
    return h


def turning_angles(P: np.ndarray) -> np.ndarray:
    """Signed angle (radians, > 0 turning left) between the two edges at each vertex of
    the closed polygon ``P (n, 2)``, ``(n,)``: 0 where it runs straight on."""
    e1 = np.roll(P, -1, 0) - P
    e0 = P - np.roll(P, 1, 0)
    cross = e0[:, 0] * e1[:, 1] - e0[:, 1] * e1[:, 0]
    return np.arctan2(cross, np.sum(e0 * e1, 1))


def curvature_spacing(P: np.ndarray, max_turn: float, floor: float) -> np.ndarray:
    """The spacing ``(n,)`` at which the polygon ``P (n, 2)`` would turn by ``max_turn``
    (radians) per node at its discrete curvature, at least ``floor`` (module docstring).
    The curvature at node i is the (1, 2, 1)-weighted turn of nodes i-1, i, i+1 over
    the arc length of node i, so that an odd-even zigzag of the nodes, whose turns
    alternate in sign, does not read as curvature and ask for refinement everywhere."""
    seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)                # edge i -> i+1
    turn = turning_angles(P)
    net = 0.25 * np.abs(np.roll(turn, 1) + 2.0 * turn + np.roll(turn, -1))
    kappa = net / (0.5 * (np.roll(seg, 1) + seg))
    return np.maximum(floor, max_turn / np.maximum(kappa, 1e-300))


def surface_targets(polygons, L: float, H: float, n_across: float, base,
                    max_turn: float = 0.0) -> list[np.ndarray]:
    """Target spacing at the nodes of each surface, ``[(n_k,)]``: the smallest of
    ``base[k]``, the gap from that node to the nearest other surface (or image) or wall
    divided by ``n_across`` (0: no gap term) and, with ``max_turn`` > 0 (degrees), the
    curvature spacing of the module docstring."""
    out = []
    dist = SurfaceDistance(polygons, L)
    for k, P in enumerate(polygons):
        gap = wall_distance(P, H)
        for j in range(dist.n_images):
            kj, s = dist.image(j)
            if kj == k and s == 0:
                continue
            gap = np.minimum(gap, dist.to_polygon(P, kj, s))
        h = np.full(P.shape[0], float(base[k]))
        if n_across > 0:
            h = np.minimum(h, gap / n_across)
        if max_turn > 0:
            h = np.minimum(h, curvature_targets(P, float(base[k]), max_turn))
        out.append(h)
    return out


def curvature_targets(P: np.ndarray, base: float, max_turn: float) -> np.ndarray:
    """The curvature part of :func:`surface_targets` at the nodes of ``P (n, 2)``: the
    curvature spacing (``max_turn`` degrees per node) at most ``base``, at least
    :data:`CURVATURE_FLOOR` times it, graded along the surface (module docstring)."""
    hc = np.minimum(base, curvature_spacing(P, np.radians(max_turn), CURVATURE_FLOOR * base))
    return graded(P, hc, TARGET_GRADING) if TARGET_GRADING > 0 else hc


def graded(P: np.ndarray, h: np.ndarray, g: float) -> np.ndarray:
    """The largest spacing ``(n,)`` at most ``h (n,)`` at the nodes of the closed polygon
    ``P (n, 2)`` that grows by at most ``g`` per unit arc length: h_i <= h_j + g s_ij,
    s_ij the arc length between nodes i and j the shorter way round."""
    seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)              # edge i -> i+1
    if np.all(h == h[0]):
        return h
    n = h.shape[0]
    start = int(np.argmin(h))
    order = (start + np.arange(n + 1)) % n
    out = h.astype(np.float64).copy()
    for _ in range(2):             # once round each way from the smallest, twice to close
        for a, b in zip(order[:-1], order[1:]):                       # forward: a -> b
            out[b] = min(out[b], out[a] + g * seg[a])
        for a, b in zip(order[:0:-1], order[-2::-1]):                 # backward: a -> b
            out[b] = min(out[b], out[a] + g * seg[b])
    return out


def thinnest_gaps(polygons, L: float, H: float) -> list[Gap]:
    """The thinnest gap of every particle pair (nearest periodic images) and of every
    particle and each wall; a negative width would mean overlap (a vertex of one
    polygon inside another) and is reported as 0."""
    dist = SurfaceDistance(polygons, L)
    out = []
    for a, P in enumerate(polygons):
        yb, yt = P[:, 1], H - P[:, 1]
        ib, it = int(np.argmin(yb)), int(np.argmin(yt))
        out.append(Gap("wall", a, -1, float(yb[ib]), tuple(P[ib])))
        out.append(Gap("wall", a, -2, float(yt[it]), tuple(P[it])))
        for b in range(a + 1, len(polygons)):
            best = (np.inf, None)
            for s in SurfaceDistance.SHIFTS:
                d = dist.to_polygon(P, b, s)
                i = int(np.argmin(d))
                if d[i] < best[0]:
                    best = (float(d[i]), tuple(P[i]))
            out.append(Gap("particle", a, b, best[0], best[1]))
    return out


def polygon_overlap(P: np.ndarray, Q: np.ndarray, L: float) -> bool:
    """Whether any vertex of polygon ``P`` lies inside ``Q`` or one of its images."""
    from matplotlib.path import Path
    for s in SurfaceDistance.SHIFTS:
        if Path(Q + np.array([s * L, 0.0])).contains_points(P).any():
            return True
    return False


def cut_clearance(polygons, x0: float, L: float) -> float:
    """Smallest x-distance from a surface node to the periodic cut x = x0 (mod L)."""
    if not len(polygons):
        return np.inf
    x = np.concatenate([np.asarray(P)[:, 0] for P in polygons])
    r = np.mod(x - x0, L)
    return float(np.min(np.minimum(r, L - r)))


def choose_cut(polygons, L: float, x0: float = 0.0, keep_if: float = 0.0) -> float:
    """A position of the periodic cut with no particle across it.

    Keeps ``x0`` when its clearance (:func:`cut_clearance`) is at least ``keep_if``;
    otherwise returns the middle of the widest x-interval (mod L) that no polygon covers.

    Raises
    ------
    ValueError : the particles' x-extents cover the whole period.
    """
    if not len(polygons) or cut_clearance(polygons, x0, L) >= max(keep_if, 1e-300):
        return x0
    # covered intervals on the circle [0, L): each polygon's x-extent, unwrapped along
    # its edges (each edge is far shorter than L) so that an extent across the old cut
    # stays one interval, however long it is against L
    iv = []
    for P in polygons:
        x = np.asarray(P)[:, 0]
        step = np.mod(np.diff(x) + 0.5 * L, L) - 0.5 * L       # (n - 1,) in [-L/2, L/2)
        xu = x[0] + np.concatenate([[0.0], np.cumsum(step)])
        lo, hi = xu.min(), xu.max()
        lo_m = np.mod(lo, L)
        iv.append((lo_m, lo_m + (hi - lo)))
    iv.sort()
    # merge on the circle: walk twice around
    best_len, best_mid = -1.0, None
    ends = [(a, b) for a, b in iv] + [(a + L, b + L) for a, b in iv]
    reach = ends[0][1]
    for a, b in ends[1:]:
        if a > reach:
            gap = a - reach
            if gap > best_len:
                best_len, best_mid = gap, 0.5 * (a + reach)
        reach = max(reach, b)
    if best_mid is None or best_len <= 0:
        raise ValueError("the particles cover every x position: no place for the periodic cut")
    return float(np.mod(best_mid, L))


def wrap_into(polygons, x0: float, L: float):
    """Shift each polygon by a whole number of periods into ``[x0, x0 + L]``.

    Returns
    -------
    polygons : list of shifted ``(n_k, 2)`` arrays.
    shifts : ``(n_particles,)`` int, the m_k with new = old - m_k L.
    """
    out, shifts = [], []
    for P in polygons:
        P = np.asarray(P, dtype=np.float64)
        m = int(np.floor((P[:, 0].min() - x0) / L))
        out.append(P - np.array([m * L, 0.0]) if m else P.copy())
        shifts.append(m)
    return out, np.array(shifts, dtype=np.int64)
