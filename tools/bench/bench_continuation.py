"""The Ca sweep of Fig. 9 from rest and with continuation, side by side.

The points of ``cases/ca_sweep/sweep.toml`` (each stops at its steady state:
``time.steady_tol`` over ``time.steady_window``), run twice one after another in this
process (no dask, so that the CPU seconds are this process's): every point from rest
(``continuation = false``), then the same sweep with ``continuation = true`` (the median
Ca from rest, every other point from the final state of its neighbour towards the
median, its stress rescaled so that B is kept; :mod:`almansi.simulation.sweep`).  For
each point: steps, CPU and wall seconds, the time it stopped at, the steady D and phi,
and the continued point's D against the cold start's and both against
``docs/data/ca_sweep_precise.csv`` (the same sweep steady to 0.1% with a refined
start-up and a 10x tighter time tolerance).  A short warm-up run fills the JIT cache
first.

    python -m tools.bench.bench_continuation [--nodes 150] [--ca 0.65 0.5 ...] \\
        [--scratch DIR] [--cold-from JSON] [--write]

``--write`` stores the table in ``docs/data/continuation.json``; ``--cold-from`` takes
the cold points from such a record instead of running them again (same nodes and Ca).
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import pathlib
import shutil
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
CASE = ROOT / "cases" / "ca_sweep" / "case.toml"
SWEEP = ROOT / "cases" / "ca_sweep" / "sweep.toml"
PRECISE = ROOT / "docs" / "data" / "ca_sweep_precise.csv"
OUT = ROOT / "docs" / "data" / "continuation.json"

from almansi.config import read_toml, toml_value  # noqa: E402
from almansi.simulation import sweep as sweeps  # noqa: E402
from tools.bench.harness import machine  # noqa: E402


def precise_D() -> dict[float, float]:
    with open(PRECISE, newline="") as fh:
        return {float(r["flow.Ca"]): float(r["p0_D"]) for r in csv.DictReader(fh)}


def write_sweep(folder: pathlib.Path, cas, nodes: int, continuation: bool) -> pathlib.Path:
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(CASE, folder / "case.toml")
    lines = ['base = "case.toml"', f"continuation = {toml_value(continuation)}",
             "[parameters]", f'"flow.Ca" = {toml_value(list(cas))}']
    if nodes != 150:
        lines.append(f'"mesh.surface_nodes" = [{nodes}]')
    lines.append('"output.plots" = [false]')
    (folder / "sweep.toml").write_text("\n".join(lines) + "\n")
    return folder / "sweep.toml"


def run_timed(path: pathlib.Path) -> dict:
    """Run a sweep serially; per point CPU and wall seconds from a wrapped run_point."""
    cpu: dict[str, float] = {}
    original = sweeps.run_point

    def timed(case, out, retry_on=()):
        t = time.process_time()
        try:
            return original(case, out, retry_on=retry_on)
        finally:
            cpu[pathlib.Path(out).name] = time.process_time() - t

    sweep = sweeps.load_sweep(path)
    sweeps.run_point = timed
    c0, w0 = time.process_time(), time.perf_counter()
    try:
        rows = sweeps.run_sweep(sweep, serial=True, force=True)
    finally:
        sweeps.run_point = original
    cpu_total, wall_total = time.process_time() - c0, time.perf_counter() - w0
    points = {}
    for p, r in zip(sweep.points, rows):
        s = json.loads((p.path / "summary.json").read_text())
        src = r.get("start")
        points[p.case.flow.Ca] = dict(
            status=r["status"], start=None if src is None else pathlib.Path(src).name,
            steps=s["steps"], rejected=s["rejected_steps"], final_time=s["final_time"],
            cpu_seconds=round(cpu[p.name], 2), wall_seconds=round(s["wall_seconds"], 2),
            D=s["particles"][0]["D"], phi=s["particles"][0]["phi"],
            area_error=s["particles"][0]["area_error"], message=s["message"])
    return dict(points=points, cpu_seconds=round(cpu_total, 1),
                wall_seconds=round(wall_total, 1),
                steps=sum(v["steps"] for v in points.values()))


def warm_up(scratch: pathlib.Path) -> None:
    """A few steps of the case at 24 nodes: the JIT cache is filled before timing."""
    from almansi.config import load_case, override_case
    from almansi.io.rundir import RunDirectory
    from almansi.simulation.loop import run
    case = override_case(load_case(CASE), ["mesh.surface_nodes=24", "time.t_end=0.05",
                                           "output.plots=false", "output.interval=0.05"])
    run(case, RunDirectory.create(scratch / "warm", force=True), quiet=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=150, help="surface nodes (default 150)")
    ap.add_argument("--ca", type=float, nargs="+", default=None,
                    help="capillary numbers (default: those of cases/ca_sweep/sweep.toml)")
    ap.add_argument("--scratch", type=pathlib.Path, default=None,
                    help="folder of the two sweeps (default: a temporary one)")
    ap.add_argument("--cold-from", type=pathlib.Path, default=None,
                    help="a record of this script whose cold points are reused")
    ap.add_argument("--write", action="store_true", help=f"write {OUT.relative_to(ROOT)}")
    a = ap.parse_args(argv)
    cas = a.ca or read_toml(SWEEP)["parameters"]["flow.Ca"]
    scratch = a.scratch or pathlib.Path(tempfile.mkdtemp(prefix="continuation-"))
    warm_up(scratch)
    if a.cold_from is not None:
        old = json.loads(a.cold_from.read_text())
        assert old["surface_nodes"] == a.nodes, "the record is of another mesh"
        cold = dict(old["totals"]["cold"], points={r["Ca"]: r["cold"] for r in old["points"]},
                    measured=old["date"])
        assert set(cold["points"]) == set(cas), "the record has other Ca"
    else:
        cold = run_timed(write_sweep(scratch / "cold", cas, a.nodes, False))
    cont = run_timed(write_sweep(scratch / "continued", cas, a.nodes, True))
    ref = precise_D()
    table = []
    for ca in sorted(cas):
        c, k = cold["points"][ca], cont["points"][ca]
        row = dict(Ca=ca, start=k["start"],
                   cold=c, continued=k,
                   D_rel_diff=(k["D"] - c["D"]) / c["D"],
                   phi_diff_deg=k["phi"] - c["phi"])
        if ca in ref:
            row["cold_vs_precise"] = (c["D"] - ref[ca]) / ref[ca]
            row["continued_vs_precise"] = (k["D"] - ref[ca]) / ref[ca]
        table.append(row)

    print(f"Ca sweep at {a.nodes} surface nodes, {len(cas)} points, one after another")
    print(f"{'Ca':>6} {'from':>12} {'steps':>11} {'CPU s':>13} {'t stop':>11} "
          f"{'D cold':>9} {'D cont':>9} {'dD/D':>9} {'cold-prec':>9} {'cont-prec':>9}")
    for r in table:
        c, k = r["cold"], r["continued"]
        src = (r["start"] or "rest").replace("flow.Ca=", "Ca ").split(",")[0]
        print(f"{r['Ca']:6.3g} {src:>12} {c['steps']:5d} {k['steps']:5d} "
              f"{c['cpu_seconds']:6.1f} {k['cpu_seconds']:6.1f} "
              f"{c['final_time']:5.2f} {k['final_time']:5.2f} {c['D']:9.5f} {k['D']:9.5f} "
              f"{r['D_rel_diff']:9.2e} {r.get('cold_vs_precise', float('nan')):9.2e} "
              f"{r.get('continued_vs_precise', float('nan')):9.2e}")
    for name, s in (("cold", cold), ("continued", cont)):
        print(f"{name:>10}: {s['steps']} steps, {s['cpu_seconds']:.1f} CPU s, "
              f"{s['wall_seconds']:.1f} wall s")
    worst = max(abs(r["D_rel_diff"]) for r in table)
    print(f"largest |D continued - D cold| / D cold: {worst:.2e} "
          f"(steady_tol {read_toml(CASE)['time']['steady_tol']:g})")
    record = dict(
        what="Fig. 9 Ca sweep (cases/ca_sweep), every point from rest against continuation",
        command="python -m tools.bench.bench_continuation"
                + ("" if a.nodes == 150 else f" --nodes {a.nodes}")
                + ("" if a.ca is None else " --ca " + " ".join(f"{x:g}" for x in cas))
                + " --write",
        date=datetime.date.today().isoformat(), surface_nodes=a.nodes, machine=machine(),
        layout="one chain up from the smallest Ca (almansi.simulation.sweep)",
        cold_measured=cold.get("measured", datetime.date.today().isoformat()),
        totals=dict(cold={k: cold[k] for k in ("steps", "cpu_seconds", "wall_seconds")},
                    continued={k: cont[k] for k in ("steps", "cpu_seconds", "wall_seconds")}),
        largest_D_rel_diff=worst, points=table)
    if a.write:
        OUT.write_text(json.dumps(record, indent=1) + "\n")
        print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
