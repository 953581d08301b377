"""One elastic particle in shear at test resolution (48 surface nodes, H = 8, L = 16).

The full-resolution study is tools/validate/validate_single.py (docs/validation.md); here the
same claims are checked on a coarse mesh with bounds that the coarse mesh must meet.
"""
import numpy as np
import pytest

from almansi.geometry.ale import vertex_normals
from almansi.config import case_from_dict
from almansi.simulation import Simulation


def _case(Ca=0.2, Re=0.125, t_end=6.0, law="almansi", **extra):
    d = dict(flow=dict(Re=Re, Ca=Ca, law=law), channel=dict(H=8.0, L=16.0),
             particles=[dict(center=[8.0, 4.0])],
             mesh=dict(surface_nodes=48, far_size=0.5, grading=0.3),
             time=dict(t_end=t_end, dt=0.01, tol=1e-3), solver=dict(newton_tol=1e-6),
             start=dict(shape="circle"))     # the start-up from rest is what these test
    for k, v in extra.items():
        d[k].update(v)
    return case_from_dict(d)


def _run(case, sample=0.25):
    sim = Simulation(case)
    rows = []
    for t in np.arange(sample, case.time.t_end + 1e-9, sample):
        sim.advance_to(float(t))
        if case.channel.stop_time is not None and abs(t - case.channel.stop_time) < 1e-9:
            sim.restart_history()
        rows.append(sim.row(0.0))
    return sim, {k: np.array([r[k] for r in rows]) for k in rows[0]}


@pytest.fixture(scope="module")
def ca02():
    return _run(_case())


def test_steady_ellipse_with_tank_treading(ca02):
    sim, s = ca02
    late = s["time"] >= 4.0
    D = s["p0_D"][late]
    print(f"\nCa = 0.2: D = {D.mean():.4f} (+- {np.ptp(D) / 2:.4f}), "
          f"phi = {s['p0_phi'][late].mean():.2f}")
    assert 0.18 < D.mean() < 0.23                       # D ~ Ca
    assert np.ptp(D) < 0.1 * D.mean()                   # settled
    assert 35.0 < s["p0_phi"][late].mean() < 43.0
    # tank-treading: the surface material moves along the surface
    mesh = sim.stepper.mesh_at(sim.state)
    srf = mesh.surfaces[0]
    v = sim.stepper.nodal_velocity(sim.state.U)[srf] - [s["p0_u"][-1], s["p0_v"][-1]]
    n = vertex_normals(mesh.vertices[srf])
    un = np.abs(np.sum(v * n, 1))
    ut = np.abs(v[:, 0] * -n[:, 1] + v[:, 1] * n[:, 0])
    assert ut.mean() > 0.1                              # it really rotates
    assert un.max() < 0.05 * ut.mean()
    # the particle stays at the centre of the channel
    assert abs(s["p0_y"][-1] - 4.0) < 1e-3 and abs(s["p0_v"][-1]) < 1e-3


def test_area_is_conserved(ca02):
    _, s = ca02
    err = np.abs(s["p0_area_error"]).max()
    print(f"\nmax |1 - A/A0| = {err:.2e}")
    assert err < 1e-3


@pytest.mark.slow
def test_small_ca_is_linear_and_monotone():
    _, s = _run(_case(Ca=0.05, t_end=4.0))
    D = s["p0_D"]
    late = s["time"] >= 3.0
    print(f"\nCa = 0.05: D/Ca = {D[late].mean() / 0.05:.3f}, phi = {s['p0_phi'][late].mean():.2f}")
    assert abs(D[late].mean() / 0.05 - 1) < 0.1
    assert 42.0 < s["p0_phi"][late].mean() < 46.0
    k = int(np.argmax(D))
    assert np.all(np.diff(D[:k + 1]) > -1e-5)          # D(t) rises monotonically


@pytest.mark.slow
def test_recovery_after_the_walls_stop():
    case = _case(t_end=10.0, channel=dict(stop_time=5.0))
    sim, s = _run(case)
    mesh = sim.stepper.mesh_at(sim.state)
    P = mesh.vertices[mesh.surfaces[0]]
    r = np.linalg.norm(P - P.mean(0), axis=1)
    rmax = np.abs(r / 0.5 - 1).max()
    print(f"\nrecovery: D {s['p0_D'][s['time'] == 5.0][0]:.4f} -> {s['p0_D'][-1]:.5f}; "
          f"max |r/r0 - 1| = {rmax:.2%}")
    assert s["p0_D"][s["time"] == 5.0][0] > 0.15
    assert s["p0_D"][-1] < 0.01
    assert rmax < 0.02


@pytest.mark.slow
def test_stokes_limit_takes_larger_steps():
    _, s0 = _run(_case(Re=0.0, t_end=3.0))
    _, s1 = _run(_case(Re=0.125, t_end=3.0))
    print(f"\nsteps to t = 3: Re = 0: {s0['step'][-1]:.0f}, Re = 0.125: {s1['step'][-1]:.0f}; "
          f"D {s0['p0_D'][-1]:.4f} vs {s1['p0_D'][-1]:.4f}")
    assert s0["step"][-1] < s1["step"][-1]
    assert abs(s0["p0_D"][-1] - s1["p0_D"][-1]) < 0.05 * s1["p0_D"][-1]


@pytest.mark.slow
def test_stokes_limit_keeps_the_solid_memory():
    """At Re = 0 the velocity is algebraic, but the stress is the solid's memory of its
    circle and must be error-controlled: a start-up in steps too large for it leaves a
    particle whose rest shape is no longer round (D = 4e-3 after the walls stop, with
    the shape alone controlled; a lasting oscillation of D while they run)."""
    case = _case(Re=0.0, t_end=8.0, channel=dict(stop_time=3.0))
    _, s = _run(case)
    print(f"\nRe = 0 recovery: D {s['p0_D'][s['time'] == 3.0][0]:.4f} -> {s['p0_D'][-1]:.5f}")
    assert s["p0_D"][s["time"] == 3.0][0] > 0.15
    assert s["p0_D"][-1] < 1.5e-3


@pytest.mark.slow
def test_almansi_and_neo_hookean_give_the_same_solid():
    """In 2D with det B = 1, Cayley-Hamilton gives B^-1 = tr(B) I - B, so
    I - B^-1 = (B - I) - (tr B - 2) I: the two laws differ by an isotropic stress only,
    which an incompressible solid cannot feel.  The momentum equation takes dev(tau), so
    shape, velocity, pressure and the deviatoric stress must agree, while the isotropic
    parts differ by (tr B - 2) / Ca >= 0."""
    from almansi.physics.probes import probe
    runs = {}
    for name in ("almansi", "neo_hookean"):
        sim, s = _run(_case(Ca=0.3, t_end=3.0, law=name))
        runs[name] = (s, probe(sim.stepper, sim.state, np.array([[8.1, 4.1], [7.9, 3.8]])))
    (sa, pa), (sn, pn) = runs["almansi"], runs["neo_hookean"]
    print(f"\nCa = 0.3: D almansi {sa['p0_D'][-1]:.5f}, neo_hookean {sn['p0_D'][-1]:.5f}")
    assert abs(sa["p0_D"][-1] - sn["p0_D"][-1]) < 0.01 * sa["p0_D"][-1]
    assert np.allclose(pa["txy"], pn["txy"], rtol=0.02, atol=0.01)
    assert np.allclose(pa["txx"] - pa["tyy"], pn["txx"] - pn["tyy"], rtol=0.02, atol=0.01)
    assert np.allclose(pa["p"], pn["p"], rtol=0.02, atol=0.01)
    iso = 0.5 * ((pn["txx"] + pn["tyy"]) - (pa["txx"] + pa["tyy"]))     # (tr B - 2) / Ca
    assert np.all(iso > 0.05)


@pytest.mark.slow
def test_a_remesh_mid_run_does_not_disturb_the_particle():
    case = _case(t_end=3.0)
    ref, s_ref = _run(case)
    sim = Simulation(case)
    sim.advance_to(1.5)
    tri_before = sim.problem.mesh.n_triangles
    X_surface = sim.state.X[sim.problem.mesh.surfaces[0]].copy()
    D_before = sim.row(0.0)["p0_D"]
    sim.remesh_now()
    assert sim.remeshes == 1
    # the surface is kept exactly, so the shape diagnostics do not jump
    assert np.array_equal(sim.state.X[sim.problem.mesh.surfaces[0]], X_surface)
    assert sim.row(0.0)["p0_D"] == D_before
    sim.advance_to(3.0)
    D, D_ref = sim.row(0.0)["p0_D"], s_ref["p0_D"][-1]
    print(f"\nremesh at t = 1.5 ({tri_before} -> {sim.problem.mesh.n_triangles} triangles): "
          f"D(3) = {D:.5f} vs {D_ref:.5f} without")
    assert abs(D - D_ref) < 0.01 * D_ref
    assert abs(sim.row(0.0)["p0_area_error"]) < 1e-3


@pytest.mark.slow
def test_stiff_particle_surface_stress_and_pressure():
    """Ca = 0.004 (the paper's Table 1): a nearly rigid, freely rotating particle.  On the
    solid side of the surface tau_xx + tau_yy ~ 0 and tau_xy ~ 2; the fluid pressure on
    the surface follows -2 sin(2 theta) (Bretherton's freely rotating cylinder)."""
    from almansi.physics.diagnostics import surface_profiles
    d = dict(mesh=dict(surface_nodes=64, far_size=0.5, grading=0.3))
    case = _case(Ca=0.004, t_end=2.0, **d)
    sim, s = _run(case, sample=0.5)
    prof = surface_profiles(sim.stepper.mesh_at(sim.state), sim.stepper, sim.state.U)
    trace = prof["tau_xx"] + prof["tau_yy"]
    p_err = np.abs(prof["p_fluid"] + 2 * np.sin(2 * prof["theta"])).max()
    print(f"\nCa = 0.004: max |tau_xx + tau_yy| {np.abs(trace).max():.4f}, mean tau_xy "
          f"{prof['tau_xy'].mean():.4f}, max |p + 2 sin 2theta| {p_err:.4f}, D {s['p0_D'][-1]:.5f}")
    assert np.abs(trace).max() < 0.03
    assert abs(prof["tau_xy"].mean() / 2 - 1) < 0.1          # 64 nodes; 150 in tools/
    assert p_err < 0.15
    assert abs(s["p0_phi"][-1] - 45) < 2.0                  # D ~ 0.005: phi is coarse here


@pytest.mark.slow
def test_elastic_waves_in_the_transient():
    """Re = 0.125, Ca = 0.2: a probe near the centre oscillates at about c / (2 b)."""
    from almansi.physics.probes import probe, spectrum
    d = dict(mesh=dict(surface_nodes=64, far_size=0.5, grading=0.3),
             time=dict(dt=0.002, dt_max=0.005))
    case = _case(t_end=1.0, **d)
    sim = Simulation(case)
    t, v, b = [], [], []
    for tk in np.arange(0.005, 1.0 + 1e-9, 0.005):
        sim.advance_to(float(tk))
        t.append(tk)
        v.append(probe(sim.stepper, sim.state, np.array([[8.05, 4.05]]))["vy"][0])
        b.append(sim.row(0.0)["p0_b"])
    t, v, b = map(np.array, (t, v, b))
    sel = t >= 0.1
    _, _, f = spectrum(t[sel], v[sel], detrend_window=0.2)
    c = 1 / np.sqrt(0.125 * 0.2)
    f_theory = c / (2 * b[sel].mean())
    print(f"\nwave frequency {f:.2f}, c/(2b) = {f_theory:.2f}")
    assert abs(f / f_theory - 1) < 0.15


@pytest.mark.slow
def test_implicit_and_predicted_geometry_agree():
    """The mesh position inside Newton (implicit) and the extrapolated geometry
    (predicted, default) are two second-order treatments of the same step."""
    _, a = _run(_case(t_end=2.0))
    _, b = _run(_case(t_end=2.0, solver=dict(geometry="implicit", newton_max_iter=40)))
    print(f"\nD(2): predicted {a['p0_D'][-1]:.5f}, implicit {b['p0_D'][-1]:.5f}")
    assert abs(a["p0_D"][-1] - b["p0_D"][-1]) < 0.005 * a["p0_D"][-1]
    assert abs(b["p0_area_error"][-1]) < 1e-3


@pytest.mark.slow
def test_large_deformation_stays_bounded():
    """Ca = 0.5 (D ~ 0.47): the surface material at the tips is compressed to a stretch of
    ~0.6; with chord normals and without the stress jump penalty the run blew up near the
    tips at t = 2.3 on this mesh (docs/notes/2026-12-14-large-deformation.md).  Now it settles: the stress
    stays a valid Almansi strain (B^-1 = I - Ca tau positive definite, det B ~ 1; the
    drift of det B is a discretization error, 0.15 at 48 nodes, 0.01 at 150)."""
    sim, s = _run(_case(Ca=0.5, t_end=8.0))
    late = s["time"] >= 5.0
    D = s["p0_D"][late]
    tau = sim.problem.stress.stress(sim.state.U)
    bxx, bxy, byy = 1 - 0.5 * tau[:, 0], -0.5 * tau[:, 1], 1 - 0.5 * tau[:, 2]
    det = bxx * byy - bxy ** 2
    lam = 0.5 * (bxx + byy) - np.sqrt(0.25 * (bxx - byy) ** 2 + bxy ** 2)
    print(f"\nCa = 0.5: D = {D.mean():.4f} (+- {np.ptp(D) / 2:.4f}), phi = "
          f"{s['p0_phi'][late].mean():.2f}, max |det B - 1| = {np.abs(det - 1).max():.3f}, "
          f"min eig B^-1 = {lam.min():.3f}")
    assert 0.43 < D.mean() < 0.50
    assert np.ptp(D) < 0.04 * D.mean()
    assert np.abs(det - 1).max() < 0.25 and lam.min() > 0.25
    assert np.abs(s["p0_area_error"]).max() < 2e-3
