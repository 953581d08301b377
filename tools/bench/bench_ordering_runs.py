"""A steady particle run with each fill-reducing ordering, side by side: CPU seconds.

One particle (Ca = 0.2, H = 8, L = 16, developed shear flow, the paper's case of
:func:`almansi.validation.paper.make_case`) from t = 0 to ``--t-end``, once per ordering
(``--orderings``, default METIS and the graph-only nested dissection "nd") and Reynolds
number (``--re``).  The SuperLU solver of the run is given the ordering before its
first factorization; everything else is the case's default.  Then a remesh is forced
and two more steps are taken: the first pays for a new pattern (ordering and symbolic
work).  Prints, per run: the steps, the CPU seconds (``time.process_time``) of the
whole run, of the median step and of the first step after each remesh (the forced one
included), the factorizations (how many kept single precision, their median fill), the
orderings computed and the wall seconds they took, and the Newton iterations.

docs/data/ordering_runs.json holds the runs of docs/notes/2026-12-18-metis-default.md:
METIS against the geometric nested dissection that was then removed (commit 1152aae
still has it).

    python -m tools.bench.bench_ordering_runs [--nodes 64] [--re 0 0.125] [--t-end 2]
        [--orderings metis nd] [--json runs.json]
"""
from __future__ import annotations

import argparse
import json
import pathlib
import shlex
import statistics
import sys
import time

from tools.bench import harness

from almansi.simulation import Simulation
from almansi.solve.superlu import SuperLUSolver
from almansi.validation.paper import make_case, mesh_keys


def run(nodes: int, Re: float, t_end: float, name: str) -> dict:
    sim = Simulation(make_case(mesh=mesh_keys(nodes), flow={"Re": Re},
                               channel={"initial_flow": "shear"}))
    solver = sim.newton.linear
    solver.ordering = name
    steps: list[tuple[float, bool]] = []       # (CPU seconds, first after a remesh)
    orig = sim._attempt
    state = {"remeshes": sim.remeshes}

    def attempt(*a, **k):
        fresh = sim.remeshes != state["remeshes"]
        state["remeshes"] = sim.remeshes
        t = time.process_time()
        try:
            return orig(*a, **k)
        finally:
            steps.append((time.process_time() - t, fresh))
    sim._attempt = attempt
    factored = []                              # (fill, precision) of every factorization
    factor = solver.factor

    def counted(A):
        lu = factor(A)
        factored.append(lu)
        return lu
    solver.factor = counted
    t0 = time.process_time()
    sim.advance_to(t_end)
    run_cpu = time.process_time() - t0
    n_run = len(steps)
    sim.remesh_now("forced")
    for _ in range(2):
        sim.advance_to(sim.state.t + sim.dt)
    fills = [lu.nnz_factor for lu in factored[:-1]]     # the run's, before the remesh
    singles = sum(lu.precision == "single" for lu in factored)
    ordinary = [s for s, fresh in steps[1:n_run] if not fresh]
    after = [s for s, fresh in steps if fresh]
    return dict(nodes=nodes, Re=Re, ordering=name, t_end=t_end, attempts=n_run,
                run_cpu_s=round(run_cpu, 2), median_step_cpu_s=round(statistics.median(ordinary), 3),
                after_remesh_cpu_s=[round(s, 3) for s in after],
                remeshes=sim.remeshes, factorizations=len(factored),
                single_precision=singles, median_fill=int(statistics.median(fills)),
                orderings=solver.n_orderings,
                ordering_wall_s=round(solver.ordering_seconds, 2),
                newton_iterations=sim.newton_iterations)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=(64,))
    ap.add_argument("--re", type=float, nargs="+", default=(0.0, 0.125))
    ap.add_argument("--t-end", type=float, default=2.0)
    ap.add_argument("--orderings", nargs="+", default=("metis", "nd"),
                    choices=SuperLUSolver.ORDERINGS)
    ap.add_argument("--json", type=pathlib.Path, help="also write the rows to this file")
    harness.add_common(ap)
    a = ap.parse_args(argv)
    harness.apply_quick(a, nodes=[32], t_end=0.2)
    harness.record_output("bench_ordering_runs", a)
    rows = []
    for nodes in a.nodes:
        for Re in a.re:
            for name in a.orderings:
                r = run(nodes, Re, a.t_end, name)
                rows.append(r)
                print(f"{nodes} nodes, Re = {Re:g}, {name:10s} to t = {a.t_end:g}: "
                      f"{r['attempts']} steps, CPU {r['run_cpu_s']:7.1f} s, median step "
                      f"{r['median_step_cpu_s']:.3f} s, first steps after a remesh "
                      f"{r['after_remesh_cpu_s']} s ({r['remeshes']} remeshes), "
                      f"{r['factorizations']} factorizations ({r['single_precision']} single, median "
                      f"fill {r['median_fill'] / 1e6:.1f}M), {r['orderings']} orderings "
                      f"({r['ordering_wall_s']:.2f} s), {r['newton_iterations']} Newton "
                      f"iterations", flush=True)
    if a.json:
        a.json.write_text(json.dumps(dict(
            command="python -m tools.bench.bench_ordering_runs " + shlex.join(
                sys.argv[1:] if argv is None else argv),
            machine=harness.machine(), rows=rows), indent=1) + "\n")


if __name__ == "__main__":
    main()
