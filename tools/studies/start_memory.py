"""Study of 2026-12-25, conclusion in docs/notes/2026-12-25-start-memory.md: which part of
a tank-treading start leaves the lasting oscillation of D.

A tank-treading start (``start.shape = "tank_treading"``, the default for steady walls)
puts each particle in the exact steady state of unbounded shear: an ellipse with the
uniform B that maps its circle onto it, the fluid in the linear shear flow.  The lasting
oscillation of D that the solid's memory error makes (period: half a material
revolution, docs/notes/2026-12-16-memory-error.md) is then made by what the discrete
start differs in from a discrete steady state.  This script runs one particle (the
single-particle case of the stress tests, almansi.validation.paper.scaled_case_table,
outputs every 0.25) to t = 30 under variants that each change one ingredient of the
start, and reports the range of D over t = 25-30 (absolute, and relative to D as the ca
stress test's criterion has it):

    python -m tools.studies.start_memory [--nodes 64] [--ca 0.02] [--only NAME ...]
                                         [--workers 2] [--write]
    python -m tools.studies.start_memory --report

``--write`` adds the rows to docs/data/start_memory.json (keyed by variant, Ca and
nodes).  A run takes 30-60 s at 64 nodes and about 5 min at 150 on one core.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "data" / "start_memory.json"

T_END, WINDOW, INTERVAL = 30.0, 5.0, 0.25
_H16 = {"channel": {"H": 16.0}, "particles": [{"center": [8.0, 8.0], "diameter": 1.0}]}

#: name -> (what it changes, case keys, start options); start options: ``equilibrate``
#: (almansi.simulation.engine.EQUILIBRATE), ``ca_factor`` (the ellipse and B of the exact
#: state at that factor times Ca: a start at the confined D instead of the unbounded one)
VARIANTS = {
    "default": ("nothing", {}, {}),
    "Stokes velocity": ("velocity and pressure of a Stokes step from the start (the "
                        "solid stress kept) instead of the linear shear", {},
                        {"equilibrate": True}),
    "linear shear velocity": ("the fluid and the particle start in the linear shear "
                              "flow (the start before 2026-12-25)", {},
                              {"equilibrate": False}),
    "Re=0": ("no inertia: the velocity follows the stress at once", {"flow": {"Re": 0.0}},
             {}),
    "Re=0, H=16": ("no inertia, twice the channel height (a 4x smaller confinement "
                   "correction to make)", {"flow": {"Re": 0.0}, **_H16}, {}),
    "Re=0, confined D": ("no inertia, the start at the confined D (the exact state of "
                         "1.031 Ca)", {"flow": {"Re": 0.0}}, {"ca_factor": 1.031}),
    "Re=0, curved": ("no inertia, curved surfaces", {"flow": {"Re": 0.0},
                                                      "mesh": {"curved_surfaces": True}}, {}),
    "Re=0, finer interior": ("no inertia, far size 0.25 and grading 0.05 (the surface "
                             "unchanged)", {"flow": {"Re": 0.0},
                                            "mesh": {"far_size": 0.25, "grading": 0.05}}, {}),
    "curved": ("curved surfaces (mesh.curved_surfaces)", {"mesh": {"curved_surfaces": True}},
               {}),
    "curved, Stokes velocity": ("curved surfaces and the Stokes velocity",
                                {"mesh": {"curved_surfaces": True}}, {"equilibrate": True}),
    "viscous solid 0.1": ("a Kelvin-Voigt solid, flow.viscosity_ratio = 0.1",
                          {"flow": {"viscosity_ratio": 0.1}}, {}),
}


def case_table(nodes: int, ca: float, keys: dict) -> dict:
    from almansi.validation.paper import scaled_case_table, with_keys
    d = with_keys(scaled_case_table(nodes, T_END, INTERVAL), flow={"Ca": ca})
    return with_keys(d, **keys)


def one(name: str, nodes: int, ca: float, work: str) -> dict:
    """Run variant ``name`` (in this process: the start options are module constants)."""
    import almansi.simulation.engine as engine
    import almansi.simulation.initial as initial
    from almansi.config import case_from_dict
    from almansi.io.results import read_timeseries
    from almansi.io.rundir import RunDirectory
    from almansi.physics.exact import tank_treading
    from almansi.simulation import run

    what, keys, opts = VARIANTS[name]
    saved = engine.EQUILIBRATE, initial.tank_treading
    engine.EQUILIBRATE = opts.get("equilibrate", engine.EQUILIBRATE)
    factor = opts.get("ca_factor", 1.0)
    if factor != 1.0:
        initial.tank_treading = lambda c: tank_treading(c * factor)
    try:
        out = pathlib.Path(work) / f"{name.replace(' ', '_').replace(',', '')}_{nodes}_{ca:g}"
        t0 = time.perf_counter()
        summary = run(case_from_dict(case_table(nodes, ca, keys), source="start_memory"),
                      RunDirectory.create(out, force=True), quiet=True)
        wall = time.perf_counter() - t0
    finally:
        engine.EQUILIBRATE, initial.tank_treading = saved
    ts = read_timeseries(out)
    t, D = ts["time"], ts["p0_D"]
    w = t >= T_END - WINDOW - 1e-9
    row = dict(variant=name, changes=what, Ca=ca, nodes=nodes, status=summary.get("status"),
               steps=int(summary.get("steps", 0)), wall_s=round(wall, 1),
               D=float(D[w].mean()), D_range=float(np.ptp(D[w])),
               D_range_rel=float(np.ptp(D[w]) / D[w].mean()))
    print(f"{name:>24} Ca {ca:g}, {nodes} nodes: D {row['D']:.6f}, range {row['D_range']:.2e} "
          f"({row['D_range_rel']:.2e} of D), {row['steps']} steps, {wall:.0f} s", flush=True)
    return row


def store(rows: list) -> None:
    """Add ``rows`` to the record (a row per variant, Ca and nodes; re-read first)."""
    old = json.loads(DATA.read_text())["rows"] if DATA.exists() else []
    key = lambda r: (r["variant"], r["Ca"], r["nodes"])       # noqa: E731
    merged = {key(r): r for r in old} | {key(r): r for r in rows}
    order = list(VARIANTS)
    DATA.write_text(json.dumps({
        "command": "python -m tools.studies.start_memory --nodes N --ca CA --write",
        "window": f"t = {T_END - WINDOW:g}-{T_END:g}",
        "rows": sorted(merged.values(), key=lambda r: (r["Ca"], r["nodes"],
                                                       order.index(r["variant"])))},
        indent=1) + "\n")


def table(rows: list) -> str:
    lines = ["| Ca | nodes | variant | D | D range | D range / D | steps |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['Ca']:g} | {r['nodes']} | {r['variant']} | {r['D']:.5f} | "
                     f"{r['D_range']:.2e} | {r['D_range_rel']:.2e} | {r['steps']} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=64)
    ap.add_argument("--ca", type=float, default=0.02)
    ap.add_argument("--only", nargs="+", choices=list(VARIANTS), default=None)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--report", action="store_true", help="print the stored rows as a table")
    a = ap.parse_args(argv)
    if a.report:
        print(table(json.loads(DATA.read_text())["rows"]))
        return
    work = a.workdir or tempfile.mkdtemp(prefix="almansi_start_memory_")
    names = a.only or list(VARIANTS)
    with ProcessPoolExecutor(max(1, a.workers)) as pool:
        rows = list(pool.map(one, names, [a.nodes] * len(names), [a.ca] * len(names),
                             [work] * len(names)))
    if a.write:
        store(rows)
        print(f"stored in {DATA.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
