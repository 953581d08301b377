"""The stresses of one state: wall tractions, particle stresslets and the suspension stress.

Units are the channel's: fluid viscosity mu = 1 (region 0 of
:class:`~almansi.physics.problem.FlowProblem`), density rho = Re (the momentum equation
is Re (du/dt + u . grad u) = div sigma).  Every quantity is a mean stress over the
period L, or over the channel's area A = H L.

Wall stresses (``wall_*``)
    From the discrete momentum residual at the wall velocity DOFs, assembled as the step
    assembles it but without the Dirichlet rows: R_i = int sigma : grad phi_i (+ the
    inertia terms Re (a0 u + h + (u - u_m) . grad u) phi_i of the step that produced the
    state when Re > 0, + the body force) is the reaction int_wall (sigma n) phi_i, and
    the basis functions of one wall sum to 1 on it, so the sum of R over a wall's DOFs
    is the force the wall transmits to the fluid.  Signs: ``wall_shear_top`` = F_x(top)
    / L and ``wall_shear_bottom`` = -F_x(bottom) / L, both the shear stress sigma_xy at
    the wall, +1 in plane Couette flow of viscosity 1 at shear rate 1 (the fluid drags
    the top wall with -1 per length: the wall pulls it with +1);
    ``wall_normal_top`` = F_y(top) / L + P_f and ``wall_normal_bottom`` = -F_y(bottom)
    / L + P_f, the normal stress sigma_yy at the wall relative to P_f (below).

Pressure reference P_f
    The pressure is defined only up to a constant; every isotropic pressure part here
    is measured from the area mean of the pressure over the fluid, P_f (Batchelor's
    convention: the suspension stress is -P_f I plus the extra stress below, and only
    the extra stress is reported).

Stresslet of particle k (``p{k}_Sxx``, ``p{k}_Sxy``, ``p{k}_Syy``)
    S_k = int_{particle k} (sigma - 2 mu E) dA, mu the fluid's viscosity.  In an elastic
    solid sigma = -(p - P_f) I + dev(tau) + 2 mu_k E (the momentum equation takes the
    deviator of the solid's stress tau, kernels/solid.py; tau is stored in units of
    mu gamma, Ca multiplies only its rate; mu_k the solid's viscosity,
    ``flow.viscosity_ratio``, 0 by default), so sigma - 2 mu E = -(p - P_f) I +
    dev(tau) + 2 (mu_k - mu) E; in a fluid particle of viscosity mu_k the same without
    tau.  Integrated with the degree-5 rule of the problem, isoparametric on curved
    surfaces.

Suspension stress (``sigma_xx``, ``sigma_xy``, ``sigma_yy``)
    Sigma = 2 mu <E> + (1/A) sum_k S_k - Re <u' u'>, with <.> the mean over the whole
    channel, u' = u - U_c(y) the velocity less the linear Couette profile between the
    walls' velocities, and <2 E> integrated over the channel (it equals gammadot e_xy
    to round-off: the walls do not let fluid through and the channel is periodic).  With
    the fluid's pressure left out (P_f above), sigma_xx and sigma_yy hold the particles'
    isotropic contribution and the normal Reynolds stresses; N1 = sigma_xx - sigma_yy is
    independent of any pressure level.

``eta_eff`` = sigma_xy / (mu gammadot), with gammadot the wall motion's nominal shear
rate (``channel.wall_speed``, also after the walls stopped, where eta_eff then records the
stress relaxing; for oscillatory walls the amplitude gamma0 omega of the rate), so that a
run's outputs hold no NaN; ``intrinsic_viscosity`` = (eta_eff - 1) / phi with phi the
particles' area fraction (their areas on the mesh over A).

At Re = 0 the test function y e_x lies in the P2 space, so the discrete equations give
wall_shear_top = wall_shear_bottom = sigma_xy and wall_normal_top = sigma_yy up to the
residual left in the interior equations on the state's geometry (the Newton tolerance,
and the step's predicted geometry, which differs from the state's by the extrapolation
error of the vertices).
"""
from __future__ import annotations

import numpy as np

from almansi.fem.elements import p2_dbary, p2_values
from almansi.fem.quadrature import BARY5, W5
from almansi.physics.kernels.flow import assemble_flow

_PHI = p2_values(BARY5)                    # (n_q, 6)
_DPHI = p2_dbary(BARY5)                    # (n_q, 6, 3)
# derivatives along the reference coordinates (s, t) = (l_1, l_2)
_DS = _DPHI[:, :, 1] - _DPHI[:, :, 0]      # (n_q, 6)
_DT = _DPHI[:, :, 2] - _DPHI[:, :, 0]

#: the wall columns, in order (every case)
WALL_COLUMNS = ("wall_shear_top", "wall_shear_bottom", "wall_normal_top",
                "wall_normal_bottom", "wall_shear_stress")
#: a particle's stresslet columns, as ``p{k}_<name>``
STRESSLET_COLUMNS = ("Sxx", "Sxy", "Syy")
#: the suspension's columns, in order (``intrinsic_viscosity`` only with particles)
BULK_COLUMNS = ("sigma_xx", "sigma_xy", "sigma_yy", "eta_eff", "intrinsic_viscosity", "N1")


def rheology_columns(n_particles: int) -> list[str]:
    """The rheology columns of a time series with ``n_particles`` particles, in order."""
    cols = list(WALL_COLUMNS)
    cols += [f"p{k}_{c}" for k in range(n_particles) for c in STRESSLET_COLUMNS]
    cols += [c for c in BULK_COLUMNS if n_particles or c != "intrinsic_viscosity"]
    return cols


def _quadrature(nodes_e: np.ndarray):
    """Area weights ``(n, n_q)`` and P2 gradients ``(n, n_q, 6, 2)`` at the degree-5 points
    of triangles with P2 node coordinates ``nodes_e (n, 6, 2)`` (isoparametric: exact for
    straight triangles, whose midpoints are their edge centres)."""
    xs = np.einsum("qi,ti->tq", _DS, nodes_e[..., 0])
    xt = np.einsum("qi,ti->tq", _DT, nodes_e[..., 0])
    ys = np.einsum("qi,ti->tq", _DS, nodes_e[..., 1])
    yt = np.einsum("qi,ti->tq", _DT, nodes_e[..., 1])
    det = xs * yt - xt * ys
    gx = (yt[..., None] * _DS - ys[..., None] * _DT) / det[..., None]
    gy = (xs[..., None] * _DT - xt[..., None] * _DS) / det[..., None]
    return 0.5 * det * W5, np.stack([gx, gy], axis=-1)


class _Fields:
    """Velocity, its gradient and the pressure at the quadrature points of every
    triangle of a problem on geometry ``vertices``."""

    def __init__(self, problem, U, vertices):
        m = problem.mesh
        nodes = m.with_vertices(vertices).nodes if vertices is not m.vertices else m.nodes
        self.dA, grad = _quadrature(nodes[m.cells])
        ed = problem.dofs.edofs
        ue = np.stack([U[ed[:, :6]], U[ed[:, 6:12]]], axis=-1)         # (n_t, 6, 2)
        self.u = np.einsum("qi,tic->tqc", _PHI, ue)                     # (n_t, n_q, 2)
        self.G = np.einsum("tqid,tic->tqcd", grad, ue)                  # [.., c, d] = du_c/dx_d
        self.p = np.einsum("qk,tk->tq", BARY5, U[ed[:, 12:15]])
        self.y = np.einsum("qi,ti->tq", _PHI, nodes[m.cells][..., 1])


def wall_forces(problem, U, t, vertices=None, a0=0.0, hist=None, mesh_velocity=None):
    """Force each wall transmits to the fluid, from the momentum residual at its DOFs.

    Parameters
    ----------
    problem : FlowProblem
    U : (N,) unknowns of the state.
    t : time of the state (of the body force).
    vertices : (n_v, 2) geometry (default: the problem's mesh).
    a0, hist, mesh_velocity : the time-discretisation of the step that produced the state
        (``du/dt ~ a0 U + hist``, see :meth:`FlowProblem.assemble`); used when Re > 0.

    Returns
    -------
    dict
        ``top`` and ``bottom``: ``(F_x, F_y)`` = the sums of the x and y momentum residuals
        over the wall's DOFs.
    """
    m = problem.mesh
    verts = m.vertices if vertices is None else vertices
    inertia = problem.Re > 0
    nv = m.n_vel
    top = np.unique(m.vel_dof[m.wall_top])
    bottom = np.unique(m.vel_dof[m.wall_bottom])
    on_wall = np.zeros(nv, dtype=bool)
    on_wall[top] = on_wall[bottom] = True
    tris = np.flatnonzero(on_wall[m.vel_dof[m.cells]].any(axis=1))
    bulge = problem.element_bulges(verts)
    if bulge.shape[0]:
        bulge = np.ascontiguousarray(bulge[tris])
    fq = problem.force_at_quadrature(t)
    if fq.shape[0]:
        fq = np.ascontiguousarray(fq[tris])
    zeros = np.zeros(problem.n)
    R = np.zeros(problem.n)
    assemble_flow(np.ascontiguousarray(verts, dtype=np.float64),
                  np.ascontiguousarray(m.triangles[tris]), bulge,
                  np.ascontiguousarray(problem.dofs.edofs[tris]),
                  np.ascontiguousarray(problem.mu[tris]), U,
                  zeros if hist is None or not inertia else hist,
                  zeros if mesh_velocity is None or not inertia else mesh_velocity,
                  fq, problem.Re, float(a0) if inertia else 0.0, inertia,
                  BARY5, W5, _PHI, _DPHI, np.zeros((tris.size, 15, 15), dtype=np.int32),
                  np.zeros(0), R, False)
    return {"top": (float(R[top].sum()), float(R[nv + top].sum())),
            "bottom": (float(R[bottom].sum()), float(R[nv + bottom].sum()))}


def wall_velocities(problem, U) -> tuple[float, float]:
    """Mean x velocity of the bottom and of the top wall in ``U``."""
    m = problem.mesh
    return (float(np.mean(U[m.vel_dof[m.wall_bottom]])),
            float(np.mean(U[m.vel_dof[m.wall_top]])))


def state_stresses(problem, U, t, vertices=None, a0=0.0, hist=None, mesh_velocity=None,
                   areas=None, shear_rate=None) -> dict:
    """Every rheology column of one state (module docstring), as plain floats.

    Parameters
    ----------
    problem : FlowProblem
    U : (N,) unknowns of the state.
    t : its time.
    vertices : (n_v, 2) its geometry (default: the problem's mesh).
    a0, hist, mesh_velocity : the step that produced it (:func:`wall_forces`).
    areas : sequence of float, optional
        The particles' areas (default: the areas of their triangles here).
    shear_rate : float, optional
        The shear rate ``eta_eff`` is measured against: the wall motion's nominal rate
        (steady, and before a stop: the walls' rate; oscillatory: the amplitude
        gamma0 omega), so that it stays finite when the walls stand still.  Default:
        the walls' rate in this state (NaN when it is 0).

    Returns
    -------
    dict
        Keyed by :func:`rheology_columns` of the mesh's particle count.
    """
    m = problem.mesh
    verts = m.vertices if vertices is None else vertices
    L, H = m.L, m.H
    A = L * H
    fluid = m.region == 0
    mu = float(problem.mu[fluid][0]) if fluid.any() else 1.0
    f = _Fields(problem, U, verts)
    E = 0.5 * (f.G + np.swapaxes(f.G, -1, -2))                          # (n_t, n_q, 2, 2)
    p_ref = float(np.sum(f.dA[fluid] * f.p[fluid]) / np.sum(f.dA[fluid]))
    out = {}
    forces = wall_forces(problem, U, t, verts, a0, hist, mesh_velocity)
    (fx_t, fy_t), (fx_b, fy_b) = forces["top"], forces["bottom"]
    out["wall_shear_top"] = fx_t / L
    out["wall_shear_bottom"] = -fx_b / L
    out["wall_normal_top"] = fy_t / L + p_ref
    out["wall_normal_bottom"] = -fy_b / L + p_ref
    out["wall_shear_stress"] = 0.5 * (out["wall_shear_top"] + out["wall_shear_bottom"])
    # the particles' extra stress, -(p - P_f) I + dev(tau) + 2 (mu_T - mu) E, per point
    extra = 2.0 * (problem.mu - mu)[:, None, None, None] * E
    extra[..., 0, 0] -= f.p - p_ref
    extra[..., 1, 1] -= f.p - p_ref
    if problem.solid is not None:
        st = problem.stress
        te = U[st.sdofs[:, 12:]].reshape(-1, 3, 6)                      # (n_s, 3, 6)
        tq = np.einsum("qi,tai->tqa", _PHI, te)                         # (n_s, n_q, 3)
        half = 0.5 * (tq[..., 0] - tq[..., 2])
        extra[st.tris, :, 0, 0] += half
        extra[st.tris, :, 1, 1] -= half
        extra[st.tris, :, 0, 1] += tq[..., 1]
        extra[st.tris, :, 1, 0] += tq[..., 1]
    S = np.zeros((m.n_particles, 2, 2))
    for k in range(m.n_particles):
        sel = m.region == k + 1
        S[k] = np.einsum("tq,tqab->ab", f.dA[sel], extra[sel])
        out[f"p{k}_Sxx"], out[f"p{k}_Sxy"], out[f"p{k}_Syy"] = S[k, 0, 0], S[k, 0, 1], S[k, 1, 1]
    u_b, u_t = wall_velocities(problem, U)
    gdot = (u_t - u_b) / H
    up = f.u.copy()
    up[..., 0] -= u_b + gdot * f.y
    reynolds = -problem.Re * np.einsum("tq,tqa,tqb->ab", f.dA, up, up) / A
    strain = 2.0 * mu * np.einsum("tq,tqab->ab", f.dA, E) / A
    sigma = strain + S.sum(axis=0) / A + reynolds
    out["sigma_xx"], out["sigma_xy"], out["sigma_yy"] = sigma[0, 0], sigma[0, 1], sigma[1, 1]
    rate = gdot if shear_rate is None else shear_rate
    out["eta_eff"] = sigma[0, 1] / (mu * rate) if rate != 0 else float("nan")
    if m.n_particles:
        if areas is None:
            areas = [np.sum(f.dA[m.region == k + 1]) for k in range(m.n_particles)]
        phi = float(np.sum(areas)) / A
        out["intrinsic_viscosity"] = (out["eta_eff"] - 1.0) / phi
    out["N1"] = sigma[0, 0] - sigma[1, 1]
    return {c: float(out[c]) for c in rheology_columns(m.n_particles)}
