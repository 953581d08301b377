"""The data and the fit of almansi's error model (almansi/config/accuracy.py).

One particle (Re = 0.125, H = 8, L = 16, element sizes of
almansi.validation.paper.mesh_keys) at Ca = 0.05, 0.2 and 0.5, over surface nodes x
``time.tol``, started as ``--start`` says: ``tank_treading`` (the default start of a
case with steady walls, and so of an accuracy request; runs in
docs/data/accuracy_runs_tt.json) or ``circle`` (unstressed, the walls started from
rest: the runs of 2026-12-18 in docs/data/accuracy_runs.json).  Each run goes to
``--t-end`` and keeps D(t) and phi(t) at every output time (0.5, the default interval),
so that any steady criterion can be replayed on it afterwards; its error is that of the
means of D and phi over the last :data:`WINDOW` time units against the converged
values of docs/data/ca_sweep_precise.csv (150 surface nodes, refined start-up, tol 1e-4,
steady to 0.1%).

    python -m tools.studies.accuracy_model --measure [--ca 0.05 0.2 0.5] [--nodes 32 48 64 100]
                                           [--tols 1e-3] [--t-end 20] [--trace transported]
                                           [--start tank_treading] [--runs FILE] [--workers 2]
    python -m tools.studies.accuracy_model --reuse OLD.json [--ca ...] [--nodes ...] [--tols ...]
    python -m tools.studies.accuracy_model --fit [--runs FILE ...]

``--fit`` fits the model almansi uses on the runs of both starts (see :func:`fit`).  The
tank-treading runs (2026-12-25) were made by ``--measure --start tank_treading
--workers 2`` with ``--nodes 32 48 64 100 --tols 1e-3`` and ``--nodes 32 48 64 --tols
1e-2``; a fit of every term on them alone chooses more nodes, not fewer
(docs/notes/2026-12-25-time-to-answer.md).

The circle runs were made by ``--measure --start circle --nodes 32 48 64 --tols 1e-3
1e-2`` (every Ca); their 100-node runs (tol 1e-3, every Ca) were taken from an earlier
set with ``--reuse docs/data/accuracy_runs_sample01.json --nodes 100`` (at 100 nodes the
steps, 414-510 to t = 20, were not capped by its sampling), their traces at every 0.5.
``--measure`` runs the missing points, ``--workers`` at a time (each alone in its
process), and adds them to the runs file: figures, step and Newton counts, CPU seconds
(``time.process_time``) and the traces.

``--fit`` reads that file and fits

    err(n, tol, Ca) = c(Ca) n^-p(Ca)  +  c_t(Ca) tol

where err is the larger relative error of the window means of D and phi (phi relative to
90 degrees).  At each Ca, p by least squares on log err (runs at tol <= 1e-3), kept in
:data:`P_RANGE`, then c the smallest that bounds every point (an envelope); log err is
interpolated linearly in log Ca between the fitted Ca.  c_t, per Ca, is the largest shift
of the means that another tol makes against tol = 1e-3 on the same mesh, over tol +
1e-3 (interpolated linearly in log Ca).  The
steady term K_S: the mean stop of almansi.simulation.steady replayed on every run, the
largest (error of the stopped means against the end's - their change) / their range.
It writes the constants, the points with their residuals and the replayed stops to
docs/data/accuracy_model.json and prints the constants as almansi/config/accuracy.py
holds them (tests/test_accuracy.py checks that they agree).
"""
from __future__ import annotations

import argparse
import csv
import json
import pathlib
import time

import numpy as np

from almansi.simulation.steady import PHI_SCALE

ROOT = pathlib.Path(__file__).resolve().parents[2]
RUNS = ROOT / "docs" / "data" / "accuracy_runs.json"
RUNS_TT = ROOT / "docs" / "data" / "accuracy_runs_tt.json"
#: The start whose replayed steady stops calibrate K_S (see :func:`fit`).
STEADY_START = "circle"
MODEL = ROOT / "docs" / "data" / "accuracy_model.json"
PRECISE = ROOT / "docs" / "data" / "ca_sweep_precise.csv"
WORK_PRECISION = ROOT / "docs" / "data" / "work_precision.json"
#: Sampling interval of the traces: the default output interval.  A run lands on every
#: output time, so sampling more often caps its step: an earlier set of runs, sampled
#: every 0.1 (docs/data/accuracy_runs_sample01.json), took at least 200 steps to t = 20
#: whatever the tolerance and so hid most of the time error at tol 3e-3 and 1e-2.
SAMPLE = 0.5


def references() -> dict[float, float]:
    """The converged steady D of docs/data/ca_sweep_precise.csv, by Ca."""
    with open(PRECISE, newline="") as f:
        return {float(r["flow.Ca"]): float(r["p0_D"]) for r in csv.DictReader(f)}


def one_run(ca: float, nodes: int, tol: float, t_end: float, trace: str | None = None,
            start: str = "circle") -> dict:
    """Run one point in this process; D(t) every SAMPLE time units (``trace``: another
    solver.stress_trace than the default; ``start``: start.shape)."""
    from almansi.simulation import Simulation
    from almansi.validation.paper import make_case, mesh_keys

    w0, c0 = time.perf_counter(), time.process_time()
    case = make_case(flow={"Re": 0.125, "Ca": ca}, mesh=mesh_keys(nodes),
                     time={"t_end": t_end, "tol": tol},
                     solver={} if trace is None else {"stress_trace": trace},
                     start={"shape": start})
    sim = Simulation(case)
    D, phi = [], []
    n = int(round(t_end / SAMPLE))
    for k in range(1, n + 1):
        sim.advance_to(k * SAMPLE)
        row = sim.row(w0)
        D.append(row["p0_D"])
        phi.append(row["p0_phi"])
    return dict(Ca=ca, nodes=nodes, tol=tol, t_end=t_end, sample=SAMPLE,
                stress_trace=case.solver.stress_trace, start=start,
                far_size=case.mesh.far_size, grading=case.mesh.grading,
                triangles=int(sim.problem.mesh.n_triangles), steps=int(sim.state.step),
                rejected=int(sim.rejected), newton=int(sim.newton_iterations),
                factorizations=int(sim.newton.total_factorizations),
                wall_s=time.perf_counter() - w0, cpu_s=time.process_time() - c0,
                D=[round(float(x), 8) for x in D], phi=[round(float(x), 5) for x in phi])


def window_mean(run: dict, window: float) -> float:
    D = np.asarray(run["D"])
    m = int(round(window / run["sample"]))
    return float(D[-m:].mean())


def start_of(run: dict) -> str:
    """The start.shape of a stored run (the runs before 2026-12-25 started from circles)."""
    return run.get("start", "circle")


def measure(args, runs_file: pathlib.Path) -> None:
    """Run the missing points, ``--workers`` at a time, each alone in its process, into
    ``runs_file``, which this process alone writes, after each point."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    data = json.loads(runs_file.read_text()) if runs_file.exists() else {"runs": []}
    default = "constrained"
    have = {(r["Ca"], r["nodes"], r["tol"], r["t_end"], r.get("stress_trace", default),
             start_of(r)) for r in data["runs"]}
    todo = [(ca, nodes, tol) for ca in args.ca for nodes in args.nodes for tol in args.tols
            if (ca, nodes, tol, args.t_end, args.trace or default, args.start) not in have]
    todo.sort(key=lambda p: -p[1])                   # the longest first
    ref = references()
    with ProcessPoolExecutor(max(1, args.workers)) as pool:
        futures = [pool.submit(one_run, ca, nodes, tol, args.t_end, args.trace, args.start)
                   for ca, nodes, tol in todo]
        for fut in as_completed(futures):
            r = fut.result()
            data["runs"].append(r)
            runs_file.write_text(json.dumps(data, indent=0) + "\n")
            err = window_mean(r, WINDOW) / ref[r["Ca"]] - 1
            print(f"Ca {r['Ca']:g} nodes {r['nodes']} tol {r['tol']:g} {r['stress_trace']}, "
                  f"{r['start']}: D(mean t>{args.t_end - WINDOW:g}) "
                  f"error {err:+.2e}, {r['steps']} steps, cpu {r['cpu_s']:.1f} s, "
                  f"wall {r['wall_s']:.1f} s", flush=True)


#: Window of the steady means (time units): about one period of the lasting oscillation.
WINDOW = 6.5
#: The fewest surface nodes the model is fitted on and chooses: at Ca = 0.5, 24 nodes
#: were both worse (7.6e-3) and dearer (507 steps, 95 CPU s to t = 20 at tol 1e-2) than
#: 48 (5e-4, 249 steps, 24 CPU s): the tips are refined and remeshed all the time
#: (docs/data/accuracy_runs_sample01.json).
NODES_MIN = 32
#: The loosest time.tol the model chooses, and the runs its steady term is calibrated on:
#: at tol 1e-2 the lasting oscillation is 2-5x larger than at 1e-3 and the early window
#: means drift (Ca = 0.05, 32 nodes: the mean stopped at t = 10.5 is 1.6e-3 off the mean
#: at t = 20, 5x its change at the stop), for 15% fewer steps.
TOL_MAX = 1e-3
#: The range the fitted order of the mesh term is kept in.
P_RANGE = (1.0, 2.0)
#: The mean-stop tolerances replayed on every trace to calibrate the steady term.
STEADY_TOLS = (3e-3, 1e-3, 3e-4, 1e-4, 5e-5)


def errors(run: dict, ref: dict) -> tuple[float, float]:
    """Relative errors of the last window's means of D and phi (phi relative to 90
    degrees) against the converged values (D, phi) of ``ref``."""
    m = int(round(WINDOW / run["sample"]))
    D = float(np.mean(run["D"][-m:]))
    phi = float(np.mean(run["phi"][-m:]))
    return abs(D / ref["D"] - 1), abs(phi - ref["phi"]) / PHI_SCALE


def replay_stop(run: dict, steady_tol: float, interval: float = 0.5):
    """Where the ``mean`` steady stop (almansi.simulation.steady) would end this run:
    (stop time, relative change of the means there, their error against the means of
    the end of the trace), or None if it does not stop before the end."""
    from almansi.simulation.steady import MeanSteadyWatch, mean_change
    watch = MeanSteadyWatch(1, steady_tol, WINDOW)
    k = int(round(interval / run["sample"]))
    T = (np.arange(len(run["D"])) + 1) * run["sample"]
    for i in range(k - 1, len(T), k):
        if watch.update({"time": T[i], "p0_D": run["D"][i], "p0_phi": run["phi"][i]}):
            sel = slice(k - 1, i + 1, k)
            st = mean_change(T[sel], np.c_[run["D"][sel]], np.c_[run["phi"][sel]], WINDOW)
            m = int(round(WINDOW / run["sample"]))
            Dend, Pend = np.mean(run["D"][-m:]), np.mean(run["phi"][-m:])
            err = max(abs(st["D"][0] / Dend - 1), abs(st["phi"][0] - Pend) / PHI_SCALE)
            return float(T[i]), float(st["change"][0]), float(err), float(st["range"][0])
    return None


def fit(runs_files=(RUNS, RUNS_TT)) -> dict:
    """Fit the model on the runs of ``runs_files`` and write docs/data/accuracy_model.json.

    The a priori terms (mesh and time) and the typical range bound the runs of both
    starts: a request starts tank-treading (the default for steady walls), the paper's
    cases from circles.  The steady term K_S is calibrated on the replayed stops of the
    circle runs only: after a tank-treading start the lasting oscillation is small and
    the window mean still drifts slowly at the stop (Ca = 0.5), an error that K_S x range
    does not describe (K_S = 0.23 from those stops, which would make a request of 1e-3
    choose 80-100 nodes; docs/notes/2026-12-25-time-to-answer.md)."""
    import csv as _csv
    runs = [r for f in runs_files for r in json.loads(pathlib.Path(f).read_text())["runs"]]
    with open(PRECISE, newline="") as f:
        ref = {float(r["flow.Ca"]): {"D": float(r["p0_D"]), "phi": float(r["p0_phi"])}
               for r in _csv.DictReader(f)}
    points = []
    for r in runs:
        if r["nodes"] < NODES_MIN or r.get("stress_trace", "constrained") != "constrained":
            continue          # kept in the runs file, outside the model (see NODES_MIN)
        eD, ePhi = errors(r, ref[r["Ca"]])
        m = int(round(WINDOW / r["sample"]))
        points.append(dict(Ca=r["Ca"], nodes=r["nodes"], tol=r["tol"], t_end=r["t_end"],
                           start=start_of(r),
                           D=float(np.mean(r["D"][-m:])), phi=float(np.mean(r["phi"][-m:])),
                           error_D=eD, error_phi=ePhi, error=max(eD, ePhi),
                           steps=r["steps"], cpu_s=round(r["cpu_s"], 2)))
    # the mesh term, per Ca, on the runs at tol <= 1e-3: log e = log c - p log n
    cas = sorted({q["Ca"] for q in points})
    log_c, p_exp = [], []
    for ca in cas:
        mesh = [q for q in points if q["tol"] <= 1e-3 and q["Ca"] == ca]
        A = np.array([[1.0, -np.log(q["nodes"])] for q in mesh])
        y = np.log([q["error"] for q in mesh])
        (lc, pe), *_ = np.linalg.lstsq(A, y, rcond=None)
        # the order kept within P_RANGE (the lasting oscillation falls at second order,
        # docs/notes/2026-12-16-memory-error.md; a steeper fit over a few noisy points
        # would promise too much on finer meshes), then the line raised to bound every
        # point (an envelope, not a mean)
        pe = float(np.clip(pe, *P_RANGE))
        log_c.append(float(max(y + pe * np.log([q["nodes"] for q in mesh]))))
        p_exp.append(pe)

    def mesh_term(q):
        x = np.log(q["Ca"])
        return float(np.exp(np.interp(x, np.log(cas), np.array(log_c)
                                      - np.array(p_exp) * np.log(q["nodes"]))))

    # the time term, per Ca: how far another tolerance moves the means from the run at
    # tol = 1e-3 on the same mesh, at most c_t (tol + 1e-3) if each has an error c_t tol
    base = {(q["Ca"], q["nodes"], q["start"]): q for q in points if q["tol"] == 1e-3}
    c_t = []
    for ca in cas:
        shifts = [max(abs(q["D"] - b["D"]) / b["D"], abs(q["phi"] - b["phi"]) / PHI_SCALE)
                  / (q["tol"] + 1e-3) for q in points
                  if q["Ca"] == ca and q["tol"] != 1e-3
                  and (b := base.get((q["Ca"], q["nodes"], q["start"])))]
        c_t.append(float(max([0.0] + shifts)))

    def time_term(q):
        return float(np.interp(np.log(q["Ca"]), np.log(cas), c_t)) * q["tol"]

    for q in points:
        q["model"] = mesh_term(q) + time_term(q)
        q["ratio"] = q["error"] / q["model"]
    safety = float(max(1.0, max(q["ratio"] for q in points)))
    # the steady term: error of the stopped window mean against the end's, per steady_tol
    stops = []
    for r in runs:
        if (r["nodes"] < NODES_MIN or r["tol"] > TOL_MAX or start_of(r) != STEADY_START
                or r.get("stress_trace", "constrained") != "constrained"):
            continue
        for s in STEADY_TOLS:
            hit = replay_stop(r, s)
            stops.append(dict(Ca=r["Ca"], nodes=r["nodes"], tol=r["tol"], steady_tol=s,
                              stop=None if hit is None else hit[0],
                              change=None if hit is None else hit[1],
                              error=None if hit is None else hit[2],
                              range=None if hit is None else hit[3]))
    # stops that leave a full window after them, so that the end's mean is independent
    done = [q for q in stops if q["stop"] is not None and q["stop"] <= 20 - WINDOW]
    k_s = float(max((q["error"] - q["change"]) / q["range"] for q in done)) if done else 1.0
    # the range of the means' window at the end of each run: log range = a + b log n +
    # c log tol by least squares (a typical range: the run measures its own)
    fitted = [r for r in runs if r["nodes"] >= NODES_MIN
              and r.get("stress_trace", "constrained") == "constrained"]
    m = int(round(WINDOW / SAMPLE))
    rng = np.array([max(np.ptp(r["D"][-m:]) / np.mean(r["D"][-m:]),
                        np.ptp(r["phi"][-m:]) / PHI_SCALE) for r in fitted])
    A = np.array([[1.0, np.log(r["nodes"]), np.log(r["tol"])] for r in fitted])
    (r_log, r_n, r_tol), *_ = np.linalg.lstsq(A, np.log(rng), rcond=None)
    r_log = float(r_log)
    model = dict(
        command="python -m tools.studies.accuracy_model --fit",
        runs=[str(pathlib.Path(f).resolve().relative_to(ROOT)) for f in runs_files],
        steady_start=STEADY_START,
        range_form="range = exp(r_log) nodes^r_n tol^r_tol (least squares on log range)",
        r_log=r_log, r_n=float(r_n), r_tol=float(r_tol),
        form=("err = safety * (exp(interp(log Ca, log ca_fit, log_c - p log nodes)) + "
              "interp(log Ca, log ca_fit, c_t) * tol) + change + k_s * range, with change "
              "and range those of the window means at the stop"),
        ca_fit=cas, log_c=log_c, p=p_exp, c_t=c_t, safety=safety, k_s=k_s,
        window=WINDOW, reference="docs/data/ca_sweep_precise.csv",
        points=points, stops=stops)
    MODEL.write_text(json.dumps(model, indent=1) + "\n")
    print("the constants of almansi/config/accuracy.py:")
    print(f"CA_FIT = {tuple(cas)}\nLOG_C = {tuple(round(v, 4) for v in log_c)}\n"
          f"P_FIT = {tuple(round(v, 4) for v in p_exp)}\n"
          f"C_T = {tuple(float(f'{v:.4g}') for v in c_t)}\n"
          f"SAFETY = {float(f'{safety:.4g}')!r}\nK_S = {float(f'{k_s:.4g}')!r}\n"
          f"R_LOG = {round(r_log, 4)!r}\nR_N = {round(float(r_n), 4)!r}\n"
          f"R_TOL = {round(float(r_tol), 4)!r}")
    for q in points:
        print(f"  {q['start']:>13} Ca {q['Ca']:g} n {q['nodes']} tol {q['tol']:g}: error {q['error']:.2e} "
              f"(D {q['error_D']:.2e}, phi {q['error_phi']:.2e}), model {q['model']:.2e}, "
              f"ratio {q['ratio']:.2f}")
    for q in stops:
        if q["stop"] is not None:
            print(f"  stop Ca {q['Ca']:g} n {q['nodes']} tol {q['tol']:g} steady_tol "
                  f"{q['steady_tol']:g}: t = {q['stop']:g}, change {q['change']:.1e}, "
                  f"error {q['error']:.1e}, range {q['range']:.1e}")
    return model


def reuse(path: pathlib.Path, args) -> None:
    """Add the runs of an earlier runs file (same Ca, nodes, tol, t_end) that this one
    lacks, their traces taken at every output time (every k-th sample), marked with the
    file they came from: for runs whose step the finer sampling did not cap."""
    data = json.loads(RUNS.read_text()) if RUNS.exists() else {"runs": []}
    have = {(r["Ca"], r["nodes"], r["tol"], r["t_end"]) for r in data["runs"]}
    for r in json.loads(path.read_text())["runs"]:
        key = (r["Ca"], r["nodes"], r["tol"], r["t_end"])
        if (r["Ca"] in args.ca and r["nodes"] in args.nodes and r["tol"] in args.tols
                and r["t_end"] == args.t_end and key not in have):
            k = int(round(SAMPLE / r["sample"]))
            r = dict(r, D=r["D"][k - 1::k], phi=r["phi"][k - 1::k], sample=SAMPLE,
                     reused_from=f"{path.name} (sampled every {r['sample']:g})")
            data["runs"].append(r)
            print(f"reused Ca {r['Ca']:g} nodes {r['nodes']} tol {r['tol']:g} from {path.name}")
    RUNS.write_text(json.dumps(data, indent=0) + "\n")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--measure", action="store_true")
    ap.add_argument("--fit", action="store_true")
    ap.add_argument("--ca", type=float, nargs="+", default=[0.05, 0.2, 0.5])
    ap.add_argument("--nodes", type=int, nargs="+", default=[32, 48, 64, 100])
    ap.add_argument("--tols", type=float, nargs="+", default=[1e-3])
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--trace", choices=["constrained", "transported"], default=None,
                    help="solver.stress_trace of the runs (default: almansi's; only "
                         "default-trace runs are fitted)")
    ap.add_argument("--start", choices=["circle", "tank_treading"], default="circle",
                    help="start.shape of the runs --measure makes")
    ap.add_argument("--runs", type=pathlib.Path, nargs="+", default=None,
                    help="runs file(s): where --measure adds its runs (default: that of "
                         "--start) and what --fit reads (default: both)")
    ap.add_argument("--workers", type=int, default=1, help="points run at a time")
    ap.add_argument("--reuse", type=pathlib.Path, default=None,
                    help="add these points from an earlier runs file instead of running them")
    args = ap.parse_args(argv)
    if args.reuse is not None:
        reuse(args.reuse, args)
    if args.measure:
        default = RUNS_TT if args.start == "tank_treading" else RUNS
        measure(args, args.runs[0] if args.runs else default)
    if args.fit:
        fit(tuple(args.runs or (RUNS, RUNS_TT)))


if __name__ == "__main__":
    main()
