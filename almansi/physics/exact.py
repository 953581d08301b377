"""Exact solutions: plane Couette flow in the channel 0 < y < H (walls at -/+ sH/2), and
the steady tank-treading state of a neo-Hookean disc in unbounded shear
(:func:`tank_treading`, :func:`tank_treading_rheology`).

Couette, steady:   u = s (y - H/2).
Couette, start-up from rest (walls started impulsively at t = 0), Re u_t = u_yy:

    u(y, t) = s (y - H/2) + sum_{n even} (2 s H / (n pi)) sin(n pi y / H)
                                         exp(-n^2 pi^2 t / (Re H^2)).
"""
from __future__ import annotations

import numpy as np


def steady(y, H: float, s: float = 1.0):
    return s * (np.asarray(y, float) - 0.5 * H)


def startup(y, t: float, H: float, Re: float, s: float = 1.0, n_terms: int = 4000):
    """Start-up Couette velocity u(y, t); the steady profile when Re = 0 or t large."""
    y = np.asarray(y, float)
    u = steady(y, H, s)
    if Re == 0:
        return u
    if t <= 0:
        return np.zeros_like(y)
    n = np.arange(2, 2 * n_terms + 1, 2, dtype=float)
    decay = np.exp(-(n * np.pi) ** 2 * t / (Re * H * H))
    keep = decay > 1e-17
    n, decay = n[keep], decay[keep]
    if n.size == 0:
        return u
    modes = np.sin(np.multiply.outer(y, n) * np.pi / H)            # (.., n_modes)
    return u + modes @ (2 * s * H / (n * np.pi) * decay)


def tank_treading(ca_shear: float):
    """The exact steady state of one incompressible neo-Hookean disc in unbounded shear.

    A disc of radius r, shear modulus G, in a fluid of viscosity mu sheared at the rate
    s, with ``ca_shear`` = mu s / G (the case's Ca times the wall speed).  The steady
    state is homogeneous inside: an ellipse of the disc's area, semi-axes
    a = r sqrt(k), b = r / sqrt(k), its major axis at phi from the x axis, B uniform,
    B = R(phi) diag(k, 1/k) R(phi)^T, and the material tank-treading in it with the
    velocity gradient (in the ellipse's frame) L = w [[0, -k], [1/k, 0]], which keeps
    both the outline and B steady (L B + B L^T = 0).  The fluid outside is matched by
    Eshelby's equivalent inclusion for an incompressible plane matrix: with the
    eigen-rate E* = E_in - G dev(B) / (2 mu), the strain rate inside is
    E_in = E_inf + S E* and the spin W_in = W_inf + Pi E*, where for the ellipse (in its
    frame) S maps the normal part by 2ab/(a+b)^2 and the shear part by
    (a^2+b^2)/(a+b)^2, and Pi_1212 = (a-b)/(2(a+b)) (the value that gives Jeffery's
    rotation of a rigid ellipse).  The three conditions (no normal strain rate inside,
    the shear and the spin of the tank-treading L) give

        D = (a - b)/(a + b) = Ca / sqrt(1 + Ca^2),   cos(2 phi) = D,   w = -s/2,

    so sin(2 phi) = D / Ca: D -> Ca and phi -> 45 degrees as Ca -> 0, D -> 1 and
    phi -> 0 as Ca grows, smooth at every Ca.  B_yy = 1 exactly, as in an affine simple
    shear: the ellipse is as tall as the circle.  (In 2-D with det B = 1, the almansi law's
    I - B^-1 is B - I plus an isotropic tensor, so this holds for both laws.)

    Parameters
    ----------
    ca_shear : float
        mu s / G, signed with the shear rate s (negative: the mirror image).

    Returns
    -------
    D : float
    phi : float
        Angle of the major axis from the x axis, radians (of the sign of ``ca_shear``).
    B : ndarray (2, 2)
        The left Cauchy-Green tensor inside.
    """
    c = float(ca_shear)
    D = abs(c) / np.sqrt(1.0 + c * c)
    phi = np.copysign(0.5 * np.arccos(D), c) if c != 0 else 0.25 * np.pi
    k = (1.0 + D) / (1.0 - D)
    R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    B = R @ np.diag([k, 1.0 / k]) @ R.T
    return float(D), float(phi), B



def tank_treading_rheology(ca_shear: float) -> dict:
    """The stresslet of :func:`tank_treading`'s particle, per unit particle area and
    unit mu s: the intrinsic viscosity and first normal stress difference of a dilute
    suspension of such discs in unbounded shear.

    Inside, the deviatoric stress is G dev(B) and the fluid's share 2 mu E_in is taken
    out (the stresslet of a homogeneous inclusion is its area times G dev(B) - 2 mu E_in).
    With q = (k - 1/k) / 2 = 2 D / (1 - D^2) = 2 Ca sqrt(1 + Ca^2), in the ellipse's frame
    S / A = q (G diag(1, -1) - [[0, 1], [1, 0]]), and turned by phi to the channel's:

        [eta] = S_xy / (A mu s) = 2 (1 - Ca^2),      N1 / phi = (S_xx - S_yy) / A = 8 Ca.

    As Ca -> 0, [eta] -> 2, the 2-D rigid disc.  The shear part falls through zero at
    Ca = 1 and is negative beyond: the tank-treading particle, inclined towards the flow,
    carries less shear stress than the fluid it replaces.

    Returns
    -------
    dict
        ``intrinsic_viscosity``, ``N1_over_phi`` (per unit mu s), ``D``, ``phi`` (radians).
    """
    c = abs(float(ca_shear))                      # the mirror image has the same values
    D, phi, B = tank_treading(c)
    if c == 0:                                    # rigid: the stresslet of the disc
        return {"intrinsic_viscosity": 2.0, "N1_over_phi": 0.0, "D": D, "phi": phi}
    q = 2.0 * D / (1.0 - D * D)                  # (k - 1/k) / 2, free of cancellation
    R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    S = R @ (q * np.array([[1.0 / c, -1.0], [-1.0, -1.0 / c]])) @ R.T   # G dev B - 2 mu E_in
    return {"intrinsic_viscosity": float(S[0, 1]), "N1_over_phi": float(S[0, 0] - S[1, 1]),
            "D": D, "phi": phi}
