"""The exact steady state of a neo-Hookean disc in unbounded shear
(almansi.physics.exact.tank_treading) and the runs that start in it
(``start.shape = "tank_treading"``).

The closed forms are checked against the conditions they were derived from (a steady
outline and a steady B under the tank-treading velocity gradient, no normal strain rate
inside), the rigid limit, and the solver: the confined particle's D moves towards the
exact one as the channel widens (docs/validation.md, "Rheology of one particle", records
the full study at H/d = 8, 16, 32).
"""
import math

import numpy as np
import pytest

from almansi.config import CaseError, load_case
from almansi.geometry.shape import fit_ellipse, polygon_area_centroid
from almansi.physics.exact import tank_treading, tank_treading_rheology
from almansi.simulation import Simulation
from almansi.simulation.initial import node_particles, start_shape
from tiny import tiny_case

CAS = (0.02, 0.2, 0.5, 1.0, 2.0)


def rotation(phi):
    return np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])


@pytest.mark.parametrize("ca", CAS)
def test_the_closed_forms(ca):
    D, phi, B = tank_treading(ca)
    assert D == pytest.approx(ca / math.sqrt(1 + ca * ca), rel=1e-14)
    assert math.cos(2 * phi) == pytest.approx(D, rel=1e-12)
    assert math.sin(2 * phi) == pytest.approx(D / ca, rel=1e-12)
    assert np.linalg.det(B) == pytest.approx(1.0, rel=1e-12)
    k = (1 + D) / (1 - D)                       # a / b
    w, V = np.linalg.eigh(B)
    assert w == pytest.approx([1 / k, k], rel=1e-12)
    major = V[:, 1]
    assert abs(major @ np.array([math.cos(phi), math.sin(phi)])) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("ca", CAS)
def test_the_state_is_steady_under_tank_treading(ca):
    """With L = w [[0, -k], [1/k, 0]] in the ellipse's frame (w = -1/2): the outline's
    velocity is tangential, B's upper-convected rate L B + B L^T vanishes, the strain
    rate has no normal part in the ellipse's frame, and the spin is the far field's plus
    the Eshelby term that gives Jeffery's rigid rotation."""
    D, phi, B = tank_treading(ca)
    k = (1 + D) / (1 - D)
    R = rotation(phi)
    Lp = -0.5 * np.array([[0.0, -k], [1 / k, 0.0]])
    L = R @ Lp @ R.T
    assert np.abs(L @ B + B @ L.T).max() < 1e-12
    a, b = math.sqrt(k), 1 / math.sqrt(k)
    th = np.linspace(0, 2 * np.pi, 17)
    x = np.stack([a * np.cos(th), b * np.sin(th)])          # outline in the ellipse's frame
    normal = np.stack([np.cos(th) / a, np.sin(th) / b])
    assert np.abs(np.sum((Lp @ x) * normal, axis=0)).max() < 1e-12
    # the fluid's side: E_in = E_inf + S E*, W_in = W_inf + Pi E*, E* = E_in - dev(B)/(2 Ca)
    E_inf = R.T @ np.array([[0, 0.5], [0.5, 0]]) @ R
    E_in = 0.5 * (Lp + Lp.T)
    W_in = 0.5 * (Lp[0, 1] - Lp[1, 0])
    Bp = np.diag([k, 1 / k])
    Es = E_in - (Bp - 0.5 * np.trace(Bp) * np.eye(2)) / (2 * ca)
    s_normal, s_shear = 2 * a * b / (a + b) ** 2, (a * a + b * b) / (a + b) ** 2
    assert E_in[0, 0] == pytest.approx(E_inf[0, 0] + s_normal * Es[0, 0], abs=1e-12)
    assert E_in[0, 1] == pytest.approx(E_inf[0, 1] + s_shear * Es[0, 1], abs=1e-12)
    assert W_in == pytest.approx(0.5 + (a - b) / (a + b) * Es[0, 1], abs=1e-12)


def test_the_rheology_closed_forms_and_the_rigid_limit():
    for ca in CAS:
        r = tank_treading_rheology(ca)
        assert r["intrinsic_viscosity"] == pytest.approx(2 * (1 - ca * ca), abs=1e-12)
        assert r["N1_over_phi"] == pytest.approx(8 * ca, rel=1e-12)
        assert tank_treading_rheology(-ca)["intrinsic_viscosity"] == pytest.approx(
            r["intrinsic_viscosity"], abs=1e-12)
    assert tank_treading_rheology(1e-8)["intrinsic_viscosity"] == pytest.approx(2.0, abs=1e-12)
    assert tank_treading_rheology(0.0)["intrinsic_viscosity"] == 2.0


def write(tmp_path, text):
    (tmp_path / "case.toml").write_text(text)
    return load_case(tmp_path / "case.toml")


START = "[start]\nshape = 'tank_treading'\n"
AUTO = dict(start="")


def test_a_tank_treading_start_begins_in_the_exact_state(tmp_path):
    text = tiny_case(0.1, **AUTO) + START
    case = write(tmp_path, text)
    sim = Simulation(case)
    mesh = sim.problem.mesh
    P = mesh.vertices[mesh.surfaces[0]]
    D, phi, B = tank_treading(0.2)
    fit = fit_ellipse(P)                        # of a 24-gon: to about (pi / 24)^2
    assert fit.D == pytest.approx(D, rel=1e-2)
    assert math.radians(fit.phi) == pytest.approx(phi, abs=5e-3)
    assert polygon_area_centroid(P)[0] == pytest.approx(math.pi / 4, rel=2e-2)
    assert abs(P.shape[0] - 24) <= 2
    sd = sim.problem.stress
    tau = sim.state.U[sd.offset:sd.offset + sd.n].reshape(-1, 3)
    Binv = np.linalg.inv(B)                     # almansi: tau = (I - B^-1) / Ca
    inside = node_particles(sim.problem) == 0
    assert inside.all()
    assert tau[:, 0] == pytest.approx((1 - Binv[0, 0]) / 0.2, rel=1e-12)
    assert tau[:, 1] == pytest.approx(-Binv[0, 1] / 0.2, rel=1e-12)
    assert tau[:, 2] == pytest.approx((1 - Binv[1, 1]) / 0.2, rel=1e-12)


def test_from_the_exact_state_the_shape_hardly_changes(tmp_path):
    """Re = 0, H/d = 4: from a circle D grows from 0 to about 0.2 in the first time unit;
    from the tank-treading state it moves only by the confinement's few per cent."""
    text = (tiny_case(1.0, time="tol = 1e-3", output="interval = 0.25\nplots = false\n"
                      "fields_interval = 0.0", start="")
            .replace("Re = 0.125", "Re = 0.0") + START)
    case = write(tmp_path, text)
    sim = Simulation(case)
    D0 = tank_treading(0.2)[0]
    seen = []
    while sim.state.t < 1.0 - 1e-9:
        sim.advance_to(min(1.0, sim.state.t + 0.25))
        seen.append(fit_ellipse(sim.state.X[sim.problem.mesh.surfaces[0]]).D)
    assert max(abs(d / D0 - 1) for d in seen) < 0.12
    assert seen[-1] > D0                          # the walls raise D


def test_what_a_tank_treading_start_refuses(tmp_path):
    base = tiny_case(0.1, **AUTO)
    osc = base.replace("[channel]", "[channel]\nwall_motion = 'oscillatory'\n"
                       "strain_amplitude = 0.1\nfrequency = 1.0").replace("Re = 0.125", "Re = 0.0")
    with pytest.raises(CaseError, match="steady state of steady shear"):
        write(tmp_path, osc + START)
    with pytest.raises(CaseError, match="give one"):
        write(tmp_path, base + START + "from_run = 'elsewhere'\n")


def test_auto_starts_tank_treading_where_it_applies(tmp_path, monkeypatch):
    """The default (auto): tank-treading for steady walls, with the fluid in the developed
    shear (with engine.EQUILIBRATE, the velocity of a Stokes step instead); circles for
    oscillatory walls, for start.from_run and where the ellipses would clash."""
    from almansi.simulation import engine
    case = write(tmp_path, tiny_case(0.1, **AUTO))
    assert case.start.shape == "auto" and case.channel.initial_flow == "rest"
    assert start_shape(case) == ("tank_treading", "the steady state of unbounded shear fits")
    for equilibrate in (False, True):
        monkeypatch.setattr(engine, "EQUILIBRATE", equilibrate)
        sim = Simulation(case)
        mesh, U = sim.problem.mesh, sim.state.U
        ux = U[mesh.vel_dof]
        top = np.isclose(mesh.nodes[:, 1], mesh.H)
        assert ux[top] == pytest.approx(2.0)              # wall speed 1, H = 4
        off = np.abs(ux - (mesh.nodes[:, 1] - 0.5 * mesh.H)).max()
        assert (off > 0.05) if equilibrate else (off < 1e-14)
    osc = tiny_case(0.1, **AUTO).replace("[channel]", "[channel]\nwall_motion = 'oscillatory'\n"
                                 "strain_amplitude = 0.1\nfrequency = 1.0").replace(
        "Re = 0.125", "Re = 0.0")
    assert start_shape(write(tmp_path, osc))[0] == "circle"
    cont = tiny_case(0.1, **AUTO) + "[start]\nfrom_run = 'elsewhere'\n"
    assert start_shape(write(tmp_path, cont)) == ("circle", "the state of start.from_run")
    clash = (tiny_case(0.1, **AUTO).replace("Ca = 0.2", "Ca = 2.0").replace(
        "center = [4.0, 2.0]", "center = [3.0, 2.0]") + "[[particles]]\ncenter = [5.0, 2.47]\n")
    shape, why = start_shape(write(tmp_path, clash))
    assert shape == "circle" and "particles[0] and particles[1] overlap" in why


def test_ellipses_that_overlap_are_refused(tmp_path):
    """At Ca = 2 the ellipse is 4.1 diameters long, 0.24 thick, at 13.3 degrees, and
    exactly as tall as the circle (B_yy = 1 in the steady state): two circles a diameter
    apart fit, their ellipses, one along the other's axis, do not."""
    assert tank_treading(2.0)[2][1, 1] == pytest.approx(1.0, rel=1e-12)
    text = (tiny_case(0.1, **AUTO).replace("Ca = 0.2", "Ca = 2.0").replace(
        "center = [4.0, 2.0]", "center = [3.0, 2.0]") + "[[particles]]\ncenter = [5.0, 2.47]\n"
        + START)
    case = write(tmp_path, text)
    with pytest.raises(CaseError, match="ellipses of particles\\[0\\] and particles\\[1\\]"):
        Simulation(case)


@pytest.mark.slow
def test_the_tank_treading_start_leaves_a_smaller_memory_error(tmp_path):
    """Re = 0, 64 surface nodes, Ca = 0.2 to t = 30: the lasting oscillation of D (the
    solid's memory error) from the tank-treading start against that from a circle,
    measured 1.55e-4 against 4.01e-4 (docs/data/tank_treading_start.json); the mean D
    the same to the memory error's share (measured 1.0e-4 apart)."""
    from tools.studies.tank_treading_start import one
    circle = one("circle:64:0", str(tmp_path))
    treading = one("tank_treading:64:0", str(tmp_path))
    assert circle["status"] == treading["status"] == "completed"
    assert treading["amplitude"] < 0.5 * circle["amplitude"]
    assert treading["D"] == pytest.approx(circle["D"], rel=2e-4)
