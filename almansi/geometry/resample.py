"""Redistributing the nodes of a particle surface at a remesh.

The surface polygon is taken as samples of a smooth closed curve: a periodic cubic
spline x(s) through its nodes, parametrized by cumulative chord length s.  New nodes
equidistribute the monitor 1/h(s), h the target spacing (interpolated periodically
from the values at the old nodes), so that

    int_{s_i}^{s_{i+1}} ds / h(s) = (1/N) int_0^S ds / h(s),   N = round(int_0^S ds / h),

at least ``n_min``.  The new polygon is then moved along its vertex normals by the
uniform distance that restores the old polygon's area, so that redistribution neither
creates nor destroys particle area.
"""
from __future__ import annotations

import numpy as np

from almansi.geometry.shape import polygon_area_centroid


def _vertex_normals(P: np.ndarray) -> np.ndarray:
    chord = np.roll(P, -1, axis=0) - np.roll(P, 1, axis=0)
    n = np.stack([chord[:, 1], -chord[:, 0]], axis=1)
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def spacing_needs_resample(P: np.ndarray, target: np.ndarray, coarse: float = 1.5,
                           fine: float = 0.5, spread: float = 3.0) -> tuple[bool, str]:
    """Whether the nodes of polygon ``P (n, 2)`` have drifted from the target spacing
    ``target (n,)``: an edge longer than ``coarse`` times its target; more than
    ``1/fine`` times the nodes the target asks for (a gap has opened again); or a
    max/min edge-length ratio above ``spread`` times that of the target.

    Returns
    -------
    (flag, reason)
    """
    seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)            # (n,)
    tgt = 0.5 * (target + np.roll(target, -1))                      # target per edge
    worst = float(np.max(seg / tgt))
    if worst > coarse:
        return True, f"a surface edge is {worst:.2f} x its target length"
    n_need = float(np.sum(seg / tgt))
    if n_need < fine * P.shape[0]:
        return True, f"{P.shape[0]} surface nodes where {n_need:.0f} suffice"
    ratio = float(seg.max() / seg.min()) / float(tgt.max() / tgt.min())
    if ratio > spread:
        return True, f"surface spacing ratio {ratio:.2f} x its target's"
    return False, ""


def resample_polygon(P: np.ndarray, target: np.ndarray, n_min: int = 16) -> np.ndarray:
    """Nodes ``(N, 2)`` on the spline through ``P (n, 2)`` (counter-clockwise) with
    spacing following ``target (n,)`` (module docstring); the first node stays at
    ``P[0]``, the area is that of ``P``."""
    from scipy.interpolate import CubicSpline  # here: scipy.interpolate costs 0.1 s to import

    P = np.asarray(P, dtype=np.float64)
    n = P.shape[0]
    closed = np.vstack([P, P[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    curve = CubicSpline(s, closed, bc_type="periodic")
    h = CubicSpline(s, np.append(target, target[0]), bc_type="periodic")
    fine = np.linspace(0.0, s[-1], 16 * n + 1)
    # the spline of h can overshoot where the target changes abruptly (a node refined
    # four-fold next to one that is not); clipped to the targets' own range, the spacing
    # never falls below the finest target asked for
    dens = 1.0 / np.clip(h(fine), float(np.min(target)), float(np.max(target)))
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(fine))])
    N = max(int(n_min), int(round(cum[-1])))
    s_new = np.interp(np.linspace(0.0, cum[-1], N + 1)[:-1], cum, fine)
    Q = curve(s_new)
    A_old = polygon_area_centroid(P)[0]
    for _ in range(3):                       # dA/d(offset) = perimeter, to second order
        A_new = polygon_area_centroid(Q)[0]
        perim = float(np.sum(np.linalg.norm(np.roll(Q, -1, 0) - Q, axis=1)))
        Q = Q + ((A_old - A_new) / perim) * _vertex_normals(Q)
    return Q
