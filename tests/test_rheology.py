"""Rheology: wall stresses from the momentum residual, particle stresslets, the suspension
stress, and time averages with correlation-aware error bars
(almansi/physics/rheology.py, almansi/io/rheology.py)."""
import json
import math

import numpy as np
import pytest

import builders
from almansi.config import case_from_dict
from almansi.io.rheology import batch_means_error, mser_start, rheology_averages
from almansi.physics.problem import FlowProblem
from almansi.physics.rheology import rheology_columns, state_stresses
from almansi.simulation import Simulation

THREE = [{"center": [1.5, 2.2]}, {"center": [4.0, 1.4]}, {"center": [6.4, 2.5], "diameter": 0.8}]


def _case(particles, Re=0.0, nodes=24, far=1.0, grading=0.5, t_end=2.0, curved=False,
          solver=None, flow=None, **time):
    d = {"flow": {"Re": Re, "Ca": 0.2, **(flow or {})}, "channel": {"H": 4.0, "L": 8.0},
         "mesh": {"surface_nodes": nodes, "far_size": far, "grading": grading,
                  "curved_surfaces": curved},
         "solver": solver or {}, "time": {"t_end": t_end, "dt": 0.01, **time},
         "start": {"shape": "circle"}}          # the bounds below were measured from rest
    if particles:
        d["particles"] = particles
    else:
        d["channel"]["particle_free"] = True
    return case_from_dict(d, source="test_rheology")


def _rows(case, times):
    sim = Simulation(case)
    rows = []
    for t in times:
        sim.advance_to(t)
        rows.append(sim.row(0.0))
    return rows


# ---------------------------------------------------------------------- one state

@pytest.mark.parametrize("Re", [0.0, 5.0])
def test_couette_flow_has_unit_wall_stresses_to_round_off(Re):
    L, H = 4.0, 2.0
    mesh = builders.channel_mesh(L, H, far_size=0.3, grading=0.3)
    prob = FlowProblem(mesh, Re, wall_velocity=lambda x, y, t: np.stack([y - H / 2, 0 * y], 1))
    U, _ = prob.solve_steady(builders.newton(tol=1e-13))
    r = state_stresses(prob, U, 0.0)
    assert list(r) == rheology_columns(0)
    for key in ("wall_shear_top", "wall_shear_bottom", "wall_shear_stress", "sigma_xy",
                "eta_eff"):
        assert abs(r[key] - 1.0) < 1e-12, key
    for key in ("wall_normal_top", "wall_normal_bottom", "sigma_xx", "sigma_yy", "N1"):
        assert abs(r[key]) < 1e-12, key


def _exact_wall_stress(t, H, Re, terms=4000):
    """du/dy at the walls of the start-up Couette flow (physics/exact.py), s = 1."""
    n = np.arange(2, 2 * terms + 1, 2, dtype=float)
    return 1.0 + 2.0 * np.sum(np.exp(-(n * np.pi) ** 2 * t / (Re * H * H)))


def test_stokes_start_up_wall_stress_follows_the_exact_solution():
    """Particle-free start-up at Re = 10 (fixed BDF2 steps, small enough that the time
    error does not show): the wall stress from the reaction, which includes the inertia
    of the step, converges to the exact one with the mesh at about fourth order."""
    H, Re = 2.0, 10.0
    times = [0.5, 1.0, 2.0, 3.0]
    errs = []
    for h in (0.1, 0.05):
        case = case_from_dict({"flow": {"Re": Re}, "channel": {"H": H, "L": 1.0,
                                                              "particle_free": True},
                               "mesh": {"far_size": h, "wall_size": h},
                               "time": {"t_end": 3.0, "dt": 0.004, "adaptive": False}},
                              source="test_rheology")
        rows = _rows(case, times)
        e = []
        for t, r in zip(times, rows):
            exact = _exact_wall_stress(t, H, Re)
            assert exact > 1.1                         # the start-up is not over
            e += [abs(r[f"wall_shear_{side}"] / exact - 1) for side in ("top", "bottom")]
            # the bulk shear stress is the walls' shear rate, 1: v = 0 up to the Newton
            # tolerance, so the Reynolds stress -Re <u'v'> is of that size
            assert abs(r["sigma_xy"] - 1.0) < 1e-6
        errs.append(max(e))
    rate = math.log2(errs[0] / errs[1])
    print("start-up wall stress, largest relative error at h = 0.1, 0.05:", errs,
          "observed rate", rate)
    assert errs[1] < 5e-5
    assert 3.0 < rate < 5.0


# ---------------------------------------------------------------------- the identity

@pytest.mark.parametrize("particles,curved", [(THREE[1:2], False), (THREE[1:2], True),
                                              (THREE, False)])
def test_wall_stress_equals_the_suspension_stress_at_re_0(particles, curved):
    """At Re = 0 the wall shear stress is mu gammadot + sum_k S_k,xy / (H L) and the wall
    normal stress sigma_yy at every output time (adaptive steps, one remesh or more
    with three particles); what is left is the step's predicted geometry (next test)."""
    case = _case(particles, curved=curved)
    rows = _rows(case, [0.5, 1.0, 1.5, 2.0])
    for r in rows:
        stresslets = sum(r[f"p{k}_Sxy"] for k in range(len(particles))) / 32.0
        assert abs(r["sigma_xy"] - (1.0 + stresslets)) < 1e-12
        assert r["sigma_xy"] - 1.0 > 0.01 * len(particles) / 3     # the particles count
        # measured: 8e-6, 5e-5 (curved), 4e-4 (three particles, projected states
        # after remeshes among the outputs)
        tol = 1e-3 if len(particles) == 3 else (1e-4 if curved else 2e-5)
        assert abs(r["wall_shear_stress"] - r["sigma_xy"]) < tol
        assert abs(r["wall_shear_top"] - r["wall_shear_bottom"]) < tol
        assert abs(r["wall_normal_top"] - r["sigma_yy"]) < tol
        assert abs(r["wall_normal_top"] - r["wall_normal_bottom"]) < tol
        assert abs(r["eta_eff"] - r["sigma_xy"]) < 1e-12             # gammadot = 1


def test_a_viscous_solid_keeps_the_identity():
    """A Kelvin-Voigt particle (flow.viscosity_ratio = 2): its elements carry that
    viscosity, and the identity holds as for the elastic particle (fixed dt = 0.01, to
    t = 1: measured 1.3e-8 and 7.7e-9, the step geometry's error); the viscous particle
    deforms less (D 0.174 against 0.220)."""
    rows = {}
    for ratio in (0.0, 2.0):
        case = _case(THREE[1:2], t_end=1.0, adaptive=False, dt=0.01,
                     solver={"newton_tol": 1e-12}, flow={"viscosity_ratio": ratio})
        sim = Simulation(case)
        mu = sim.problem.mu
        assert np.all(mu[sim.problem.mesh.region == 0] == 1.0)
        assert np.all(mu[sim.problem.mesh.region == 1] == ratio)
        sim.advance_to(1.0)
        rows[ratio] = r = sim.row(0.0)
        assert abs(r["sigma_xy"] - (1.0 + r["p0_Sxy"] / 32.0)) < 1e-12
        assert abs(r["wall_shear_stress"] - r["sigma_xy"]) < 1e-7
        assert abs(r["wall_normal_top"] - r["sigma_yy"]) < 1e-7
    assert rows[2.0]["p0_D"] < 0.9 * rows[0.0]["p0_D"]


def _identity_error(particles, dt, nodes=24, far=1.0):
    case = _case(particles, nodes=nodes, far=far, t_end=0.5, adaptive=False, dt=dt,
                 solver={"newton_tol": 1e-12})
    r = _rows(case, [0.5])[0]
    return abs(r["wall_shear_stress"] - r["sigma_xy"])


@pytest.mark.parametrize("particles", [THREE[1:2], pytest.param(THREE, marks=pytest.mark.slow)])
def test_the_identity_error_is_the_step_geometry_and_falls_with_dt(particles):
    """The identity is discrete (y e_x lies in the P2 space), so it does not depend on
    the mesh; its error is that of the predicted vertices the step solved on, against
    the state's, and falls with the time step at about third order."""
    errs = [_identity_error(particles, dt) for dt in (0.02, 0.01, 0.005)]
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    print("identity error at dt = 0.02, 0.01, 0.005:", errs, "rates", rates)
    assert np.all((rates > 2.0) & (rates < 4.0))
    finer = _identity_error(particles, 0.01, nodes=48, far=0.5)
    print("at dt = 0.01, 48 surface nodes:", finer)
    assert 0.1 < finer / errs[1] < 10.0


@pytest.mark.slow
def test_intrinsic_viscosity_converges_with_the_mesh():
    """The discretization error of the measured intrinsic viscosity (one particle, Re = 0,
    t = 1) shrinks as the surface and the elements are refined together."""
    vals = []
    for nodes, far in ((24, 1.0), (48, 0.5), (96, 0.25)):
        case = _case(THREE[1:2], nodes=nodes, far=far, grading=0.5, t_end=1.0, tol=1e-4)
        vals.append(_rows(case, [1.0])[0]["intrinsic_viscosity"])
    d = np.abs(np.diff(vals))
    rate = math.log2(d[0] / d[1])
    print("intrinsic viscosity at 24, 48, 96 nodes:", vals, "observed rate", rate)
    # P2 velocity on surfaces refined with the elements: about third order (3.2 measured),
    # and the finest two agree to a few 1e-4
    assert rate > 2.5 and d[1] < 5e-4


# ---------------------------------------------------------------------- averages

def _ar1(rng, a, n, reps):
    x = np.empty((reps, n))
    x[:, 0] = rng.standard_normal(reps) / math.sqrt(1 - a * a)
    e = rng.standard_normal((reps, n))
    for i in range(1, n):
        x[:, i] = a * x[:, i - 1] + e[:, i]
    return x


def test_batch_means_error_of_an_ar1_series():
    """x_i = a x_{i-1} + e_i, unit innovations: the variance of the mean of n samples is
    (1/((1-a^2) n)) [(1+a)/(1-a) - 2a (1-a^n) / (n (1-a)^2)]; the batch-means error
    squared averages to it, where the iid formula is 19 times too small at a = 0.9."""
    a, n, reps = 0.9, 4000, 400
    x = _ar1(np.random.default_rng(7), a, n, reps)
    exact = ((1 + a) / (1 - a) - 2 * a * (1 - a ** n) / (n * (1 - a) ** 2)) / ((1 - a * a) * n)
    assert abs(np.var(x.mean(axis=1)) / exact - 1) < 0.2           # the formula holds
    se2 = np.array([batch_means_error(row)[0] ** 2 for row in x])
    assert batch_means_error(x[0])[1] == 10
    assert abs(se2.mean() / exact - 1) < 0.1
    naive = np.var(x, axis=1, ddof=1).mean() / n
    assert naive < exact / 10


def test_mser_finds_the_end_of_a_start_up():
    rng = np.random.default_rng(3)
    t = np.arange(0, 100.0, 0.1)
    x = 1.0 + 0.5 * np.exp(-t / 2.0) + 1e-3 * _ar1(rng, 0.5, t.size, 1)[0]
    t_from, how = mser_start(t, x)
    assert how == "mser-5"
    assert 5.0 < t_from < 30.0                   # past 2.5 decay times, far below half
    drift = 1.0 + 0.01 * t                       # never stationary
    assert mser_start(t, drift) == (50.0 - 0.05, "half")


def test_averages_of_a_series():
    t = np.arange(1, 41) * 0.5
    ts = {"time": t, "eta_eff": 1.1 + 0 * t, "intrinsic_viscosity": 2 + 0 * t,
          "N1": np.where(t >= 10, 0.2, 0.0), "wall_shear_stress": 1.1 + 0 * t}
    r = rheology_averages(ts, t_from=10.0)
    assert r["t_from"] == 10.0 and r["t_to"] == 20.0 and r["n_samples"] == 21
    assert r["N1"] == pytest.approx(0.2) and r["N1_err"] == pytest.approx(0.0, abs=1e-15)
    assert r["viscosity"] == pytest.approx(1.1) and r["t_from_rule"] == "case"
    assert rheology_averages({"time": t}) is None


# ---------------------------------------------------------------------- in a run

def test_a_run_reports_its_rheology(tmp_path):
    from tiny import tiny_case
    import almansi
    f = tmp_path / "case.toml"
    f.write_text(tiny_case(2.0, output="interval = 0.1\nfields_interval = 0\n"
                                      "rheology_from = 1.0"))
    s = almansi.run(str(f), out=str(tmp_path / "run"), force=True, quiet=True)
    rh = json.loads((tmp_path / "run" / "summary.json").read_text())["rheology"]
    assert rh == s["rheology"]
    for key in ("viscosity", "viscosity_err", "intrinsic_viscosity", "N1", "N1_err",
                "wall_shear_stress", "t_from", "t_to", "n_samples"):
        assert rh[key] is not None, key
    assert rh["t_from"] == pytest.approx(1.0) and rh["t_to"] == pytest.approx(2.0)
    assert rh["n_samples"] == 11 and rh["t_from_rule"] == "case"
    # the averages are those of the time series over [1, 2]; at this small Re the wall
    # shear stress is the suspension stress, and [eta] is (eta_eff - 1) / phi
    ts = almansi.read_run(tmp_path / "run").timeseries
    late = ts["time"] >= 1.0 - 1e-9
    assert rh["viscosity"] == pytest.approx(ts["eta_eff"][late].mean(), rel=1e-12)
    assert rh["N1"] == pytest.approx(ts["N1"][late].mean(), rel=1e-12)
    assert rh["wall_shear_stress"] == pytest.approx(rh["viscosity"], rel=1e-3)
    phi = ts["p0_area"][-1] / (8.0 * 4.0)                 # tiny case: L = 8, H = 4
    assert rh["intrinsic_viscosity"] == pytest.approx((rh["viscosity"] - 1) / phi, rel=1e-3)
    assert rh["viscosity"] > 1.0 and rh["viscosity_err"] < 1e-3
    assert (tmp_path / "run" / "plots" / "rheology.png").stat().st_size > 10_000


@pytest.mark.slow
def test_the_validation_script_runs_in_its_quick_form():
    import subprocess
    import sys
    import pathlib
    root = pathlib.Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-m", "tools.validate.rheology", "--quick"],
                          capture_output=True, text=True, cwd=root, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "| H / d | [eta] |" in proc.stdout and "| Ca | H / d | D | [eta] |" in proc.stdout
    line = [s for s in proc.stdout.splitlines() if s.startswith("| 8 |")][0]
    # the quick form (24 nodes, t = 1) is within 0.5% of the recorded 64-node study
    rec = json.loads((root / "docs" / "data" / "rheology_confinement.json").read_text())
    ref = [r for r in rec["rows"] if r["H"] == 8.0][0]["intrinsic_viscosity"]
    assert float(line.split("|")[2]) == pytest.approx(ref, rel=5e-3)


def test_the_rheology_table_is_what_the_records_give():
    import pathlib
    from tools.validate import rheology as tool
    root = pathlib.Path(__file__).resolve().parents[1]
    conf = json.loads((root / "docs" / "data" / "rheology_confinement.json").read_text())
    ca = json.loads((root / "docs" / "data" / "rheology_ca.json").read_text())
    page = (root / "docs" / "validation.md").read_text()
    assert page.split(tool.BEGIN, 1)[1].split(tool.END, 1)[0] == "\n" + tool.render(conf, ca)
    assert conf["extrapolated"] == pytest.approx(tool.extrapolate(conf["rows"]))
