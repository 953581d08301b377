"""Benchmark: the Ca sweep of Fig. 9 asked for an accuracy, against the shipped sweep.

Both sweeps run the ten capillary numbers of ``cases/ca_sweep/sweep.toml`` (Re = 0.125,
H/d = 8) with ``python -m almansi sweep --workers 2`` in a fresh process, one after the
other on the same machine:

``paper resolution``
    the shipped sweep: 150 surface nodes, each point to its steady stop (D and phi
    within 0.2% over 3 time units);
``accuracy 1e-3``
    the same points with ``[run] accuracy = 1e-3`` and nothing else set: each point
    chooses its mesh, tolerance and steady stop for its Ca (almansi/config/accuracy.py).

For each: the wall time of the whole sweep, and every point's steady D against
docs/data/ca_sweep_precise.csv (the issue's target: every point within 0.1%).

    python -m tools.bench.bench_sweep_accuracy [--only "accuracy 1e-3"] [--write]

``--write`` stores the rows in docs/data/bench_sweep_accuracy.json.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

from tools.bench.bench_point import BASE, VARIANTS
from tools.studies.accuracy_model import PRECISE, references

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "data" / "bench_sweep_accuracy.json"
SHIPPED = ROOT / "cases" / "ca_sweep"

#: the shipped sweep's case asked for an accuracy (no fields: a sweep point needs none)
REQUEST_CASE = BASE + VARIANTS["request"] + "\n[output]\nfields_interval = 0.0\n"


def run_sweep(folder: pathlib.Path) -> tuple[float, list[dict]]:
    """Run the sweep in ``folder``; its wall time and the rows of its sweep.csv."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "almansi", "sweep", str(folder / "sweep.toml"),
                    "--workers", "2", "--quiet"], check=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    with open(folder / "sweep" / "sweep.csv", newline="") as f:
        return wall, list(csv.DictReader(f))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", choices=("paper resolution", "accuracy 1e-3"),
                    default=None)
    ap.add_argument("--write", action="store_true")
    a = ap.parse_args(argv)
    names = a.only or ["accuracy 1e-3", "paper resolution"]
    ref = references()
    results = []
    with tempfile.TemporaryDirectory(prefix="almansi_bench_sweep_") as tmp:
        for name in names:
            folder = pathlib.Path(tmp) / name.replace(" ", "_")
            shutil.copytree(SHIPPED, folder, ignore=shutil.ignore_patterns("sweep", "run*"))
            if name == "accuracy 1e-3":
                (folder / "case.toml").write_text(REQUEST_CASE)
            wall, rows = run_sweep(folder)
            points = []
            for r in rows:
                ca = float(r["flow.Ca"])
                D = float(r["p0_D"]) if r.get("p0_D") not in (None, "") else float("nan")
                points.append(dict(Ca=ca, status=r["status"], D=D,
                                   D_error=abs(D / ref[ca] - 1) if ca in ref else None))
            worst = max(p["D_error"] for p in points if p["D_error"] is not None)
            results.append(dict(variant=name, wall_s=round(wall, 1), worst_D_error=worst,
                                points=points))
            print(f"{name}: {wall:.1f} s, worst D error {worst:.1e}", flush=True)
            for p in points:
                print(f"   Ca {p['Ca']:g}: {p['status']}, D {p['D']:.6f}, error "
                      f"{p['D_error']:.1e}", flush=True)
    if len(results) == 2:
        print(f"ratio {results[0]['variant']} / {results[1]['variant']}: "
              f"{results[0]['wall_s'] / results[1]['wall_s']:.2f}")
    if a.write:
        OUT.write_text(json.dumps({"command": "python -m tools.bench.bench_sweep_accuracy",
                                   "date": datetime.date.today().isoformat(),
                                   "reference": PRECISE.name, "rows": results},
                                  indent=1) + "\n")
        print(f"stored in {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
