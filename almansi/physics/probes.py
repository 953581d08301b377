"""Point probes of the finite-element fields and the spectrum of a probe signal.

A probe at a fixed point x reports v (P2), p (P1, of the region containing x) and, in a
particle, tau (P2) at every output time; on a moving mesh the containing triangle is
found anew each time.  :func:`spectrum` resamples a signal to a uniform grid, removes its
linear trend (and optionally a smooth transient), applies a Hann window and returns the one-sided amplitude spectrum with
the peak frequency refined by a parabola through the three largest bins.
"""
from __future__ import annotations

import numpy as np

from almansi.fem.elements import p2_values
from almansi.geometry.mesh import Mesh


def locate(mesh: Mesh, points: np.ndarray):
    """Containing triangle and barycentric coordinates of ``points (m, 2)``.

    Returns ``tri (m,)`` (-1 outside the mesh) and ``bary (m, 3)``."""
    v = mesh.vertices[mesh.triangles]                         # (n_t, 3, 2)
    p0, e1, e2 = v[:, 0], v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    tri = np.full(len(points), -1)
    bary = np.zeros((len(points), 3))
    for i, x in enumerate(np.asarray(points, float)):
        d = x - p0
        l1 = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
        l2 = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det
        l0 = 1 - l1 - l2
        inside = np.minimum(np.minimum(l0, l1), l2)
        k = int(np.argmax(inside))
        if inside[k] >= -1e-12:
            tri[i] = k
            bary[i] = l0[k], l1[k], l2[k]
    return tri, bary


def probe(stepper, state, points: np.ndarray) -> dict:
    """v, p and tau at ``points (m, 2)``: arrays ``vx, vy, p, txx, txy, tyy`` of (m,)."""
    mesh = stepper.mesh_at(state)
    prob = stepper.problem
    points = mesh.wrap(points)                                # into the channel's cell
    tri, bary = locate(mesh, points)
    if np.any(tri < 0):
        raise ValueError(f"probe points outside the mesh: {np.asarray(points)[tri < 0].tolist()}")
    phi = p2_values(bary)                                     # (m, 6)
    vel = stepper.nodal_velocity(state.U)[mesh.cells[tri]]    # (m, 6, 2)
    out = dict(vx=np.einsum("mi,mi->m", phi, vel[..., 0]),
               vy=np.einsum("mi,mi->m", phi, vel[..., 1]))
    p = prob.dofs.pressure(state.U)[mesh.p_cells[tri]]        # (m, 3)
    out["p"] = np.einsum("mk,mk->m", bary, p)
    for name in ("txx", "txy", "tyy"):
        out[name] = np.zeros(len(points))
    if prob.solid is not None:
        tau = prob.stress.stress(state.U)
        solid = mesh.region[tri] > 0
        for i in np.flatnonzero(solid):
            pos = np.searchsorted(prob.stress.node, mesh.cells[tri[i]])
            vals = phi[i] @ tau[pos]                          # (3,)
            out["txx"][i], out["txy"][i], out["tyy"][i] = vals
    return out


def spectrum(t: np.ndarray, signal: np.ndarray, n: int | None = None,
             detrend_window: float | None = None):
    """One-sided amplitude spectrum of a (possibly unevenly sampled) signal.

    ``detrend_window`` (time) removes a slow transient first: a cubic Savitzky-Golay
    smooth over that window is subtracted, so oscillations faster than the window stay.
    Returns ``(freq (k,), amplitude (k,), peak_frequency)``."""
    t = np.asarray(t, float)
    s = np.asarray(signal, float)
    n = n or max(64, 4 * len(t))
    tu = np.linspace(t[0], t[-1], n)
    su = np.interp(tu, t, s)
    if detrend_window is not None:
        from scipy.signal import savgol_filter
        w = int(round(detrend_window / (tu[1] - tu[0]))) | 1
        su = su - savgol_filter(su, max(5, w), 3)
    su = su - np.polyval(np.polyfit(tu, su, 1), tu)
    su = su * np.hanning(n)
    amp = np.abs(np.fft.rfft(su)) * 2 / n
    freq = np.fft.rfftfreq(n, tu[1] - tu[0])
    k = int(np.argmax(amp[1:])) + 1
    peak = freq[k]
    if 1 <= k < len(amp) - 1:
        a, b, c = amp[k - 1], amp[k], amp[k + 1]
        denom = a - 2 * b + c
        if denom != 0:
            peak = freq[k] + 0.5 * (a - c) / denom * (freq[1] - freq[0])
    return freq, amp, float(peak)
