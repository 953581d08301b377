"""Fill-reducing orderings on almansi's own Newton matrices: fill and factor time.

One particle (Ca = 0.2, H = 8, L = 16, developed shear flow), the Jacobian of a step at
t = 0.05 (``--t``), for each ordering SuperLU can use (``--orderings``, default all):
"metis" (the default, with the problem's ordering hints, ``FlowProblem.ordering_hints``:
at Re = 0 METIS orders the quotient graph of the hint groups,
:func:`almansi.solve.ordering.metis_ordering`; at Re > 0 there are no groups and it is
plain METIS), "metis, plain" (METIS on the graph as it is), "nd" (the graph-only nested
dissection, with the hints) and "rcm" (reverse Cuthill-McKee).  At Re = 0 the matrix is
the one a run factors, the Jacobian plus the pseudo-mass of
:mod:`almansi.solve.regularize` on the solid's velocity rows ("+ pseudo-mass");
``--exact`` adds the rows of the Jacobian itself.  Prints nnz(L + U) and the pivots
SuperLU took off the diagonal (both exact), the CPU seconds (``time.process_time``: the
machine may be shared) of the ordering (median of 3), of a factorization (median of 3)
and of a back-solve (median of 5), in the precision a run would keep (``--precision``,
default single: the solver's checked first solve switches to double when the float32
factors are not accurate enough; the last column).  ``--json PATH`` also writes the rows.

docs/data/orderings.json holds the table of docs/notes/2026-12-18-metis-default.md,
measured with the geometric nested dissection that was then removed (commit 1152aae
still has it, and the "geometric" rows of this script).

``--pseudo-mass S ...`` (Re = 0) instead factors, with the default ordering and the
hints, the Jacobian plus S times the mass diagonal on the solid's velocity rows for
each S, and prints the fill, the pivots off the diagonal, the error the float32 check
measures and rho, the spectral radius of (J + E)^{-1} E (power iteration): the
contraction the inexact Jacobian adds to the modified Newton iteration.

    python -m tools.bench.bench_orderings [--nodes 100 150] [--re 0 0.125]
    python -m tools.bench.bench_orderings --nodes 64 100 150 --re 0 0.125 \\
        --orderings metis "metis, plain" --json orderings.json
    python -m tools.bench.bench_orderings --nodes 64 --re 0 --pseudo-mass 0 0.03 0.1 0.3 1 --t 5
"""
from __future__ import annotations

import argparse
import json
import pathlib
import shlex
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
        solver = interface.make_solver("superlu", precision="single", ordering="metis")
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


#: The rows of the ordering table: name -> (ordering, which hints it is given).
ROWS = {
    "metis": ("metis", "all"),                     # on the quotient graph of the groups
    "metis, plain": ("metis", "none"),             # the graph as it is
    "nd": ("nd", "all"),
    "rcm": ("rcm", "none"),
}


def _hints(hints, which):
    return hints if which == "all" else {}


def _cpu(fn, repeats):
    """Median CPU seconds (time.process_time) of ``repeats`` calls of fn, and the last
    result."""
    ts = []
    for _ in range(repeats):
        t = time.process_time()
        out = fn()
        ts.append(time.process_time() - t)
    return statistics.median(ts), out


def ordering_row(name, A, R, hints, precision):
    """One row of the ordering table (a dict; module docstring)."""
    method, which = ROWS[name]
    used = _hints(hints, which)
    t_order, (perm, _) = _cpu(lambda: ordering.fill_reducing_ordering(A, method, **used), 3)
    solver = interface.make_solver("superlu", precision=precision, ordering=method)
    solver.set_coordinates(**{"xy": None, **used})
    lu = solver.factor(A)                      # computes and caches the ordering
    lu.solve(R)                                # the checked first solve (its precision)
    t_factor, lu = _cpu(lambda: solver.factor(A), 3)
    t_solve, _ = _cpu(lambda: lu.solve(R), 5)
    off = int(np.count_nonzero(lu._lu.perm_r != np.arange(A.shape[0])))
    return dict(ordering=name, fill=int(lu.nnz_factor), off_diagonal_pivots=off,
                ordering_cpu_s=round(t_order, 3), factor_cpu_s=round(t_factor, 3),
                back_solve_cpu_ms=round(1e3 * t_solve, 2), precision=lu.precision)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=(100, 150))
    ap.add_argument("--re", type=float, nargs="+", default=(0.125,))
    ap.add_argument("--orderings", nargs="+", choices=tuple(ROWS),
                    help="rows of the table (default: all; the METIS rows need pymetis)")
    ap.add_argument("--exact", action="store_true",
                    help="Re = 0: also the rows of the Jacobian without the pseudo-mass")
    ap.add_argument("--precision", choices=("single", "double"), default="single",
                    help="factor precision (single, a run's default, is kept in double "
                         "when its checked first solve fails)")
    ap.add_argument("--json", type=pathlib.Path, help="also write the rows to this file")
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
    names = a.orderings or [k for k in ROWS
                            if ordering._have_pymetis() or not k.startswith("metis")]
    results = []
    for Re in a.re:
        for nodes in a.nodes:
            A0, R, hints, newton_matrix = jacobian(nodes, Re, a.t)
            print(f"{nodes} surface nodes, Re = {Re:g}: {A0.shape[0]} unknowns, "
                  f"{A0.nnz} nonzeros (CPU seconds: ordering median of 3, factor "
                  f"median of 3, back-solve median of 5)")
            mats = [("", A0)] if newton_matrix is None else (
                [(" + pseudo-mass", newton_matrix)] + ([(", exact", A0)] if a.exact else []))
            for label, A in mats:
                for name in names:
                    row = ordering_row(name, A, R, hints, a.precision)
                    row.update(nodes=nodes, Re=Re, unknowns=int(A.shape[0]), nnz=int(A.nnz),
                               matrix="jacobian" + (label if "+" in label else ""))
                    results.append(row)
                    print(f"  {name + label:32s} fill {row['fill'] / 1e6:6.2f}M  ordering "
                          f"{row['ordering_cpu_s']:5.2f} s  factor {row['factor_cpu_s']:5.2f} s"
                          f"  back-solve {row['back_solve_cpu_ms']:6.1f} ms  off-diagonal "
                          f"pivots {row['off_diagonal_pivots']:4d}  {row['precision']}",
                          flush=True)
    if a.json:
        a.json.write_text(json.dumps(dict(
            command="python -m tools.bench.bench_orderings " + shlex.join(
                sys.argv[1:] if argv is None else argv),
            t=a.t, precision=a.precision, machine=harness.machine(), rows=results),
            indent=1) + "\n")


if __name__ == "__main__":
    main()
