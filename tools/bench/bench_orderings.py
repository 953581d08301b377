"""Fill-reducing orderings on almansi's own Newton matrices: fill and factor time.

One particle (Ca = 0.2, H = 8, L = 16, developed shear flow), the Jacobian of a step at
t = 0.05, for each ordering SuperLU can use: METIS (when pymetis is installed), the
geometric nested dissection (the default without pymetis) with the problem's ordering
hints (``FlowProblem.ordering_hints``: stress before velocity before pressure in every
block, and at Re = 0 a node's velocity and stress kept together) and without them
(positions only), the graph-only nested dissection (with the hints) and reverse
Cuthill-McKee.  At Re = 0 the rows marked "+ pseudo-mass" factor the matrix a run
factors: the Jacobian with the pseudo-mass of :mod:`almansi.solve.regularize` on the
solid's velocity rows ("exact" rows: the Jacobian itself).  Prints nnz(L + U), the
ordering time, the factor time (median of 3, double precision), a back-solve time
(median of 5), the pivots SuperLU took off the diagonal and the precision the default
solver (single-precision factors, checked) ends up using for that matrix.

``--pseudo-mass S ...`` (Re = 0) instead factors, with the geometric ordering and its
hints, the Jacobian plus S times the mass diagonal on the solid's velocity rows for
each S, and prints the fill, the pivots off the diagonal, the error the float32 check
measures and rho, the spectral radius of (J + E)^{-1} E (power iteration): the
contraction the inexact Jacobian adds to the modified Newton iteration.  ``--t`` sets
the time of the Jacobian (default 0.05).

    python -m tools.bench.bench_orderings [--nodes 100 150] [--re 0.125]
    python -m tools.bench.bench_orderings --nodes 64 --re 0 --pseudo-mass 0 0.03 0.1 0.3 1 --t 5
"""
from __future__ import annotations

import argparse
import pathlib
import statistics
import sys
import time

import numpy as np
from tools.bench import harness

ROOT = pathlib.Path(__file__).resolve().parents[2]

from almansi.validation.paper import make_case, mesh_keys

from almansi.solve import interface, ordering, regularize
from almansi.simulation import Simulation


def jacobian(nodes: int, Re: float, t: float = 0.05):
    sim = Simulation(make_case(mesh=mesh_keys(nodes), flow={"Re": Re},
                               channel={"initial_flow": "shear"}))
    sim.advance_to(t)
    st, prob = sim.state, sim.problem
    c = sim.stepper.coeffs(sim.dt, st.dt_prev)
    A, R = prob.assemble(st.U, st.t, c[0], c[1] * st.U + c[2] * st.U_prev, vertices=st.X)
    shift = regularize.stokes_shift(prob)
    newton_matrix = None
    if shift is not None:
        newton_matrix = A.copy()
        newton_matrix.data[shift[0]] += shift[1]
    return A, R, prob.ordering_hints(), newton_matrix


def pseudo_mass_sweep(nodes: int, t: float, values, power_iterations: int = 30) -> None:
    """The --pseudo-mass table (module docstring)."""
    sim = Simulation(make_case(mesh=mesh_keys(nodes), flow={"Re": 0.0},
                               channel={"initial_flow": "shear"}))
    sim.advance_to(t)
    st, prob = sim.state, sim.problem
    c = sim.stepper.coeffs(sim.dt, st.dt_prev)
    A, R = prob.assemble(st.U, st.t, c[0], c[1] * st.U + c[2] * st.U_prev, vertices=st.X)
    pos, _ = regularize.stokes_shift(prob, 1.0)
    rows = np.flatnonzero(np.isin(prob.pattern.diag, pos))
    md = regularize.mass_diagonal(prob.mesh)[rows % prob.mesh.n_vel]
    print(f"{nodes} surface nodes, Re = 0, t = {t:g} (dt = {sim.dt:.3g}): {A.shape[0]} unknowns, "
          f"{rows.size} velocity rows without a diagonal")
    rng = np.random.default_rng(1)
    for s in values:
        e = np.zeros(A.shape[0])
        e[rows] = s * md
        P = A.copy()
        P.data[prob.pattern.diag] += e
        solver = interface.make_solver("superlu", precision="single", ordering="geometric")
        solver.set_coordinates(**prob.ordering_hints())
        lu = solver.factor(P)
        off = int(np.count_nonzero(lu._lu.perm_r != np.arange(A.shape[0])))
        x = lu._apply(R)
        err = float(np.abs(lu._apply(R - P @ x)).max() / np.abs(x).max())
        rho, y = 0.0, rng.standard_normal(A.shape[0])
        y[prob.dirichlet_rows] = 0.0
        for _ in range(power_iterations if s > 0 else 0):
            z = lu._apply(e * y)
            rho = float(np.linalg.norm(z) / np.linalg.norm(y))
            y = z / np.linalg.norm(z)
        print(f"  pseudo-mass {s:6.3g} x M: fill {lu.nnz_factor / 1e6:6.1f}M  off-diagonal "
              f"pivots {off:4d}  float32 error {err:.1e}  rho {rho:.3f}", flush=True)


def precision_used(A, R, name, hints) -> str:
    """The precision of the factors the default (single-precision) solver keeps for A
    after its checked first solve."""
    solver = interface.make_solver("superlu", precision="single", ordering=name)
    solver.set_coordinates(**hints)
    lu = solver.factor(A)
    lu.solve(R)
    return lu.precision


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=(100, 150))
    ap.add_argument("--re", type=float, default=0.125)
    ap.add_argument("--pseudo-mass", type=float, nargs="+",
                    help="Re = 0: the pseudo-mass sweep instead of the orderings")
    ap.add_argument("--t", type=float, default=0.05, help="time of the Jacobian")
    harness.add_common(ap)
    a = ap.parse_args(argv)
    harness.apply_quick(a, nodes=[32])
    harness.record_output("bench_orderings", a)
    if a.pseudo_mass:
        for nodes in a.nodes:
            pseudo_mass_sweep(nodes, a.t, a.pseudo_mass)
        return
    orderings = ((["metis"] if ordering._have_pymetis() else [])
                 + ["geometric", "geometric, xy only", "nd", "rcm"])
    for nodes in a.nodes:
        A0, R, hints, newton_matrix = jacobian(nodes, a.re, a.t)
        print(f"{nodes} surface nodes, Re = {a.re:g}: {A0.shape[0]} unknowns, {A0.nnz} nonzeros")
        rows = [(name, A0) for name in orderings]
        if newton_matrix is not None:
            rows = ([(name + ", exact", A0) for name in orderings[:2]]
                    + [(name + " + pseudo-mass", newton_matrix) for name in orderings[:2]]
                    + rows[2:])
        for name, A in rows:
            base = name.split(",")[0].split(" +")[0]
            solver = interface.make_solver("superlu", precision="double", ordering=base)
            used = {"xy": hints["xy"]} if "xy only" in name else hints
            solver.set_coordinates(**used)
            lu = solver.factor(A)                  # computes and caches the ordering
            t_order = solver.ordering_seconds
            ft = []
            for _ in range(3):
                t = time.perf_counter()
                lu = solver.factor(A)
                ft.append(time.perf_counter() - t)
            st = []
            for _ in range(5):
                t = time.perf_counter()
                lu.solve(R)
                st.append(time.perf_counter() - t)
            off = int(np.count_nonzero(lu._lu.perm_r != np.arange(A.shape[0])))
            prec = precision_used(A, R, base, used)
            print(f"  {name:32s} fill {lu.nnz_factor / 1e6:6.1f}M  ordering {t_order:5.2f} s  "
                  f"factor {statistics.median(ft):5.2f} s  back-solve "
                  f"{1e3 * statistics.median(st):6.1f} ms  off-diagonal pivots {off:4d}  "
                  f"kept in {prec}", flush=True)


if __name__ == "__main__":
    main()
