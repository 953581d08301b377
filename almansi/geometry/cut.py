"""The periodic cut: the line across the channel where the mesh is periodic.

The mesh covers the cell ``c(y) <= x <= c(y) + L``, ``0 <= y <= H``, between the cut
x = c(y) and its image shifted by L.  The cut must cross no particle.  It is the
straight line c(y) = x0 whenever one is clear of the particles
(:func:`~almansi.geometry.gaps.choose_cut`); in a dense suspension the particles'
x-extents may cover the whole period, and the cut is then a *winding* polyline from the
bottom wall to the top wall, a graph over y with a bounded slope, that keeps a
clearance from every surface (:func:`winding_cut`).  Both sides of the cell have the
same nodes (the right side is the left one shifted by L).

A polyline is an array ``(m, 2)`` of points (x, y), y strictly increasing from 0 to H;
c(y) is its linear interpolation (:func:`cut_x`).  ``None`` stands for the straight
cut at x0.

Finding a winding cut.  Rows y_j = j dy (dy = clearance / :data:`ROWS_PER_CLEARANCE`)
and columns x_i = x_ref + i dx (mod L; dx = s dy / :data:`STEP_CELLS`, s the largest
slope :data:`MAX_SLOPE`) sample the signed distance d to the particle surfaces
(negative inside a particle; the surfaces and their periodic images).  A grid point is
free when d >= clearance + l / 2 (l the longest grid segment, so that, d being
1-Lipschitz, every point of a segment between two free points is at least the clearance
from every surface).  Dynamic programming over the rows finds the path from row 0 to
the last row, one column per row, moving at most :data:`STEP_CELLS` columns per row
(|dx/dy| <= s), through free points only, that minimizes

    sum over segments of  length * (1 + MU * (w_a + w_b) / 2),   w = (R / d)^2,

(R = :data:`COMFORT` clearances)

its length, lengthened where it passes close to a surface, so that the path is short and
straight where there is room and keeps to the middle of narrow gaps.  The path is then
simplified (Ramer-Douglas-Peucker: a vertex is dropped while the chord that replaces it
stays within :data:`SIMPLIFY` clearances of the path and keeps the clearance on samples
every clearance / 8), and a piece shorter than :data:`MIN_PIECE` clearances is merged
into a neighbour when the merged chord keeps the clearance; a chord of a graph with
slope at most s has slope at most s.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from almansi.errors import MeshError

#: largest |dx/dy| of a winding cut (45 degrees from the vertical: the elements along
#: it and at its corners with the walls keep angles well above the mesher's bound)
MAX_SLOPE = 1.0
#: rows of the search grid per clearance
ROWS_PER_CLEARANCE = 4
#: columns a path may move per row (the column width follows from MAX_SLOPE)
STEP_CELLS = 2
#: weight of the closeness penalty in the path cost (module docstring)
MU = 1.0
#: the closeness penalty is 1 at this many clearances from a surface (module docstring)
COMFORT = 4.0
#: clearance of a winding cut, in surface node spacings (the smallest base spacing)
CLEARANCE_SPACINGS = 1.0
#: a winding cut is kept at a remesh while its clearance is at least this fraction of
#: the one it was asked for
KEEP_FRACTION = 0.5
#: vertices of the particle polygons consulted per point for its distance
NEAREST = 3
#: the simplified path stays within this many clearances of the grid path
SIMPLIFY = 0.5
#: pieces shorter than this many clearances are merged into their neighbours when the
#: merged chord keeps the clearance
MIN_PIECE = 2.0


def cut_x(cut, y, x0: float = 0.0) -> np.ndarray:
    """x of the cut at heights ``y``: ``x0`` for the straight cut (``cut`` None), else
    the polyline ``cut (m, 2)`` interpolated linearly."""
    y = np.asarray(y, dtype=np.float64)
    if cut is None:
        return np.full(y.shape, float(x0))
    return np.interp(y, cut[:, 1], cut[:, 0])


def wrap_x(points, L: float, x0: float = 0.0, cut=None) -> np.ndarray:
    """The points ``(m, 2)`` shifted by whole periods into the cell
    ``c(y) <= x < c(y) + L``: x' = c + mod(x - c, L) (a new array)."""
    p = np.array(points, dtype=np.float64).reshape(-1, 2)
    if cut is None:
        p[:, 0] = x0 + np.mod(p[:, 0] - x0, L)
    else:
        c = cut_x(cut, p[:, 1])
        p[:, 0] = c + np.mod(p[:, 0] - c, L)
    return p


def on_sides(points, L: float, tol: float, x0: float = 0.0, cut=None) -> np.ndarray:
    """Whether each point ``(m, 2)`` lies on the cut or its image x = c(y) + L."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c = x0 if cut is None else cut_x(cut, p[:, 1])
    return (np.abs(p[:, 0] - c) < tol) | (np.abs(p[:, 0] - c - L) < tol)


def wrap_polygons(polygons, L: float, x0: float = 0.0, cut=None):
    """Each polygon shifted by a whole number of periods into the cell of the cut.

    Returns
    -------
    polygons : list of shifted ``(n_k, 2)`` arrays.
    shifts : ``(n_particles,)`` int, the m_k with new = old - m_k L.
    """
    if cut is None:
        from almansi.geometry.gaps import wrap_into
        return wrap_into(polygons, x0, L)
    out, shifts = [], []
    for P in polygons:
        P = np.asarray(P, dtype=np.float64)
        m = int(np.floor(np.min(P[:, 0] - cut_x(cut, P[:, 1])) / L))
        out.append(P - np.array([m * L, 0.0]) if m else P.copy())
        shifts.append(m)
    return out, np.array(shifts, dtype=np.int64)


def inside_cell(P, L: float, x0: float = 0.0, cut=None) -> bool:
    """Whether every vertex of ``P (n, 2)`` lies strictly inside the cell of the cut."""
    r = P[:, 0] - cut_x(cut, P[:, 1], x0)
    return bool(np.all(r > 0) and np.all(r < L))


class SignedDistance:
    """Distance from points to the nearest particle surface (of every particle and its
    periodic images), negative inside a particle.

    The distance of a point is the smallest over the edges at its :data:`NEAREST`
    nearest polygon vertices; whether it is inside is decided by a point-in-polygon test
    against the polygon of its nearest edge (a point inside a particle is nearer to that
    particle's surface than to any other).

    Parameters
    ----------
    polygons : sequence of ``(n_k, 2)`` closed counter-clockwise polygons.
    L : period in x.
    """

    def __init__(self, polygons, L: float):
        self.L = float(L)
        polys = []
        for P in polygons:
            P = np.asarray(P, dtype=np.float64)
            m = np.floor(P[0, 0] / self.L)          # first vertex into [0, L)
            P = P - np.array([m * self.L, 0.0])
            for s in (-1, 0, 1):
                polys.append(P + np.array([s * self.L, 0.0]))
        self.polys = polys
        if polys:
            self.pts = np.vstack(polys)
            sizes = np.array([P.shape[0] for P in polys])
            start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
            owner = np.repeat(np.arange(len(polys)), sizes)
            local = np.arange(self.pts.shape[0]) - start[owner]
            n = sizes[owner]
            self.next = start[owner] + (local + 1) % n
            self.prev = start[owner] + (local - 1) % n
            self.owner = owner
            self.tree = cKDTree(self.pts)

    def __call__(self, points) -> np.ndarray:
        """Signed distance ``(m,)`` at ``points (m, 2)`` (any x: wrapped by the period)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2).copy()
        if not self.polys:
            return np.full(p.shape[0], np.inf)
        p[:, 0] = np.mod(p[:, 0], self.L)
        k = min(NEAREST, self.pts.shape[0])
        _, idx = self.tree.query(p, k=k)
        idx = idx.reshape(p.shape[0], -1)
        d = np.full(p.shape[0], np.inf)
        near = np.zeros(p.shape[0], dtype=np.int64)          # vertex of the nearest edge
        for j in range(idx.shape[1]):
            i = idx[:, j]
            for other in (self.next[i], self.prev[i]):
                dj = _segment_distance(p, self.pts[i], self.pts[other])
                closer = dj < d
                d[closer] = dj[closer]
                near[closer] = i[closer]
        # a point inside a particle is nearest to that particle's own surface
        from matplotlib.path import Path
        inside = np.zeros(p.shape[0], bool)
        owner = self.owner[near]
        order = np.argsort(owner, kind="stable")
        bounds = np.searchsorted(owner[order], np.arange(len(self.polys) + 1))
        for q, P in enumerate(self.polys):
            sel = order[bounds[q]:bounds[q + 1]]
            if sel.size:
                inside[sel] = Path(P).contains_points(p[sel])
        return np.where(inside, -d, d)


def _segment_distance(p, a, b):
    """Distance from points ``p (m, 2)`` to the segments ``a -> b`` (each ``(m, 2)``)."""
    ab = b - a
    t = np.clip(np.einsum("md,md->m", p - a, ab)
                / np.maximum(np.einsum("md,md->m", ab, ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - a - t[:, None] * ab, axis=1)


def sample_polyline(cut, step: float) -> np.ndarray:
    """Points ``(m, 2)`` along the polyline, every vertex and at most ``step`` apart."""
    out = [cut[:1]]
    for a, b in zip(cut[:-1], cut[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + t * (b - a))
    return np.vstack(out)


def clearance_of(polygons, L: float, H: float, x0: float = 0.0, cut=None,
                 step: float | None = None, field: SignedDistance | None = None) -> float:
    """Smallest distance from the cut to a particle surface, negative when the cut
    enters a particle: for the straight cut the x-distance of the surface nodes
    (:func:`~almansi.geometry.gaps.cut_clearance`), for a polyline the distance from its
    points every ``step`` (default: 1/16 of the shortest particle extent)."""
    if cut is None:
        from almansi.geometry.gaps import cut_clearance
        return cut_clearance(polygons, x0, L)
    if not len(polygons):
        return np.inf
    if step is None:
        step = min(float(np.min(np.ptp(np.asarray(P), axis=0))) for P in polygons) / 16
    field = SignedDistance(polygons, L) if field is None else field
    return float(np.min(field(sample_polyline(cut, step))))


def crosses(polygons, x0: float, L: float) -> bool:
    """Whether a polygon lies across the straight cut x = x0 (mod L): an edge whose
    ends are on the two sides of it (its x relative to the cut jumps by about L)."""
    for P in polygons:
        r = np.mod(np.asarray(P)[:, 0] - x0, L)
        if np.any(np.abs(np.diff(np.append(r, r[0]))) > 0.5 * L):
            return True
    return False


def max_slope(cut) -> float:
    """Largest |dx/dy| of a polyline (0 for the straight cut)."""
    if cut is None:
        return 0.0
    d = np.diff(cut, axis=0)
    return float(np.max(np.abs(d[:, 0] / d[:, 1])))


def winding_cut(polygons, L: float, H: float, clearance: float, *, x_ref: float = 0.0,
                slope: float = MAX_SLOPE):
    """A polyline cut from y = 0 to y = H with |dx/dy| <= ``slope`` that keeps at least
    ``clearance`` from every particle surface (module docstring), or None if the grid
    search finds none.  Its columns start at ``x_ref``."""
    dy_goal = clearance / ROWS_PER_CLEARANCE
    M = max(2, int(np.ceil(H / dy_goal)))
    dy = H / M
    nx = max(4, int(np.ceil(L / (slope * dy / STEP_CELLS))))
    dx = L / nx
    ys = np.arange(M + 1) * dy
    ys[-1] = H
    xs = x_ref + np.arange(nx) * dx
    field = SignedDistance(polygons, L)
    grid = np.stack(np.broadcast_arrays(xs[None, :], ys[:, None]), -1).reshape(-1, 2)
    D = field(grid).reshape(M + 1, nx)
    half = 0.5 * np.hypot(dy, STEP_CELLS * dx)
    free = D >= clearance + half
    w = np.where(free, (COMFORT * clearance / np.maximum(D, clearance)) ** 2, np.inf)
    cost = np.where(free[0], 0.0, np.inf)
    back = np.zeros((M + 1, nx), dtype=np.int64)
    steps = range(-STEP_CELLS, STEP_CELLS + 1)
    for j in range(1, M + 1):
        best = np.full(nx, np.inf)
        arg = np.zeros(nx, dtype=np.int64)
        for k in steps:
            # from column i - k of row j - 1 to column i of row j
            seg = np.hypot(dy, k * dx) * (1.0 + MU * 0.5 * (np.roll(w[j - 1], k) + w[j]))
            cand = np.roll(cost, k) + seg
            better = cand < best
            best[better] = cand[better]
            arg[better] = k
        cost = np.where(free[j], best, np.inf)
        back[j] = arg
    if not np.isfinite(cost).any():
        return None
    i = int(np.argmin(cost))
    k = np.zeros(M + 1, dtype=np.int64)
    for j in range(M, 0, -1):
        k[j] = back[j, i]
        i = (i - k[j]) % nx
    x = xs[i] + dx * np.cumsum(k)
    path = np.stack([x, ys], axis=1)
    path = _simplify(path, field, clearance, SIMPLIFY * clearance, clearance / 8)
    return _merge_short(path, field, clearance, MIN_PIECE * clearance, clearance / 8)


def _chord_clear(field, A, B, clearance: float, step: float) -> bool:
    return float(np.min(field(sample_polyline(np.stack([A, B]), step)))) >= clearance


def _merge_short(path, field, clearance: float, shortest: float, step: float) -> np.ndarray:
    """Drop interior vertices of ``path`` next to pieces shorter than ``shortest`` while
    the chord that replaces them keeps ``clearance`` (a short piece between long ones
    leaves the mesher a boundary edge far shorter than its neighbours)."""
    pts = [p for p in path]
    changed = True
    while changed and len(pts) > 2:
        changed = False
        length = [float(np.linalg.norm(b - a)) for a, b in zip(pts[:-1], pts[1:])]
        for i in np.argsort(length):
            if length[i] >= shortest:
                break
            # piece i joins vertices i and i + 1: try dropping either (not the ends)
            for v in sorted({i, i + 1} - {0, len(pts) - 1},
                            key=lambda v: length[v - 1] + length[v] if 0 < v < len(pts) - 1
                            else np.inf):
                if _chord_clear(field, pts[v - 1], pts[v + 1], clearance, step):
                    del pts[v]
                    changed = True
                    break
            if changed:
                break
    return np.array(pts)


def _simplify(path, field, clearance: float, tol: float, step: float) -> np.ndarray:
    """Ramer-Douglas-Peucker on ``path (m, 2)``: keep a chord while the path stays within
    ``tol`` of it and the chord keeps ``clearance`` on samples every ``step``."""
    keep = np.zeros(path.shape[0], bool)
    keep[[0, -1]] = True
    stack = [(0, path.shape[0] - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        A, B = path[a], path[b]
        mid = path[a + 1:b]
        e = B - A
        dev = np.abs(e[0] * (mid[:, 1] - A[1]) - e[1] * (mid[:, 0] - A[0])) / np.hypot(*e)
        ok = dev.max() <= tol and _chord_clear(field, A, B, clearance, step)
        if not ok:
            c = a + 1 + int(np.argmax(dev))
            keep[c] = True
            stack += [(a, c), (c, b)]
    return path[keep].copy()


def place_cut(polygons, L: float, H: float, *, x0: float = 0.0, cut=None,
              keep_if: float = 0.0, clearance: float):
    """Where the periodic cut goes: ``(x0, cut)``, ``cut`` None for the straight cut.

    * The current cut stays when its clearance is at least ``keep_if`` (and, for a
      polyline, :data:`KEEP_FRACTION` of ``clearance``).
    * Else the straight cut in the middle of the widest x-interval free of particles
      (:func:`~almansi.geometry.gaps.choose_cut`), if its clearance is at least
      ``clearance``.
    * Else a winding cut (:func:`winding_cut`) with ``clearance``, or with half of it.
    * Else the straight cut in the widest free interval, however narrow.

    Raises
    ------
    MeshError : no straight cut and no winding cut crosses no particle.
    """
    from almansi.geometry.gaps import choose_cut, cut_clearance
    polygons = [np.asarray(P, dtype=np.float64) for P in polygons]
    if not polygons:
        return float(x0), cut
    if cut is None:
        if (cut_clearance(polygons, x0, L) >= max(keep_if, 1e-300)
                and not crosses(polygons, x0, L)):
            return float(x0), None
    elif clearance_of(polygons, L, H, cut=cut) >= max(keep_if, KEEP_FRACTION * clearance):
        return float(x0), cut
    try:
        straight = choose_cut(polygons, L, x0, keep_if=np.inf)
    except ValueError:
        straight = None
    if straight is not None and cut_clearance(polygons, straight, L) >= clearance:
        return straight, None
    ref = float(np.mod(x0 if straight is None else straight, L))
    for c in (clearance, 0.5 * clearance):
        poly = winding_cut(polygons, L, H, c, x_ref=ref)
        if poly is not None:
            poly[:, 0] -= np.floor(poly[0, 0] / L) * L          # starts in [0, L)
            return float(poly[0, 0]), poly
    if straight is not None:
        return straight, None
    raise MeshError(f"no periodic cut: the particles cover every x position, and no path "
                    f"from wall to wall with slope at most {MAX_SLOPE:g} keeps "
                    f"{0.5 * clearance:.3g} from them")
