"""Study of 2026-12-16, conclusion in docs/notes/2026-12-16-memory-error.md: where the lasting oscillation of D in tank-treading comes from: the solid's memory.

The solid stress is the only record of the undeformed circle.  An error in it acts as a
changed rest shape, which the tank-treading material carries round: D then oscillates
at half the revolution period of the material (about 6.7 time units at Ca = 0.2), and,
once the walls stop, the particle relaxes to a shape that is not round.  This script
measures both, for one particle (Ca = 0.2, Re = 0.125, H = 8, L = 16, from rest, the
element sizes scaled with the surface nodes as almansi.validation.paper.mesh_keys does) under
variants that each change one ingredient of the discretization:

    D range   relative range of D over t = 25-30 (the walls running to t = 30)
    rest D    D at t = 25 after the walls stopped at t = 15 (0 for a perfect memory)

    python -m tools.studies.memory_error [--nodes 64] [--only NAME ...] [--write]
    python -m tools.studies.memory_error --report      # the stored rows as a markdown table
    python -m tools.studies.memory_error --only default --stop-times 0.5 2 5 15 [--write]

``--write`` stores the rows in docs/data/memory_error.json (64 nodes) or
docs/data/memory_error_<nodes>.json; the table and the reading of it are in
docs/stability.md (ca).  Each run takes about a minute at 64 nodes on one core.

The start-up variants of 2026-12-17 (:data:`STARTUP`, docs/notes/2026-12-17-startup-cure.md)
shorten the refined start-up, tighten the time tolerance for the first time units only
(``startup_tol``: time.tol x factor before a time, through
almansi.simulation.engine.STARTUP_TOL_FACTOR / STARTUP_TOL_TIME) or start in the developed
shear flow; each row then also holds the steps and wall time to t = 1, 2 and 5, and when
and after how many steps the Ca sweep's steady stop (0.2% over 3 time units) would have
ended the run, the cost that counts for the sweep:

    python -m tools.studies.memory_error --nodes 150 --tag startup --workers 2 --write \
        --only default "2x start-up to 1" ...
    python -m tools.studies.memory_error --nodes 150 --tag startup --report
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import subprocess
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "data" / "memory_error.json"

from almansi.config import case_from_dict
from almansi.io.rundir import RunDirectory, read_timeseries
from almansi.simulation import engine, run
from almansi.simulation.loop import SteadyWatch
from almansi.validation.paper import mesh_keys, scaled_case_table as base_case, with_keys

#: name -> (what it changes, case keys replaced); mesh keys are added to mesh_keys(nodes)
VARIANTS = {
    "default": ("nothing", {}),
    "Re=0": ("Stokes limit (no inertia, no elastic waves)", {"flow": {"Re": 0.0}}),
    "shear start": ("fluid started in the developed shear flow",
                    {"channel": {"initial_flow": "shear"}}),
    "tol 1e-4": ("10x tighter time tolerance", {"time": {"tol": 1e-4}}),
    "constrained trace": ("trace of tau fixed by det B = 1",
                          {"solver": {"stress_trace": "constrained"}}),
    "supg 0.5": ("SUPG added to the jump penalty", {"experimental": {"supg": 0.5}}),
    "jump penalty x3": ("3x the gradient-jump penalty", {"solver": {"stress_jump_penalty": 0.3}}),
    "neo_hookean": ("upper-convected law", {"flow": {"law": "neo_hookean"}}),
    "no surface relax": ("surface nodes move only normally", {"mesh": {"surface_relax": 0.0}}),
    "centered normals": ("surface normal from the chord between the neighbours",
                         {"experimental": {"surface_normals": "centered"}}),
    "finer interior": ("far size 0.25, grading 0.05: the surface unchanged, about 1.6x "
                       "the solid triangles", {"mesh": {"far_size": 0.25, "grading": 0.05}}),
    "1.5x surface nodes": ("1.5x the surface nodes, far size unchanged", {"nodes": 1.5}),
    "2x surface nodes": ("2x the surface nodes, far size unchanged", {"nodes": 2.0}),
    "curved surfaces": ("quadratic surface edges, isoparametric triangles along them",
                        {"mesh": {"curved_surfaces": True}}),
    "curved, 1.5x nodes": ("curved surfaces and 1.5x the surface nodes",
                           {"nodes": 1.5, "mesh": {"curved_surfaces": True}}),
    "tank-treading start": ("start in the exact steady state of unbounded shear, fluid "
                            "in the developed shear flow",
                            {"start": {"shape": "tank_treading"},
                             "channel": {"initial_flow": "shear"}}),
    "tank-treading start, Re=0": ("the tank-treading start in the Stokes limit",
                                  {"start": {"shape": "tank_treading"}, "flow": {"Re": 0.0}}),
    "Ca 0.5": ("Ca = 0.5 (sharper tips)", {"flow": {"Ca": 0.5}}),
    "Ca 0.5, curved": ("Ca = 0.5 on curved surfaces",
                       {"flow": {"Ca": 0.5}, "mesh": {"curved_surfaces": True}}),
    "2x start-up": ("start-up to t = 5 on 2x the surface nodes (mesh.startup_refine = 2)",
                    {"mesh": {"startup_refine": 2.0}}),
    "Ca 0.5, 2x start-up": ("Ca = 0.5, start-up on 2x the surface nodes",
                            {"flow": {"Ca": 0.5}, "mesh": {"startup_refine": 2.0}}),
    "Ca 0.1, 2x start-up": ("Ca = 0.1, start-up on 2x the surface nodes",
                            {"flow": {"Ca": 0.1}, "mesh": {"startup_refine": 2.0}}),
    "Ca 0.1, 2x start-up, tol 1e-4": ("Ca = 0.1, start-up on 2x the surface nodes, "
                                      "10x tighter time tolerance",
                                      {"flow": {"Ca": 0.1}, "mesh": {"startup_refine": 2.0},
                                       "time": {"tol": 1e-4}}),
    "Ca 0.5, 2x nodes": ("Ca = 0.5 with 2x the surface nodes", {"flow": {"Ca": 0.5}, "nodes": 2.0}),
    "Ca 0.65, 2x nodes": ("Ca = 0.65 with 2x the surface nodes",
                          {"flow": {"Ca": 0.65}, "nodes": 2.0}),
}


def _startup(refine_to=None, tol_to=None, shear=False, tol_all=False, refine_from=None) -> dict:
    """Keys of a start-up variant: 2x surface nodes to t = ``refine_to``, time.tol / 10 for
    the steps before ``tol_to`` (``startup_tol``: engine.STARTUP_TOL_*), or everywhere."""
    keys: dict = {}
    if refine_to is not None:
        keys["mesh"] = {"startup_refine": 2.0, "startup_time": refine_to}
    if tol_to is not None:
        keys["startup_tol"] = (0.1, tol_to)
    if refine_from is not None:
        keys["startup_from"] = refine_from
    if tol_all:
        keys["time"] = {"tol": 1e-4}
    if shear:
        keys["channel"] = {"initial_flow": "shear"}
    return keys


#: the start-up variants of 2026-12-17 (docs/notes/2026-12-17-startup-cure.md)
STARTUP = {
    "2x start-up to 0.5": ("2x surface nodes to t = 0.5", _startup(0.5)),
    "2x start-up to 1": ("2x surface nodes to t = 1", _startup(1.0)),
    "2x start-up to 2": ("2x surface nodes to t = 2", _startup(2.0)),
    "2x start-up, tol 1e-4": ("2x surface nodes to t = 5, time.tol = 1e-4 throughout",
                              _startup(5.0, tol_all=True)),
    "2x start-up 0.25 to 1": ("2x surface nodes from t = 0.25 to 1 (the impulsive start "
                              "on the case's mesh)", _startup(1.0, refine_from=0.25)),
    "tol 1e-4 to 0.5": ("time.tol / 10 for t < 0.5", _startup(tol_to=0.5)),
    "tol 1e-4 to 1": ("time.tol / 10 for t < 1", _startup(tol_to=1.0)),
    "tol 1e-4 to 2": ("time.tol / 10 for t < 2", _startup(tol_to=2.0)),
    "tol 1e-4 to 5": ("time.tol / 10 for t < 5", _startup(tol_to=5.0)),
    "tol 3e-3 to 1": ("time.tol x 3 for t < 1 (fewer start-up steps)",
                      {"startup_tol": (3.0, 1.0)}),
    "2x start-up to 1, tol 1e-4 to 1": ("2x surface nodes and time.tol / 10 to t = 1",
                                        _startup(1.0, 1.0)),
    "2x start-up to 2, tol 1e-4 to 2": ("2x surface nodes and time.tol / 10 to t = 2",
                                        _startup(2.0, 2.0)),
    "shear start, 2x start-up to 1": ("developed shear flow, 2x surface nodes to t = 1",
                                      _startup(1.0, shear=True)),
    "shear start, 2x start-up to 1, tol 1e-4 to 1": (
        "developed shear flow, 2x surface nodes and time.tol / 10 to t = 1",
        _startup(1.0, 1.0, shear=True)),
}
VARIANTS.update(STARTUP)
#: the same at the other Ca of the sweep's range
for _ca in (0.02, 0.1, 0.5):
    for _name in ("default", "2x start-up to 1", "2x start-up 0.25 to 1", "2x start-up to 2", "tol 1e-4 to 1",
                  "2x start-up to 1, tol 1e-4 to 1", "2x start-up to 2, tol 1e-4 to 2",
                  "2x start-up, tol 1e-4"):
        _what, _keys = VARIANTS[_name]
        VARIANTS[f"Ca {_ca:g}: {_name}"] = (f"Ca = {_ca:g}, {_what}",
                                          {**_keys, "flow": {"Ca": _ca}})
T_RUN, T_STOP, T_REST, WINDOW = 30.0, 15.0, 25.0, 5.0
#: the steady stop of the Ca sweep (cases/ca_sweep/case.toml)
SWEEP_STEADY, SWEEP_WINDOW = 2e-3, 3.0


def case_table(nodes: int, keys: dict, stop: float | None, t_end: float) -> dict:
    """The single-particle case of the stress tests with the variant's keys (``nodes``:
    a factor on the surface nodes, the far size kept; ``startup_tol`` is not a case key,
    see :func:`one`) and the walls stopped at ``stop``."""
    keys = dict(keys)
    keys.pop("startup_tol", None)
    keys.pop("startup_from", None)
    n = int(round(nodes * keys.pop("nodes", 1.0)))
    d = base_case(n, t_end, interval=0.25)
    d["mesh"]["far_size"] = mesh_keys(nodes)["far_size"]
    d = with_keys(d, **keys)
    if stop is not None:
        d["channel"]["stop_time"] = stop
    return d


def sweep_stop(t, D, phi, start: float) -> float | None:
    """The time at which the Ca sweep's steady stop (cases/ca_sweep/case.toml: D and phi
    within SWEEP_STEADY over SWEEP_WINDOW, outputs every 0.5, the window opened after a
    refined start-up) would end this run; None: not by t = 30."""
    watch = SteadyWatch(1, SWEEP_STEADY, SWEEP_WINDOW)
    for ti, Di, pi in zip(t, D, phi):
        if abs(ti / 0.5 - round(ti / 0.5)) > 1e-6 or ti <= 0:
            continue
        if ti < start - 1e-9:
            watch.reset()
        elif watch.update({"time": ti, "p0_D": Di, "p0_phi": pi}):
            return float(ti)
    return None


def one(name: str, nodes: int, work: pathlib.Path) -> dict:
    """Both runs of a variant (the walls running to t = 30; stopped at t = 15, to 25)."""
    what, keys = VARIANTS[name]
    factor, t_tol = keys.get("startup_tol", (1.0, 0.0))
    saved = engine.STARTUP_TOL_FACTOR, engine.STARTUP_TOL_TIME, engine.STARTUP_REFINE_FROM
    engine.STARTUP_TOL_FACTOR, engine.STARTUP_TOL_TIME = factor, t_tol
    engine.STARTUP_REFINE_FROM = keys.get("startup_from", 0.0)
    try:
        row = {"variant": name, "changes": what, "commit": commit()}
        for kind, stop, t_end in (("run", None, T_RUN), ("rest", T_STOP, T_REST)):
            d = case_table(nodes, keys, stop, t_end)
            out = work / f"{name.replace(' ', '_').replace(',', '').replace(':', '')}_{kind}"
            t0 = time.perf_counter()
            summary = run(case_from_dict(d, source="memory_error"),
                          RunDirectory.create(out, force=True), quiet=True)
            ts = read_timeseries(out)
            t, D = ts["time"], ts["p0_D"]
            row[f"{kind}_status"] = summary.get("status")
            row[f"{kind}_wall_s"] = time.perf_counter() - t0
            if kind == "run":
                w = t >= T_RUN - WINDOW - 1e-9
                row["surface_nodes"] = d["mesh"]["surface_nodes"]
                row["D"] = float(D[w].mean())
                row["D_range_rel"] = float(np.ptp(D[w]) / D[w].mean())
                row["steps"] = int(summary.get("steps", 0))
                for t_mark in (1.0, 2.0, 5.0):
                    k = int(np.argmin(abs(t - t_mark)))
                    row[f"steps_to_{t_mark:g}"] = int(ts["step"][k])
                    row[f"wall_to_{t_mark:g}"] = float(ts["wall_seconds"][k])
                start = d["mesh"].get("startup_time", 0.0) if d["mesh"].get(
                    "startup_refine", 1.0) > 1 else 0.0
                t_s = sweep_stop(t, D, ts["p0_phi"], start)
                row["sweep_stop_t"] = t_s
                if t_s is not None:
                    k = int(np.argmin(abs(t - t_s)))
                    row["sweep_stop_steps"] = int(ts["step"][k])
                    row["sweep_stop_wall_s"] = float(ts["wall_seconds"][k])
            else:
                row["D_at_stop"] = float(D[np.argmin(abs(t - T_STOP))])
                row["rest_D"] = float(D[-1])
    finally:
        (engine.STARTUP_TOL_FACTOR, engine.STARTUP_TOL_TIME,
         engine.STARTUP_REFINE_FROM) = saved
    return row


def rest_after(name: str, nodes: int, work: pathlib.Path, stops) -> dict:
    """``{stop time: rest D}``: the walls of the variant stopped at each of ``stops``,
    the rest D read 10 time units later."""
    keys = VARIANTS[name][1]
    out = {}
    for stop in stops:
        d = case_table(nodes, keys, stop, stop + 10.0)
        folder = work / f"{name.replace(' ', '_').replace(',', '').replace(':', '')}_stop{stop:g}"
        run(case_from_dict(d, source="memory_error"), RunDirectory.create(folder, force=True),
            quiet=True)
        out[f"{stop:g}"] = float(read_timeseries(folder)["p0_D"][-1])
        print(f"{name:>22}: walls stopped at t = {stop:g}: rest D {out[f'{stop:g}']:.3e}",
              flush=True)
    return out


def commit() -> str:
    """The commit of the code that runs (with ``+`` if its tree has changes)."""
    src = pathlib.Path(engine.__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(src), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(src), "status", "--porcelain", "-uno"],
                               capture_output=True, text=True).stdout.strip()
    except OSError:
        return ""
    return head + ("+" if dirty else "")


def show(r: dict) -> None:
    print(f"{r['variant']:>20}: D {r['D']:.5f}, range {r['D_range_rel']:.2e}, "
          f"rest D {r['rest_D']:.2e}, {r['steps']} steps "
          f"({r['run_wall_s'] + r['rest_wall_s']:.0f} s)", flush=True)


#: the mean D over t = 25-30 at 300 surface nodes (docs/data/memory_error_150.json)
D_300 = {0.2: 0.20390, 0.5: 0.46778}


def table(data: dict) -> str:
    """The stored rows as a markdown table."""
    if not any("steps_to_5" in r for r in data["rows"]):
        lines = [f"`{data['command']}`", "",
                 "| variant | what it changes | surface nodes | D | D range (rel.) | rest D "
                 "| steps to t = 30 |", "|---|---|---|---|---|---|---|"]
        for r in data["rows"]:
            lines.append(f"| {r['variant']} | {r['changes']} | {r['surface_nodes']} | "
                         f"{r['D']:.5f} | {r['D_range_rel']:.2e} | {r['rest_D']:.2e} | "
                         f"{r['steps']} |")
        return "\n".join(lines)
    lines = [f"`{data['command']}`", "",
             "| variant | D range (rel.) t = 25-30 | rest D | D | D - D(300) | steps to 1 / 5 "
             "/ 30 | sweep stop: t, steps | wall (s) run + rest |",
             "|---|---|---|---|---|---|---|---|"]
    for r in data["rows"]:
        ca = next((c for c in (0.02, 0.1, 0.5) if r["variant"].startswith(f"Ca {c:g}")), 0.2)
        ref = D_300.get(ca)
        dd = f"{r['D'] - ref:+.1e}" if ref else "-"
        stop = (f"{r['sweep_stop_t']:g}, {r['sweep_stop_steps']}"
                if r.get("sweep_stop_t") is not None else "not by 30")
        lines.append(f"| {r['variant']} | {r['D_range_rel']:.2e} | {r['rest_D']:.2e} | "
                     f"{r['D']:.5f} | {dd} | {r['steps_to_1']} / {r['steps_to_5']} / "
                     f"{r['steps']} | {stop} | {r['run_wall_s']:.0f} + "
                     f"{r['rest_wall_s']:.0f} |")
    return "\n".join(lines)


def record_path(nodes: int, tag: str = "") -> pathlib.Path:
    """Where the rows of a base resolution are stored (64 nodes: memory_error.json;
    ``tag``: memory_error_<nodes>_<tag>.json)."""
    if tag:
        return DATA.with_name(f"memory_error_{nodes}_{tag}.json")
    return DATA if nodes == 64 else DATA.with_name(f"memory_error_{nodes}.json")


def store(path: pathlib.Path, nodes: int, tag: str, row: dict) -> None:
    """Add ``row`` to the record at ``path`` (re-read: another run may have stored rows)."""
    stored = json.loads(path.read_text()) if path.exists() else {}
    rows = {r["variant"]: r for r in stored.get("rows", []) if stored.get("nodes") == nodes}
    rows[row["variant"]] = row
    path.parent.mkdir(parents=True, exist_ok=True)
    command = f"python -m tools.studies.memory_error --nodes {nodes} --write" + (
        f" --tag {tag}" if tag else "")
    path.write_text(json.dumps({"nodes": nodes, "command": command,
                                "rows": [rows[k] for k in VARIANTS if k in rows]}, indent=1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=64)
    ap.add_argument("--only", nargs="+", choices=list(VARIANTS), default=None)
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--tag", default="", help="store in memory_error_<nodes>_<tag>.json")
    ap.add_argument("--workers", type=int, default=1, help="variants run in parallel")
    ap.add_argument("--report", action="store_true", help="print the stored rows as a table")
    ap.add_argument("--stop-times", type=float, nargs="+", default=None,
                    help="only the rest runs, the walls stopped at each of these times "
                         "(rest D 10 time units later; stored as rest_D_by_stop)")
    a = ap.parse_args(argv)
    path = record_path(a.nodes, a.tag)
    if a.report:
        print(table(json.loads(path.read_text())))
        return
    work = pathlib.Path(a.workdir or tempfile.mkdtemp(prefix="almansi_memory_"))
    names = a.only or list(VARIANTS)
    if a.stop_times:
        for name in names:
            by_stop = rest_after(name, a.nodes, work, a.stop_times)
            if a.write:
                stored = json.loads(path.read_text()) if path.exists() else {"rows": []}
                row = next((r for r in stored["rows"] if r["variant"] == name),
                           {"variant": name, "changes": VARIANTS[name][0]})
                row["rest_D_by_stop"] = dict(row.get("rest_D_by_stop", {}), **by_stop)
                store(path, a.nodes, a.tag, row)
        return
    if a.workers <= 1:
        rows = (one(name, a.nodes, work) for name in names)
    else:
        pool = ProcessPoolExecutor(a.workers)
        rows = (f.result() for f in as_completed([pool.submit(one, n, a.nodes, work)
                                                  for n in names]))
    for row in rows:
        show(row)
        if a.write:
            store(path, a.nodes, a.tag, row)


if __name__ == "__main__":
    main()
