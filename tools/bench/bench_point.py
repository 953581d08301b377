"""Benchmark: the time to one steady answer, from the command line, side by side.

The point of the speed target: one particle, Ca = 0.2, Re = 0.125, H/d = 8 (L = 16),
asked for D within 0.1% of its converged value (docs/data/ca_sweep_precise.csv).  Each
variant is a case file run as a user runs it, ``python -m almansi run case.toml --quiet``
in a fresh process with a warm JIT cache (a warm-up run first), and timed from process
start to exit; the variants alternate, ``--repeats`` times each, and the medians are
reported with the steps, the stop time and the error of the reported steady D:

``request``
    ``[run] accuracy = 1e-3``, nothing else: what almansi chooses now;
``request, no plots``
    the same with ``output.plots = false`` (the figures at the end of the run);
``paper resolution``
    150 surface nodes (far size 0.25, grading 0.2), the Ca sweep's steady stop (D and
    phi within 0.2% over 3 time units), the default start: the way to this answer
    before accuracy requests.

    python -m tools.bench.bench_point [--repeats 3] [--only request ...] [--write]

``--write`` stores the rows in docs/data/bench_point.json.
"""
from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

from tools.studies.accuracy_model import references

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "data" / "bench_point.json"

BASE = """[flow]
Re = 0.125
Ca = 0.2

[channel]
H = 8.0
L = 16.0

[[particles]]
center = [8.0, 4.0]
diameter = 1.0
"""
VARIANTS = {
    "request": "\n[run]\naccuracy = 1e-3\n",
    "request, no plots": "\n[run]\naccuracy = 1e-3\n\n[output]\nplots = false\n",
    "paper resolution": ("\n[mesh]\nsurface_nodes = 150\nfar_size = 0.25\ngrading = 0.2\n"
                         "\n[time]\nt_end = 40.0\nsteady_tol = 2e-3\nsteady_window = 3.0\n"),
}


def run_once(case: pathlib.Path, out: pathlib.Path) -> dict:
    """Run ``case`` in a fresh process; wall seconds and what summary.json says."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "almansi", "run", str(case), "--out", str(out),
                    "--force", "--quiet"], check=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    s = json.loads((out / "summary.json").read_text())
    acc = s.get("accuracy") or {}
    D = acc["particles"][0]["D"] if acc else s["particles"][0]["D"]
    return dict(wall_s=wall, run_wall_s=s["wall_seconds"], steps=s["steps"],
                stop_time=s["final_time"], D=D, status=s["status"],
                nodes=(acc.get("settings") or {}).get("mesh.surface_nodes"))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", nargs="+", choices=list(VARIANTS), default=None)
    ap.add_argument("--write", action="store_true")
    a = ap.parse_args(argv)
    names = a.only or list(VARIANTS)
    ref = references()[0.2]
    with tempfile.TemporaryDirectory(prefix="almansi_bench_point_") as tmp:
        tmp = pathlib.Path(tmp)
        cases = {}
        for k, name in enumerate(names):
            cases[name] = tmp / f"case{k}.toml"
            cases[name].write_text(BASE + VARIANTS[name])
        run_once(cases[names[0]], tmp / "warmup")             # fills the JIT cache
        runs = {name: [] for name in names}
        for rep in range(a.repeats):
            for name in names:
                r = run_once(cases[name], tmp / f"run{names.index(name)}")
                runs[name].append(r)
                print(f"{name:>18} #{rep + 1}: {r['wall_s']:.1f} s ({r['steps']} steps, "
                      f"stop at t = {r['stop_time']:g}, D {r['D']:.6f})", flush=True)
    rows = []
    for name in names:
        rs = runs[name]
        last = rs[-1]
        rows.append(dict(variant=name, wall_s_median=statistics.median(r["wall_s"] for r in rs),
                         wall_s=[round(r["wall_s"], 2) for r in rs],
                         run_wall_s_median=statistics.median(r["run_wall_s"] for r in rs),
                         steps=last["steps"], stop_time=last["stop_time"],
                         nodes=last["nodes"], D=last["D"],
                         D_error=abs(last["D"] / ref - 1), status=last["status"]))
    base = rows[0]["wall_s_median"]
    print(f"\nD reference {ref} (docs/data/ca_sweep_precise.csv)")
    print("| variant | wall (s), median | of the first | in the run (s) | steps | stop at t "
          "| D error |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['variant']} | {r['wall_s_median']:.1f} | {r['wall_s_median'] / base:.2f} "
              f"| {r['run_wall_s_median']:.1f} | {r['steps']} | {r['stop_time']:g} | "
              f"{r['D_error']:.1e} |")
    if a.write:
        OUT.write_text(json.dumps({"command": "python -m tools.bench.bench_point",
                                   "date": datetime.date.today().isoformat(),
                                   "repeats": a.repeats, "D_reference": ref, "rows": rows},
                                  indent=1) + "\n")
        print(f"stored in {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
