"""What almansi leaves out when a scene does not need it, measured.

One particle, Ca = 0.2, H = 8, L = 16, paper resolution (150 surface nodes) unless
``--nodes`` says otherwise:

1. Re = 0 against Re = 0.125 from rest to t = 10: steps, Newton iterations, wall time,
   the wall time until D stays within 0.1% of its final value, and the final D (Re = 0
   assembles no inertia terms, integrates the fluid with the 3-point rule, and
   error-controls the stress and the shape, not the algebraic velocity, and factors
   its Jacobian with the pseudo-mass of almansi.solve.regularize on the solid's velocity
   rows).  ``--without-pseudo-mass`` adds a Re = 0 run that factors the exact Jacobian,
   side by side.
2. Assembly of one Jacobian with and without the inertia terms on the same mesh.
3. Unknowns: the solid stress only inside the particle against stress unknowns on every
   P2 node (the paper's three-field form carries a fluid stress too).
4. The per-step checks of a one-particle run (mesh quality, gaps, stress admissibility)
   against the whole step; remeshes in the run (none while quality holds); the mesh with
   and without gap refinement (one particle far from the walls: the same mesh).

``--root-check`` instead runs Re = 0 with fixed steps (dt = 0.02 to t = 1) with and
without the pseudo-mass at Newton tolerances 1e-5 and 1e-9, and prints how far apart
the final states and D are: the pseudo-mass changes the Newton iteration, not its root.

    python -m tools.bench.bench_skip [--nodes 150] [--t-end 10] [--without-pseudo-mass] [--write]
    python -m tools.bench.bench_skip --nodes 64 --root-check
"""
from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import sys
import time

import numpy as np
from tools.bench import harness

ROOT = pathlib.Path(__file__).resolve().parents[2]

from almansi.validation.paper import make_case, mesh_keys
from tools.bench.harness import TIMERS, instrument, record_step_times, reset

from almansi.simulation import Simulation, build_problem, remeshing
from almansi.solve import regularize

CHECKS = {"stress_admissible": "stress check", "gaps": "gap check"}


def _timed(fn, label):
    def wrapper(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            TIMERS[label] += time.perf_counter() - t
    return wrapper


def time_checks(sim: Simulation) -> None:
    """Time the per-step checks of ``sim`` (stress admissibility, gaps) and the
    mesh-quality test of the remesh policy."""
    for name, label in CHECKS.items():
        sim.checks[name] = _timed(sim.checks[name], label)
    if not hasattr(remeshing.remesh_reason, "__wrapped_timer__"):
        remeshing.remesh_reason = _timed(remeshing.remesh_reason, "quality check")
        remeshing.remesh_reason.__wrapped_timer__ = True


def run_to(Re: float, nodes: int, t_end: float, pseudo_mass: bool = True) -> dict:
    case = make_case(flow={"Re": Re}, mesh=mesh_keys(nodes), time={"t_end": t_end})
    reset()
    default = regularize.PSEUDO_MASS
    regularize.PSEUDO_MASS = default if pseudo_mass else 0.0
    t0 = time.perf_counter()
    try:
        sim = Simulation(case)
    finally:
        regularize.PSEUDO_MASS = default      # the stepper has taken its shift
    time_checks(sim)
    T, D, W = [], [], []
    step_times = record_step_times(sim)
    for t in np.arange(0.1, t_end + 1e-9, 0.1):
        sim.advance_to(float(t))
        T.append(t)
        D.append(sim.row(t0)["p0_D"])
        W.append(time.perf_counter() - t0)
    D = np.array(D)
    out = np.flatnonzero(np.abs(D / D[-1] - 1) > 1e-3)
    k = out[-1] + 1 if out.size else 0
    attempts = len(step_times)
    f = sim.newton._factor
    return dict(Re=Re, pseudo_mass=bool(pseudo_mass and sim.stepper.jacobian_shift is not None),
                factorizations=int(sim.newton.total_factorizations),
                factor_precision=None if f is None else f.precision,
                fill=None if f is None else int(f.nnz_factor),
                factor_s=TIMERS["factorization"], solve_s=TIMERS["back-solve"],
                steps=int(sim.state.step), rejected=int(sim.rejected),
                newton=int(sim.newton_iterations), wall_s=W[-1], D=float(D[-1]),
                steady_from_t=float(T[k]) if k < len(T) else None,
                steady_wall_s=float(W[k]) if k < len(T) else None,
                remeshes=int(sim.remeshes), attempts=attempts,
                median_step_s=float(np.median(step_times)),
                checks_per_attempt_s={k: TIMERS[k] / attempts
                                      for k in ("quality check", "gap check", "stress check")},
                triangles=int(sim.problem.mesh.n_triangles), unknowns=int(sim.problem.n))


def root_check(nodes: int, t_end: float = 1.0, dt: float = 0.02) -> None:
    """The --root-check comparison (module docstring)."""
    default = regularize.PSEUDO_MASS
    for tol in (1e-5, 1e-9):
        out = {}
        for pm in (0.0, default):
            regularize.PSEUDO_MASS = pm
            try:
                sim = Simulation(make_case(flow={"Re": 0.0}, mesh=mesh_keys(nodes),
                                           time={"t_end": t_end, "adaptive": False, "dt": dt},
                                           solver={"newton_tol": tol}))
            finally:
                regularize.PSEUDO_MASS = default
            sim.advance_to(t_end)
            out[pm] = (sim.state.U.copy(), sim.row(0.0)["p0_D"], sim.newton_iterations)
        (U0, D0, n0), (U1, D1, n1) = out[0.0], out[default]
        print(f"fixed steps, newton_tol {tol:g}: Newton iterations {n0} (exact Jacobian) / "
              f"{n1} (pseudo-mass); max |dU| / (1 + max |U|) "
              f"{np.abs(U1 - U0).max() / (1 + np.abs(U0).max()):.1e}; D {D0:.8f} / {D1:.8f} "
              f"({abs(D1 / D0 - 1):.1e} relative)", flush=True)


def assembly_cost(nodes: int) -> dict:
    prob = build_problem(make_case(flow={"Re": 0.125}, mesh=mesh_keys(nodes)))
    U = np.zeros(prob.n)
    hist = np.zeros(prob.n)
    X = prob.mesh.vertices
    out = {}
    for label, inertia in (("with inertia (Re > 0)", True), ("without (Re = 0)", False)):
        ts = []
        for _ in range(9):
            t = time.perf_counter()
            prob.assemble(U, 0.0, 100.0, hist, vertices=X, inertia=inertia)
            ts.append(time.perf_counter() - t)
        out[label] = statistics.median(ts[2:])
    p0 = build_problem(make_case(flow={"Re": 0.0}, mesh=mesh_keys(nodes)))
    ts = []
    for _ in range(9):
        t = time.perf_counter()
        p0.assemble(U, 0.0, 100.0, hist, vertices=X)
        ts.append(time.perf_counter() - t)
    out["Re = 0 problem (3-point fluid rule)"] = statistics.median(ts[2:])
    m = prob.mesh
    n_nodes = m.nodes.shape[0]
    stress_nodes = prob.stress.node.size
    out["unknowns"] = int(prob.n)
    out["unknowns with stress on every P2 node"] = int(prob.n + 3 * (n_nodes - stress_nodes))
    out["unknowns of the three-field form (fluid stress too)"] = int(prob.n + 3 * n_nodes)
    return out


def gap_refinement_mesh(nodes: int) -> dict:
    out = {}
    build_problem(make_case(mesh=mesh_keys(nodes)))          # compiles what it needs
    for ge in (4, 0):
        t = time.perf_counter()
        p = build_problem(make_case(mesh={**mesh_keys(nodes), "gap_elements": ge}))
        out[f"gap_elements = {ge}"] = dict(triangles=int(p.mesh.n_triangles),
                                           mesh_and_problem_s=time.perf_counter() - t)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=150)
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--without-pseudo-mass", action="store_true",
                    help="also run Re = 0 factoring the exact Jacobian (the former default)")
    ap.add_argument("--root-check", action="store_true",
                    help="only the fixed-step comparison of the Newton roots")
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--quick", action="store_true",
                    help="a small, short run that checks the script (no result)")
    a = ap.parse_args(argv)
    harness.apply_quick(a, nodes=32, t_end=1.0)
    if a.root_check:
        root_check(a.nodes)
        return
    instrument()
    res = {"nodes": a.nodes}
    gm = gap_refinement_mesh(a.nodes)          # also compiles the kernels
    res["gap_refinement"] = gm
    res["assembly"] = assembly_cost(a.nodes)
    runs = [(0.0, True)] + ([(0.0, False)] if a.without_pseudo_mass else []) + [(0.125, True)]
    res["runs"] = [run_to(Re, a.nodes, a.t_end, pm) for Re, pm in runs]
    for r in res["runs"]:
        c = r["checks_per_attempt_s"]
        label = (" (exact Jacobian factored)" if r["Re"] == 0 and not r["pseudo_mass"]
                 else " (pseudo-mass)" if r["pseudo_mass"] else "")
        print(f"Re = {r['Re']:g}{label}: {r['steps']} steps ({r['rejected']} rejected), "
              f"{r['newton']} Newton iterations, {r['factorizations']} factorizations "
              f"(last: fill {r['fill'] / 1e6:.1f}M, {r['factor_precision']}; factor "
              f"{r['factor_s']:.1f} s, back-solve {r['solve_s']:.1f} s in all), "
              f"{r['wall_s']:.1f} s to t = {a.t_end:g}; "
              f"D = {r['D']:.5f}; within 0.1% of it from t = {r['steady_from_t']} "
              f"(wall {r['steady_wall_s']:.1f} s); median step {r['median_step_s']:.3f} s; "
              f"{r['remeshes']} remeshes; checks per attempt: quality "
              f"{c['quality check'] * 1e3:.2f} ms, gaps {c['gap check'] * 1e3:.2f} ms, "
              f"stress {c['stress check'] * 1e3:.2f} ms")
    r0, r1 = res["runs"][0], res["runs"][-1]
    if a.without_pseudo_mass:
        rx = res["runs"][1]
        print(f"Re = 0 wall time with the pseudo-mass / with the exact Jacobian: "
              f"{r0['wall_s'] / rx['wall_s']:.2f}; D differs by {abs(r0['D'] / rx['D'] - 1):.1e}")
    print(f"Re = 0 against Re = 0.125: D differs by {abs(r0['D'] / r1['D'] - 1):.2%}; "
          f"{r1['steps'] / r0['steps']:.2f}x the steps and {r1['wall_s'] / r0['wall_s']:.2f}x "
          f"the wall time at Re = 0.125")
    asm = res["assembly"]
    for k, v in asm.items():
        print(f"assembly {k}: {v * 1e3:.1f} ms" if isinstance(v, float) else f"{k}: {v}")
    for k, v in gm.items():
        print(f"one particle, mesh.{k}: {v['triangles']} triangles, mesh + problem "
              f"{v['mesh_and_problem_s']:.2f} s")
    if a.write:
        out = ROOT / "docs" / "data" / "skip.json"
        out.write_text(json.dumps(res, indent=1))
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
