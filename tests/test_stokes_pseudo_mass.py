"""The Jacobian-only pseudo-mass of the Stokes scene (almansi.solve.regularize): which
rows it touches, what it does to the LU, and that the Newton root stays where it was."""
import tomllib

import numpy as np
import pytest

from almansi.config import case_from_dict
from almansi.simulation import Simulation
from almansi.solve import regularize
from almansi.solve.interface import make_solver
from tiny import tiny_case


def _sim(Re: float, nodes: int = 48, **solver):
    d = tomllib.loads(tiny_case(0.02))
    d["flow"]["Re"] = Re
    d["mesh"]["surface_nodes"] = nodes
    d["channel"]["initial_flow"] = "shear"
    d["solver"] = dict(solver)
    sim = Simulation(case_from_dict(d))
    sim.advance_to(0.01)
    return sim


def _jacobian(sim):
    st, prob = sim.state, sim.problem
    c = sim.stepper.coeffs(sim.dt, st.dt_prev)
    A, _ = prob.assemble(st.U, st.t, c[0], c[1] * st.U + c[2] * st.U_prev, vertices=st.X)
    return A


@pytest.fixture(scope="module")
def stokes():
    sim = _sim(0.0)
    return sim, _jacobian(sim)


def test_mass_diagonal_sums_to_the_p2_share_of_the_area(stokes):
    """The P2 mass diagonal is |T|/30 at a vertex and 8|T|/45 at a midpoint, so it sums
    to (3/30 + 24/45) of the channel's area (periodic pairs share one DOF)."""
    sim, _ = stokes
    m = sim.problem.mesh
    md = regularize.mass_diagonal(m)
    assert md.shape == (m.n_vel,) and np.all(md > 0)
    assert md.sum() == pytest.approx((3 / 30 + 24 / 45) * m.L * m.H, rel=1e-9)


def test_the_shift_is_on_exactly_the_velocity_rows_without_a_diagonal(stokes):
    """At Re = 0 the rows shifted are the velocity rows whose Jacobian diagonal is zero
    (inside the solid: no viscosity, no inertia), by PSEUDO_MASS times the mass
    diagonal; at Re > 0 there is none."""
    sim, A = stokes
    prob = sim.problem
    pos, val = regularize.stokes_shift(prob)
    rows = np.flatnonzero(np.isin(prob.pattern.diag, pos))
    nv = prob.mesh.n_vel
    d = A.diagonal()
    zero = np.flatnonzero(d[:2 * nv] == 0.0)
    assert zero.size > 100
    assert np.array_equal(np.sort(rows), zero)
    md = regularize.mass_diagonal(prob.mesh)
    assert np.allclose(val, regularize.PSEUDO_MASS * md[rows % nv])
    assert sim.stepper.jacobian_shift is not None
    assert regularize.stokes_shift(_sim(0.125, nodes=24).problem) is None


def test_the_pseudo_mass_keeps_the_pivots_on_the_diagonal_and_single_factors(stokes):
    """Without the pseudo-mass some solid velocities meet a zero pivot, SuperLU pivots
    off the diagonal and the fill grows; with it no pivot leaves the diagonal, the fill
    falls and single-precision factors pass their check."""
    sim, A = stokes
    prob = sim.problem
    pos, val = regularize.stokes_shift(prob)
    P = A.copy()
    P.data[pos] += val
    b = np.random.default_rng(3).standard_normal(A.shape[0])
    out = {}
    for label, M in (("exact", A), ("shifted", P)):
        s = make_solver("superlu", precision="single", ordering="metis")
        s.set_coordinates(**prob.ordering_hints())
        lu = s.factor(M)
        x = lu.solve(b)
        off = int(np.count_nonzero(lu._lu.perm_r != np.arange(M.shape[0])))
        out[label] = (lu.nnz_factor, off, lu.precision, x)
    assert out["exact"][1] > 0
    assert out["shifted"][1] == 0
    assert out["shifted"][0] < 0.95 * out["exact"][0]
    assert out["shifted"][2] == "single"
    x = out["shifted"][3]
    assert np.linalg.norm(P @ x - b) <= 1e-3 * np.linalg.norm(b)


def test_the_newton_root_does_not_move():
    """One step from the same state with and without the pseudo-mass: both iterations
    converge to the same state, within the Newton tolerance.  To 1e-10 from a fresh
    factorization the exact Jacobian converges quadratically (5 iterations here) and the
    shifted one linearly (8): the pseudo-mass costs contraction, not accuracy."""
    tol = 1e-10
    sim = _sim(0.0, newton_tol=tol)
    state, dt = sim.state, sim.dt
    results = {}
    for label in ("shifted", "exact"):
        if label == "exact":
            sim.stepper.jacobian_shift = None
        sim.newton.invalidate()
        new, info = sim.stepper.step(state, dt)
        results[label] = (new.U, info.newton_iterations)
    (U1, n1), (U0, n0) = results["shifted"], results["exact"]
    scale = 1.0 + np.abs(U0).max()
    assert np.abs(U1 - U0).max() <= 10 * tol * scale
    assert n0 < n1 <= 2 * n0


def test_a_restored_stokes_run_continues_bit_for_bit(tmp_path):
    """The factored matrix a checkpoint stores carries the pseudo-mass, and a problem
    rebuilt from the checkpoint gets the same shift (from the mesh as made), so a
    restored Re = 0 run continues exactly as the original."""
    from almansi.simulation.checkpoint import load, save, snapshot

    sim = _sim(0.0)
    sim.advance_to(0.05)
    save(tmp_path / "checkpoint.npz", snapshot(sim))
    back = Simulation.restore(sim.case, load(tmp_path / "checkpoint.npz"))
    pa, pb = sim.stepper.jacobian_shift, back.stepper.jacobian_shift
    assert np.array_equal(pa[0], pb[0]) and np.array_equal(pa[1], pb[1])
    for s in (sim, back):
        s.advance_to(0.15)
    assert sim.state.step == back.state.step > 5
    assert np.array_equal(sim.state.U, back.state.U)
