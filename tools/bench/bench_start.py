"""The Ca sweep of Fig. 9 from circles and from the tank-treading state, side by side.

The points of ``cases/ca_sweep/sweep.toml`` (each stops at its steady state:
``time.steady_tol`` over ``time.steady_window``) run twice, one sweep after the other in
this process (serially, no dask, so that the CPU seconds are this process's): every
point from unstressed circles with the walls started from rest (``start.shape =
"circle"``, the default until 2026-12-18), then from the exact steady state of unbounded
shear (``"tank_treading"``, what the default ``auto`` chooses for these points).  For each
point: steps, CPU and wall seconds, the time it stopped at, the steady D and phi, and D
against ``docs/data/ca_sweep_precise.csv`` (steady to 0.1%, a refined start-up and a
10x tighter time tolerance).  A short warm-up run fills the JIT cache first.

    python -m tools.bench.bench_start [--nodes 150] [--ca 0.65 0.5 ...] [--write]

``--write`` stores the table in ``docs/data/start_shape_sweep.json``.
"""
from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import shutil
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "docs" / "data" / "start_shape_sweep.json"

from almansi.config import read_toml, toml_value  # noqa: E402
from tools.bench.bench_continuation import CASE, SWEEP, precise_D, run_timed, warm_up  # noqa: E402
from tools.bench.harness import machine  # noqa: E402

SHAPES = ("circle", "tank_treading")


def write_sweep(folder: pathlib.Path, cas, nodes: int, shape: str) -> pathlib.Path:
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(CASE, folder / "case.toml")
    lines = ['base = "case.toml"', "[parameters]", f'"flow.Ca" = {toml_value(list(cas))}',
             f'"start.shape" = ["{shape}"]', '"output.plots" = [false]']
    if nodes != 150:
        lines.append(f'"mesh.surface_nodes" = [{nodes}]')
    (folder / "sweep.toml").write_text("\n".join(lines) + "\n")
    return folder / "sweep.toml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=150, help="surface nodes (default 150)")
    ap.add_argument("--ca", type=float, nargs="+", default=None,
                    help="capillary numbers (default: those of cases/ca_sweep/sweep.toml)")
    ap.add_argument("--scratch", type=pathlib.Path, default=None)
    ap.add_argument("--write", action="store_true", help=f"write {OUT.relative_to(ROOT)}")
    a = ap.parse_args(argv)
    cas = a.ca or read_toml(SWEEP)["parameters"]["flow.Ca"]
    scratch = a.scratch or pathlib.Path(tempfile.mkdtemp(prefix="start-shape-"))
    warm_up(scratch)
    runs = {s: run_timed(write_sweep(scratch / s, cas, a.nodes, s)) for s in SHAPES}
    ref = precise_D()
    table = []
    for ca in sorted(cas):
        row = dict(Ca=ca, **{s: runs[s]["points"][ca] for s in SHAPES})
        if ca in ref:
            for s in SHAPES:
                row[f"{s}_vs_precise"] = (row[s]["D"] - ref[ca]) / ref[ca]
        table.append(row)
    print(f"Ca sweep at {a.nodes} surface nodes, {len(cas)} points, one after another")
    print(f"{'Ca':>6} {'steps c/t':>11} {'CPU s c/t':>13} {'t stop c/t':>11} "
          f"{'D circle':>9} {'D tt':>9} {'c-prec':>9} {'t-prec':>9}")
    for r in table:
        c, k = r["circle"], r["tank_treading"]
        print(f"{r['Ca']:6.3g} {c['steps']:5d} {k['steps']:5d} {c['cpu_seconds']:6.1f} "
              f"{k['cpu_seconds']:6.1f} {c['final_time']:5.2f} {k['final_time']:5.2f} "
              f"{c['D']:9.5f} {k['D']:9.5f} {r.get('circle_vs_precise', float('nan')):9.2e} "
              f"{r.get('tank_treading_vs_precise', float('nan')):9.2e}")
    for s in SHAPES:
        print(f"{s:>14}: {runs[s]['steps']} steps, {runs[s]['cpu_seconds']:.1f} CPU s, "
              f"{runs[s]['wall_seconds']:.1f} wall s")
    record = dict(
        what="Fig. 9 Ca sweep (cases/ca_sweep), every point from circles and from the "
             "tank-treading state",
        command="python -m tools.bench.bench_start"
                + ("" if a.nodes == 150 else f" --nodes {a.nodes}")
                + ("" if a.ca is None else " --ca " + " ".join(f"{x:g}" for x in cas))
                + " --write",
        date=datetime.date.today().isoformat(), surface_nodes=a.nodes, machine=machine(),
        totals={s: {k: runs[s][k] for k in ("steps", "cpu_seconds", "wall_seconds")}
                for s in SHAPES},
        points=table)
    if a.write:
        OUT.write_text(json.dumps(record, indent=1) + "\n")
        print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
