"""Rheology of one elastic particle in the sheared channel (Re = 0): the rigid limit
against confinement, and the intrinsic viscosity and N1 against Ca.

    python -m tools.validate.rheology [--nodes 64] [--quick] [--write] [--parts ca] [--workers 2]
    python -m tools.validate.rheology --report [--write]

``confinement``: Ca = 1e-3 (nearly rigid) in H/d = 4, 8, 16, 32 (L = 2H), the intrinsic
viscosity [eta] = (eta_eff - 1) / phi averaged over the second half of the run, and its
extrapolation to unbounded shear by a straight line in (d/H)^2 through the two widest
channels (the wall correction of a force-free particle's stresslet falls as (d/H)^2);
the unbounded 2-D rigid-disc value is 2.  ``ca``: Ca = 0.02, 0.1, 0.2, 0.5 and 1.0 at H/d = 8, 16 and
32, and at each Ca [eta] and N1 / phi extrapolated to unbounded shear as above.
Averages and their batch-means errors as in summary.json (almansi/io/rheology.py).
``--parts`` reruns one study and keeps the stored record of the other; ``--workers``
runs that many cases at a time.

``--write`` stores docs/data/rheology_confinement.json and docs/data/rheology_ca.json
and regenerates the table in docs/validation.md between ``<!-- rheology:start -->`` and
``<!-- rheology:end -->``; ``--quick`` runs 24 surface nodes to t = 1 at two points of
each study, a check of the script.
"""
from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from almansi import __version__
from almansi.config import Case, case_from_dict
from almansi.io.rheology import rheology_averages
from almansi.physics.exact import tank_treading_rheology
from almansi.validation.runs import integrate
from tools.validate.docs import replace_between, update_page

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "data"
PAGE = ROOT / "docs" / "validation.md"
BEGIN, END = "<!-- rheology:start -->", "<!-- rheology:end -->"


def one(H: float, Ca: float, nodes: int, t_end: float) -> dict:
    """One particle (d = 1) at the centre of a channel H x 2H at Re = 0: the averages
    over the second half of the run."""
    case = case_from_dict({
        "flow": {"Re": 0.0, "Ca": Ca}, "channel": {"H": H, "L": 2 * H},
        "particles": [{"center": [H, H / 2]}],
        "mesh": {"surface_nodes": nodes, "far_size": 0.5, "grading": 0.3},
        "time": {"t_end": t_end, "dt": 0.01}}, source="validate.rheology")
    t0 = time.perf_counter()
    _, s, _ = integrate(case, sample=0.1)
    wall = time.perf_counter() - t0
    r = rheology_averages(s, t_from=t_end / 2)
    return dict(H=H, Ca=Ca, intrinsic_viscosity=r["intrinsic_viscosity"],
                intrinsic_viscosity_err=r["intrinsic_viscosity_err"], N1=r["N1"],
                N1_err=r["N1_err"], N1_over_phi=r["N1"] / (np.pi / 4 / (2 * H * H)),
                D=float(np.mean(s["p0_D"][s["time"] >= t_end / 2])),
                t_from=r["t_from"], t_to=r["t_to"], wall_seconds=wall)


def extrapolate(rows: list[dict], key: str = "intrinsic_viscosity") -> float:
    """``key`` ([eta] by default) at d/H -> 0: the line in (d/H)^2 through the two widest
    channels."""
    a, b = sorted(rows, key=lambda r: r["H"])[-2:]
    xa, xb = 1 / a["H"] ** 2, 1 / b["H"] ** 2
    ya, yb = a[key], b[key]
    return float(yb - xb * (ya - yb) / (xa - xb))


def unbounded(rows: list[dict]) -> list[dict]:
    """At each Ca with two or more channel heights: [eta] and N1 / phi extrapolated."""
    out = []
    for Ca in sorted({r["Ca"] for r in rows}):
        at = [r for r in rows if r["Ca"] == Ca]
        if len({r["H"] for r in at}) >= 2:
            out.append(dict(Ca=Ca, intrinsic_viscosity=extrapolate(at),
                            N1_over_phi=extrapolate(at, "N1_over_phi"), D=extrapolate(at, "D")))
    return out


def render(conf: dict, ca: dict) -> str:
    """The markdown tables of the two records."""
    lines = [f"Rigid limit (Ca = {conf['rows'][0]['Ca']:g}, Re = 0, {conf['nodes']} surface "
             f"nodes, L = 2H; averages over t in [{conf['rows'][0]['t_from']:g}, "
             f"{conf['rows'][0]['t_to']:g}]; `{conf['command']}`, {conf['date']}, "
             f"{conf['total_seconds']:.0f} s):", "",
             "| H / d | [eta] | error | N1 / phi | wall (s) |", "|---|---|---|---|---|"]
    for r in conf["rows"]:
        lines.append(f"| {r['H']:g} | {r['intrinsic_viscosity']:.4f} | "
                     f"{r['intrinsic_viscosity_err']:.1e} | {r['N1_over_phi']:.4f} | "
                     f"{r['wall_seconds']:.0f} |")
    lines += ["", f"Extrapolated to unbounded shear (line in (d/H)^2 through the two widest "
                  f"channels): [eta] = {conf['extrapolated']:.4f} (the 2-D rigid disc: 2).",
              "", f"Against Ca (H/d = {', '.join(f'{h:g}' for h in sorted({r['H'] for r in ca['rows']}))}, "
                  f"{ca['nodes']} surface nodes; `{ca['command']}`, {ca['date']}, "
                  f"{ca['total_seconds']:.0f} s{', ' + ca['stress_trace'] + ' stress trace' if 'stress_trace' in ca else ''}):", "",
              "| Ca | H / d | D | [eta] | error | N1 | N1 error | N1 / phi | wall (s) |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(ca["rows"], key=lambda r: (r["Ca"], r["H"])):
        lines.append(f"| {r['Ca']:g} | {r['H']:g} | {r['D']:.4f} | {r['intrinsic_viscosity']:.4f} | "
                     f"{r['intrinsic_viscosity_err']:.1e} | {r['N1']:.3e} | "
                     f"{r['N1_err']:.1e} | {r['N1_over_phi']:.4f} | {r['wall_seconds']:.0f} |")
    ext = unbounded(ca["rows"])
    if ext:
        lines += ["", "Extrapolated to unbounded shear at each Ca (line in (d/H)^2 through the "
                      "two widest channels), against the exact steady state of a neo-Hookean "
                      "disc in unbounded shear (almansi.physics.exact.tank_treading: "
                      "D = Ca / sqrt(1 + Ca^2), [eta] = 2 (1 - Ca^2), N1 / phi = 8 Ca):", "",
                  "| Ca | D | exact | [eta] | exact | N1 / phi | exact |",
                  "|---|---|---|---|---|---|---|"]
        for r in ext:
            x = tank_treading_rheology(r["Ca"])
            D = f"{r['D']:.5f}" if "D" in r else "-"
            lines.append(f"| {r['Ca']:g} | {D} | {x['D']:.5f} | {r['intrinsic_viscosity']:.4f} | "
                         f"{x['intrinsic_viscosity']:.4f} | {r['N1_over_phi']:.4f} | "
                         f"{x['N1_over_phi']:.4f} |")
    return "\n".join(lines) + "\n"


def _one(args):
    return one(*args)


def run_cases(cases, workers: int, say) -> list[dict]:
    """``one`` for each (H, Ca, nodes, t_end) of ``cases``, ``workers`` at a time."""
    rows = []
    with ProcessPoolExecutor(workers) as pool:
        for r in pool.map(_one, cases):
            say(r)
            rows.append(r)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m tools.validate.rheology",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=64)
    ap.add_argument("--quick", action="store_true", help="24 nodes to t = 1: a check")
    ap.add_argument("--parts", nargs="+", choices=("confinement", "ca"),
                    default=["confinement", "ca"],
                    help="the studies to run (with --write the other's record is kept)")
    ap.add_argument("--workers", type=int, default=1, help="cases run at a time")
    ap.add_argument("--write", action="store_true",
                    help="store docs/data/rheology_*.json and regenerate docs/validation.md")
    ap.add_argument("--report", action="store_true",
                    help="only regenerate the table from the stored records (with --write)")
    a = ap.parse_args(argv)
    if a.report:
        table = render(json.loads((DATA / "rheology_confinement.json").read_text()),
                       json.loads((DATA / "rheology_ca.json").read_text()))
        return 0 if update_page(PAGE, lambda old: replace_between(old, BEGIN, END, table),
                                write=a.write) else 1
    if a.quick and a.write:
        ap.error("--quick checks that the script runs; its figures are no result to --write")
    nodes = 24 if a.quick else a.nodes
    heights = (4.0, 8.0) if a.quick else (4.0, 8.0, 16.0, 32.0)
    ca_heights = (8.0,) if a.quick else (8.0, 16.0, 32.0)
    cas = (0.1, 0.5) if a.quick else (0.02, 0.1, 0.2, 0.5, 1.0)
    t_rigid, t_ca = (1.0, 1.0) if a.quick else (4.0, 12.0)
    cmd = f"python -m tools.validate.rheology --nodes {nodes} --write"
    stamp = dict(command=cmd, nodes=nodes, almansi_version=__version__,
                 date=datetime.date.today().isoformat(),
                 stress_trace=Case().solver.stress_trace)

    def rigid(r):
        print(f"H/d = {r['H']:g}: [eta] = {r['intrinsic_viscosity']:.5f} +- "
              f"{r['intrinsic_viscosity_err']:.1e}, N1/phi = {r['N1_over_phi']:.5f} "
              f"({r['wall_seconds']:.0f} s)", flush=True)

    def soft(r):
        print(f"Ca = {r['Ca']:g}, H/d = {r['H']:g}: D = {r['D']:.4f}, [eta] = "
              f"{r['intrinsic_viscosity']:.5f}, N1 = {r['N1']:.4e} ({r['wall_seconds']:.0f} s)",
              flush=True)

    if "confinement" in a.parts:
        t0 = time.perf_counter()
        rows = run_cases([(H, 1e-3, nodes, t_rigid) for H in heights], a.workers, rigid)
        conf = dict(stamp, rows=rows, extrapolated=extrapolate(rows),
                    total_seconds=time.perf_counter() - t0)
    else:
        conf = json.loads((DATA / "rheology_confinement.json").read_text())
    if "ca" in a.parts:
        t0 = time.perf_counter()
        rows = run_cases([(H, Ca, nodes, t_ca) for H in ca_heights for Ca in cas],
                         a.workers, soft)
        ca = dict(stamp, rows=rows, unbounded=unbounded(rows),
                  total_seconds=time.perf_counter() - t0)
    else:
        ca = json.loads((DATA / "rheology_ca.json").read_text())
    table = render(conf, ca)
    print(table)
    if a.write:
        if "confinement" in a.parts:
            (DATA / "rheology_confinement.json").write_text(json.dumps(conf, indent=1))
        if "ca" in a.parts:
            (DATA / "rheology_ca.json").write_text(json.dumps(ca, indent=1))
        update_page(PAGE, lambda old: replace_between(old, BEGIN, END, table), write=True)


if __name__ == "__main__":
    raise SystemExit(main())
