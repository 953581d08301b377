"""The data and the fit of almansi's error model (almansi/config/accuracy.py).

One particle (Re = 0.125, H = 8, L = 16, from rest, element sizes of
almansi.validation.paper.mesh_keys) at Ca = 0.05, 0.2 and 0.5, over surface nodes x
``time.tol``.  Each run goes to ``--t-end`` and keeps D(t) every 0.1 time units, so that
any steady criterion can be replayed on it afterwards; its error is that of the mean of D
over the last ``--window`` time units against the converged value of
docs/data/ca_sweep_precise.csv (150 surface nodes, refined start-up, tol 1e-4, steady to
0.1%).

    python -m tools.studies.accuracy_model --measure [--ca 0.05 0.2 0.5] [--nodes 32 48 64 100]
                                           [--tols 1e-3] [--t-end 20] [--resume]
    python -m tools.studies.accuracy_model --fit      # fit the model, write docs/data/accuracy_model.json

``--measure`` runs the missing (Ca, nodes, tol) points one after the other in this
process (one core) and stores them in docs/data/accuracy_runs.json: figures, step and
Newton counts, CPU seconds (``time.process_time``) and the D(t) trace.  ``--fit`` reads
that file and fits, by least squares on log error,

    err(n, tol, Ca) = c(Ca) n^-p(Ca)  +  c_t tol

(at each Ca p fitted by least squares and kept in [1, 2], c then the smallest that bounds
every point; log err interpolated linearly in log Ca between them), where
err is the larger relative error of the window means of D and phi (phi relative to 90
degrees); it stores the fitted constants, the points it used and their residuals in
docs/data/accuracy_model.json, the file almansi/config/accuracy.py reads.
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
MODEL = ROOT / "docs" / "data" / "accuracy_model.json"
PRECISE = ROOT / "docs" / "data" / "ca_sweep_precise.csv"
WORK_PRECISION = ROOT / "docs" / "data" / "work_precision.json"
SAMPLE = 0.1


def references() -> dict[float, float]:
    """The converged steady D of docs/data/ca_sweep_precise.csv, by Ca."""
    with open(PRECISE, newline="") as f:
        return {float(r["flow.Ca"]): float(r["p0_D"]) for r in csv.DictReader(f)}


def one_run(ca: float, nodes: int, tol: float, t_end: float) -> dict:
    """Run one point in this process; D(t) every SAMPLE time units."""
    from almansi.simulation import Simulation
    from almansi.validation.paper import make_case, mesh_keys

    w0, c0 = time.perf_counter(), time.process_time()
    case = make_case(flow={"Re": 0.125, "Ca": ca}, mesh=mesh_keys(nodes),
                     time={"t_end": t_end, "tol": tol})
    sim = Simulation(case)
    D, phi = [], []
    n = int(round(t_end / SAMPLE))
    for k in range(1, n + 1):
        sim.advance_to(k * SAMPLE)
        row = sim.row(w0)
        D.append(row["p0_D"])
        phi.append(row["p0_phi"])
    return dict(Ca=ca, nodes=nodes, tol=tol, t_end=t_end, sample=SAMPLE,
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


def measure(args) -> None:
    data = json.loads(RUNS.read_text()) if RUNS.exists() else {"runs": []}
    have = {(r["Ca"], r["nodes"], r["tol"], r["t_end"]) for r in data["runs"]}
    ref = references()
    for ca in args.ca:
        for nodes in args.nodes:
            for tol in args.tols:
                key = (ca, nodes, tol, args.t_end)
                if key in have:
                    continue
                r = one_run(ca, nodes, tol, args.t_end)
                data["runs"].append(r)
                RUNS.write_text(json.dumps(data, indent=0) + "\n")
                err = window_mean(r, 6.7) / ref[ca] - 1
                print(f"Ca {ca:g} nodes {nodes} tol {tol:g}: D(mean t>{args.t_end - 6.7:g}) "
                      f"error {err:+.2e}, {r['steps']} steps, cpu {r['cpu_s']:.1f} s, "
                      f"wall {r['wall_s']:.1f} s", flush=True)


#: Window of the steady means (time units): about one period of the lasting oscillation.
WINDOW = 6.5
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


def fit() -> dict:
    """Fit the model on docs/data/accuracy_runs.json and write docs/data/accuracy_model.json."""
    import csv as _csv
    runs = json.loads(RUNS.read_text())["runs"]
    with open(PRECISE, newline="") as f:
        ref = {float(r["flow.Ca"]): {"D": float(r["p0_D"]), "phi": float(r["p0_phi"])}
               for r in _csv.DictReader(f)}
    points = []
    for r in runs:
        eD, ePhi = errors(r, ref[r["Ca"]])
        m = int(round(WINDOW / r["sample"]))
        points.append(dict(Ca=r["Ca"], nodes=r["nodes"], tol=r["tol"], t_end=r["t_end"],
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

    # the time term: how far another tolerance moves the means from the run at tol =
    # 1e-3 on the same mesh, at most c_t (tol + 1e-3) if each has an error c_t tol
    base = {(q["Ca"], q["nodes"]): q for q in points if q["tol"] == 1e-3}
    shifts = [max(abs(q["D"] - b["D"]) / b["D"], abs(q["phi"] - b["phi"]) / PHI_SCALE)
              / (q["tol"] + 1e-3)
              for q in points if q["tol"] != 1e-3 and (b := base.get((q["Ca"], q["nodes"])))]
    c_t = float(max([0.0] + shifts))
    for q in points:
        q["model"] = mesh_term(q) + c_t * q["tol"]
        q["ratio"] = q["error"] / q["model"]
    safety = float(max(1.0, max(q["ratio"] for q in points)))
    # the steady term: error of the stopped window mean against the end's, per steady_tol
    stops = []
    for r in runs:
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
    model = dict(
        command="python -m tools.studies.accuracy_model --fit",
        form=("err = safety * (exp(interp(log Ca, log ca_fit, log_c - p log nodes)) + "
              "c_t * tol) + change + k_s * range, with change and range those of the "
              "window means at the stop"),
        ca_fit=cas, log_c=log_c, p=p_exp, c_t=c_t, safety=safety, k_s=k_s,
        window=WINDOW, reference="docs/data/ca_sweep_precise.csv",
        points=points, stops=stops)
    MODEL.write_text(json.dumps(model, indent=1) + "\n")
    print("the constants of almansi/config/accuracy.py:")
    print(f"CA_FIT = {tuple(cas)}\nLOG_C = {tuple(round(v, 4) for v in log_c)}\n"
          f"P_FIT = {tuple(round(v, 4) for v in p_exp)}\nC_T = {float(f'{c_t:.4g}')!r}\n"
          f"SAFETY = {float(f'{safety:.4g}')!r}\nK_S = {float(f'{k_s:.4g}')!r}")
    for q in points:
        print(f"  Ca {q['Ca']:g} n {q['nodes']} tol {q['tol']:g}: error {q['error']:.2e} "
              f"(D {q['error_D']:.2e}, phi {q['error_phi']:.2e}), model {q['model']:.2e}, "
              f"ratio {q['ratio']:.2f}")
    for q in stops:
        if q["stop"] is not None:
            print(f"  stop Ca {q['Ca']:g} n {q['nodes']} tol {q['tol']:g} steady_tol "
                  f"{q['steady_tol']:g}: t = {q['stop']:g}, change {q['change']:.1e}, "
                  f"error {q['error']:.1e}, range {q['range']:.1e}")
    return model


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--measure", action="store_true")
    ap.add_argument("--fit", action="store_true")
    ap.add_argument("--ca", type=float, nargs="+", default=[0.05, 0.2, 0.5])
    ap.add_argument("--nodes", type=int, nargs="+", default=[32, 48, 64, 100])
    ap.add_argument("--tols", type=float, nargs="+", default=[1e-3])
    ap.add_argument("--t-end", type=float, default=20.0)
    args = ap.parse_args(argv)
    if args.measure:
        measure(args)
    if args.fit:
        fit()


if __name__ == "__main__":
    main()
