"""Cost of a suspension against its particle count: where a shear time goes.

Random suspensions of unit particles (``[suspension]``, seed 1, the default minimum gap),
48 surface nodes each, Ca = 0.2, Re = 0, the other settings at their defaults.  Each
scene runs in its own process (warm JIT cache) to ``--t-end`` shear times and reports:

* wall and CPU seconds per shear time, over the whole run and after ``t = 1`` (past the
  start-up, where the step is smallest);
* that time split into ordinary steps, remeshes (new mesh, projection) and the first
  step after each remesh (new pattern, ordering and factorization): wall seconds of
  every step attempt are recorded, and the attempt after a remesh is counted apart;
* steps, rejected steps, remeshes, factorizations, the mesh size at the end, the
  thinnest gap over the run (between particles, or to a wall) and the largest area
  error of any particle.

Scenes: the series at area fraction 0.1, H = 4 (N = 1, 6, 15, 30: the channel length
grows with N, L = N pi / 4 / (0.1 H)) gives the growth exponent of the cost per shear
time with N (least-squares slope of log cost against log N); the two target scenes are
N = 6 at area fraction 0.05 and N = 30 at area fraction 0.3, H = 8.

    python -m tools.bench.bench_suspension [--t-end 3] [--scenes series targets] [--write]

``--write`` stores the table in docs/data/suspension_scale.json (and the printed report
in docs/data/bench_bench_suspension.json).  A run that stops (a SolverFailure, a
refused gap) is reported with its status and the time it reached.
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import subprocess
import sys
import tempfile

import numpy as np
from tools.bench import harness

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "data" / "suspension_scale.json"

#: (label, count, area fraction, H)
SERIES = [("series", n, 0.1, 4.0) for n in (1, 6, 15, 30)]
TARGETS = [("target", 6, 0.05, 8.0), ("target", 30, 0.3, 8.0)]


def case_dict(count: int, phi: float, H: float, t_end: float) -> dict:
    return {"flow": {"Re": 0.0, "Ca": 0.2},
            "channel": {"H": H},
            "suspension": {"count": count, "area_fraction": phi, "seed": 1},
            "mesh": {"surface_nodes": 48},
            "time": {"t_end": t_end},
            "output": {"interval": 0.25, "fields_interval": 0.0, "plots": False}}


def one_scene(count: int, phi: float, H: float, t_end: float) -> dict:
    """Run one scene in this process; the dict of its figures."""
    import time

    from almansi.config import case_from_dict
    from almansi.errors import LinearSolverError, NewtonFailure, SolverFailure
    from almansi.geometry.gaps import thinnest_gaps
    from almansi.simulation import Simulation, remeshing

    with tempfile.TemporaryDirectory() as tmp:
        case = case_from_dict(case_dict(count, phi, H, t_end), base_dir=pathlib.Path(tmp))
    sim = Simulation(case)
    attempts: list[tuple[float, bool]] = []   # (wall seconds, first after a remesh)
    remesh_wall: list[float] = []
    orig_attempt, orig_remesh = sim._attempt, remeshing.remesh_now
    seen = [0]                               # remeshes before the last attempt began

    def attempt(*a, **k):
        first = sim.remeshes > seen[0]
        seen[0] = sim.remeshes
        t = time.perf_counter()
        try:
            return orig_attempt(*a, **k)
        finally:
            attempts.append((time.perf_counter() - t, first))

    def remesh(*a, **k):
        t = time.perf_counter()
        try:
            return orig_remesh(*a, **k)
        finally:
            remesh_wall.append(time.perf_counter() - t)
    sim._attempt, remeshing.remesh_now = attempt, remesh
    min_gap, max_area = math.inf, 0.0
    status, message = "completed", ""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    wall_after1 = cpu_after1 = None
    try:
        while sim.state.t < t_end - 1e-9:
            if wall_after1 is None and sim.state.t >= 1.0:
                wall_after1, cpu_after1 = time.perf_counter(), time.process_time()
            sim.advance_to(min(t_end, sim.state.t + sim.dt))
            mesh = sim.problem.mesh
            polys = [sim.state.X[s] for s in mesh.surfaces]
            for g in thinnest_gaps(polys, mesh.L, mesh.H):
                min_gap = min(min_gap, g.width)
            row = sim.row(wall0)
            max_area = max(max_area, max(abs(row[f"p{k}_area_error"]) for k in range(count)))
    except (SolverFailure, NewtonFailure, LinearSolverError) as exc:
        status, message = "stopped", f"{type(exc).__name__}: {exc}"
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    reached = sim.state.t
    a = np.asarray([w for w, _ in attempts])
    first = np.asarray([f for _, f in attempts], bool)
    steps_wall = float(a[~first].sum())
    after_wall = float(a[first].sum())
    res = dict(count=count, area_fraction=phi, H=H, L=case.channel.L,
               surface_nodes=case.mesh.surface_nodes, t_end=t_end, status=status,
               message=message, reached=reached, steps=int(sim.state.step),
               rejected=int(sim.rejected), remeshes=int(sim.remeshes),
               factorizations=int(sim.newton.total_factorizations),
               triangles=int(sim.problem.mesh.n_triangles), unknowns=int(sim.problem.n),
               wall_s=wall, cpu_s=cpu,
               wall_per_shear_time=wall / max(reached, 1e-12),
               cpu_per_shear_time=cpu / max(reached, 1e-12),
               steps_wall_s=steps_wall, remesh_wall_s=float(sum(remesh_wall)),
               after_remesh_wall_s=after_wall,
               ordinary_step_median_s=float(np.median(a[~first])) if (~first).any() else None,
               after_remesh_median_s=float(np.median(a[first])) if first.any() else None,
               remesh_median_s=float(np.median(remesh_wall)) if remesh_wall else None,
               min_gap=None if math.isinf(min_gap) else float(min_gap),
               max_area_error=float(max_area))
    if wall_after1 is not None and reached > 1.0:
        res["wall_per_shear_time_after_1"] = (wall0 + wall - wall_after1) / (reached - 1.0)
        res["cpu_per_shear_time_after_1"] = (cpu0 + cpu - cpu_after1) / (reached - 1.0)
    return res


def in_subprocess(count, phi, H, t_end) -> dict:
    code = ("import json, sys; from tools.bench.bench_suspension import one_scene; "
            f"print('RESULT ' + json.dumps(one_scene({count}, {phi}, {H}, {t_end})))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                       text=True)
    for line in r.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    # a scene that cannot be set up or meshed (no place for the periodic cut, say) is a
    # row of the table too: what stopped it is the result
    last = (r.stderr.strip().splitlines() or ["no output"])[-1]
    return dict(count=count, area_fraction=phi, H=H, status="error", message=last)


def report(rows: list[dict]) -> None:
    print(f"{'scene':7} {'N':>3} {'phi':>5} {'H':>4} {'L':>6} {'tri':>6} {'t':>5} "
          f"{'steps':>5} {'rem':>4} {'wall/T':>7} {'cpu/T':>7} {'after1':>7} "
          f"{'steps%':>6} {'remesh%':>7} {'1st%':>5} {'gap':>6} {'area':>8}")
    for r in rows:
        if r["status"] == "error":
            print(f"{r['scene']:7} {r['count']:3d} {r['area_fraction']:5.2f} {r['H']:4.0f}  "
                  f"not run: {r['message'][:120]}")
            continue
        tot = max(r["wall_s"], 1e-12)
        gap = "-" if r["min_gap"] is None else f"{r['min_gap']:.3f}"
        print(f"{r['scene']:7} {r['count']:3d} {r['area_fraction']:5.2f} {r['H']:4.0f} "
              f"{r['L']:6.2f} {r['triangles']:6d} {r['reached']:5.2f} {r['steps']:5d} "
              f"{r['remeshes']:4d} {r['wall_per_shear_time']:7.1f} "
              f"{r['cpu_per_shear_time']:7.1f} "
              f"{r.get('wall_per_shear_time_after_1', float('nan')):7.1f} "
              f"{100 * r['steps_wall_s'] / tot:6.0f} {100 * r['remesh_wall_s'] / tot:7.0f} "
              f"{100 * r['after_remesh_wall_s'] / tot:5.0f} {gap:>6} "
              f"{r['max_area_error']:8.1e}" + ("" if r["status"] == "completed"
                                               else f"  {r['status']}: {r['message'][:80]}"))
    series = [r for r in rows if r["scene"] == "series" and r["status"] != "error"
              and r["reached"] >= 1.0]
    if len(series) >= 2:
        n = np.log([r["count"] for r in series])
        c = np.log([r["cpu_per_shear_time"] for r in series])   # (a stopped run: to its stop)
        print(f"growth of the CPU seconds per shear time with N (series): "
              f"exponent {np.polyfit(n, c, 1)[0]:.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=3.0)
    ap.add_argument("--scenes", nargs="+", default=["series", "targets"],
                    choices=["series", "targets"])
    ap.add_argument("--counts", type=int, nargs="+", help="only these N of the series")
    harness.add_common(ap)
    a = ap.parse_args(argv)
    harness.apply_quick(a, t_end=0.1, counts=[1, 6], scenes=["series"])
    harness.record_output("bench_suspension", a)
    scenes = (SERIES if "series" in a.scenes else []) + (TARGETS if "targets" in a.scenes else [])
    if a.counts:
        scenes = [s for s in scenes if s[0] != "series" or s[1] in a.counts]
    in_subprocess(2, 0.1, 4.0, 0.02)        # fills the JIT cache: no scene pays compiling
    rows = []
    for label, count, phi, H in scenes:
        r = in_subprocess(count, phi, H, a.t_end) | {"scene": label}
        rows.append(r)
        print(f"  done: {label} N = {count}, phi = {phi}: {r['status']}"
              + (f" at t = {r['reached']:.3g}, {r['wall_s']:.0f} s" if "reached" in r
                 else f": {r['message'][:120]}"), flush=True)
    report(rows)
    if a.write:
        OUT.write_text(json.dumps(dict(command="python -m tools.bench.bench_suspension "
                                       + " ".join(sys.argv[1:]), machine=harness.machine(),
                                       rows=rows), indent=1))
        print(f"stored in {OUT}")


if __name__ == "__main__":
    main()
