"""Many particles: the paper's two-particle run (section 3.5), finite Re (section 3.6),
a six-particle robustness run and the cost of a remesh.

Each part runs on its own and stores its figures in ``docs/data/multi_<part>.json``
(the cases: almansi.validation.paper);
``report`` turns whatever is stored into the markdown section of docs/validation.md
(between the ``multi`` markers) and the figures in docs/figures/.

    python -m tools.validate.validate_multi two     [--nodes 150] [--t-end 60] [--save-as two_long]
                                                                    # two particles
    python -m tools.validate.validate_multi single  [--nodes 150]   # its one-particle reference
    python -m tools.validate.validate_multi re      [--nodes 150]   # Re = 5, 10, 20, 50
    python -m tools.validate.validate_multi six     [--nodes 150]   # 6 particles, 50 shear times
    python -m tools.validate.validate_multi bench   [--nodes 150]   # remesh + projection vs a step
    python -m tools.validate.validate_multi report                  # regenerate the docs
    python -m tools.validate.validate_multi all     [--quick]       # every part, then the report

A part stores its figures only with ``--write`` (which then also regenerates the docs);
``report`` regenerates them only with ``--write`` (without it, it says whether
docs/validation.md is up to date).  ``--quick`` runs a part at 24 surface nodes to
t = 1 (the remesh benchmark after t = 0.2): a check of the script, no result, and not
allowed with ``--write``.

``--workdir DIR`` keeps the run directories; ``--resume`` continues a stopped run there
from its checkpoint, or extends a finished one to a later ``--t-end`` (wall times are
then those of all legs together).
"""
from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import sys
import tempfile
import time

import numpy as np

from almansi.config import Case, case_from_dict
from almansi.config.registry import STRESS_TRACES
from almansi.simulation import Simulation
from almansi.validation.paper import TARGETS, mesh_keys, two_particle_table
from almansi.validation.runs import run_or_resume
from tools.validate.docs import replace_between, update_page

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "data"
FIGS = ROOT / "docs" / "figures"
DOC = ROOT / "docs" / "validation.md"
COMMAND = "python -m tools.validate.validate_multi"
#: the trace of the solid stress of the Re runs unless --stress-trace says otherwise
DEFAULT_TRACE = Case().solver.stress_trace
BEGIN, END = "<!-- multi:begin -->", "<!-- multi:end -->"
#: surface nodes and end time of --quick (a check, not a result)
QUICK_NODES, QUICK_T = 24, 1.0


def _run(a, d: dict, out: pathlib.Path):
    """Run a case into ``out`` (or, with ``--resume``, continue its checkpoint there)."""
    if a.quick:
        d = dict(d, time={**d["time"], "t_end": min(d["time"]["t_end"], QUICK_T)})
    return run_or_resume(d, out, a.resume, source="validate_multi")


def _save(a, name: str, data: dict) -> None:
    """Print a part's figures; with ``--write`` store them and regenerate the docs."""
    if a.write:
        DATA.mkdir(parents=True, exist_ok=True)
        (DATA / f"multi_{name}.json").write_text(json.dumps(data, indent=1, default=float))
        print(f"stored in {DATA / f'multi_{name}.json'}")
    print(json.dumps({k: v for k, v in data.items() if not isinstance(v, list)}, indent=1,
                     default=float))


def part_two(a):
    d = two_particle_table(a.nodes, a.t_end, a.tol)
    out = pathlib.Path(a.workdir) / "two"
    summary, ts, wall = _run(a, d, out)
    p = summary["particles"]
    L = 8.0
    dx = abs(p[0]["x"] - p[1]["x"]) % L
    dx = min(dx, L - dx)
    t = ts["time"]
    at60 = np.flatnonzero(np.abs(t - 60.0) < 1e-9)
    _save(a, a.save_as, dict(nodes=a.nodes, tol=a.tol,
                      newton_tol=case_from_dict(d).newton_tolerance(), status=summary["status"],
                      message=summary["message"],
                      final_time=summary["final_time"], wall_seconds=wall,
                      wall_to_60=float(ts["wall_seconds"][at60[0]]) if at60.size else None,
                      steps=summary["steps"], remeshes=summary["remeshes"],
                      rejected=summary["rejected_steps"],
                      y0=p[0]["y"], y1=p[1]["y"], x_separation=dx, D0=p[0]["D"], D1=p[1]["D"],
                      phi0=p[0]["phi"], phi1=p[1]["phi"],
                      max_area_error=max(q["max_abs_area_error"] for q in p),
                      t=ts["time"].tolist(),
                      x0=ts["p0_x_unwrapped"].tolist(), x1=ts["p1_x_unwrapped"].tolist(),
                      y0_t=ts["p0_y"].tolist(), y1_t=ts["p1_y"].tolist(),
                      D0_t=ts["p0_D"].tolist(), D1_t=ts["p1_D"].tolist()))


def part_single(a):
    d = {"flow": {"Re": 0.1, "Ca": 0.25}, "channel": {"H": 4.0, "L": 4.0},
         "particles": [{"center": [2.0, 2.0]}], "mesh": mesh_keys(a.nodes),
         "time": {"t_end": 30.0, "dt": 0.01},
         "output": {"interval": 0.5, "fields_interval": 0.0, "plots": False}}
    summary, ts, wall = _run(a, d, pathlib.Path(a.workdir) / "single")
    p = summary["particles"][0]
    _save(a, f"single_{a.nodes}", dict(nodes=a.nodes, status=summary["status"], D=p["D"], phi=p["phi"],
                         wall_seconds=wall, D_drift_last10=float(np.ptp(ts["p0_D"][-20:]))))


def part_re(a):
    rows = []
    shapes = {}
    for Re in a.res:
        d = {"flow": {"Re": Re, "Ca": 0.2},
             "channel": {"H": 8.0, "L": 16.0, "initial_flow": "shear"},
             "particles": [{"center": [8.0, 4.0]}], "mesh": mesh_keys(a.nodes),
             "solver": {"stress_trace": a.stress_trace},
             "time": {"t_end": a.t_end_re, "dt": 0.01},
             "output": {"interval": 0.5, "fields_interval": 0.0, "plots": False}}
        out = pathlib.Path(a.workdir) / f"re{Re:g}"
        summary, ts, wall = _run(a, d, out)
        p = summary["particles"][0]
        last = ts["time"] > ts["time"][-1] - 5.0
        rows.append(dict(Re=Re, stress_trace=a.stress_trace, status=summary["status"], message=summary["message"],
                         final_time=summary["final_time"], D=p["D"], phi=p["phi"],
                         D_range_last5=float(np.ptp(ts["p0_D"][last])),
                         max_area_error=p["max_abs_area_error"], steps=summary["steps"],
                         remeshes=summary["remeshes"], wall_seconds=wall))
        files = sorted((out / "shapes").glob("shape_*.csv"))
        xy = np.genfromtxt(files[-1], delimiter=",", skip_header=2)[:, 1:3]
        shapes[f"{Re:g}"] = xy.tolist()
        print(rows[-1], flush=True)
    # rows of other Re values stored earlier are kept (a rerun of some Re replaces them)
    old = _load("re")
    if old and old.get("nodes") == a.nodes:
        done = {r["Re"] for r in rows}
        rows = sorted([r for r in old["rows"] if r["Re"] not in done] + rows,
                      key=lambda r: r["Re"])
        shapes = {**{k: v for k, v in old["shapes"].items() if float(k) not in done}, **shapes}
    _save(a, "re", dict(nodes=a.nodes, rows=rows, shapes=dict(sorted(shapes.items(),
                                                                  key=lambda kv: float(kv[0])))))


def six_centers(seed: int = 7, n: int = 6, L: float = 16.0, H: float = 8.0):
    """Random non-overlapping centres: at least 0.25 diameters apart (periodic), at
    least 0.25 diameters from the walls."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        c = rng.uniform([0.0, 0.75], [L, H - 0.75])
        ok = True
        for q in out:
            dx = abs(c[0] - q[0]) % L
            if np.hypot(min(dx, L - dx), c[1] - q[1]) < 1.25:
                ok = False
        if ok:
            out.append([float(c[0]), float(c[1])])
    return out


def part_six(a):
    d = {"flow": {"Re": 0.1, "Ca": 0.2}, "channel": {"H": 8.0, "L": 16.0},
         "particles": [{"center": c} for c in six_centers()], "mesh": mesh_keys(a.nodes),
         "time": {"t_end": 50.0, "dt": 0.01},
         "output": {"interval": 0.5, "fields_interval": 0.0, "plots": False,
                    "checkpoint_interval": 0.0}}
    out = pathlib.Path(a.workdir) / "six"
    summary, ts, wall = _run(a, d, out)
    from almansi.geometry.gaps import thinnest_gaps
    # the thinnest particle-particle gap over the run, from the stored shapes
    gmin = np.inf
    for f in sorted((out / "shapes").glob("shape_*.csv")):
        s = np.genfromtxt(f, delimiter=",", skip_header=2)
        polys = [s[s[:, 0] == k, 1:3] for k in range(6)]
        gmin = min(gmin, min(g.width for g in thinnest_gaps(polys, 16.0, 8.0) if g.b >= 0))
    crossings = int(sum(abs(np.floor(ts[f"p{k}_x_unwrapped"][-1] / 16.0)
                            - np.floor(ts[f"p{k}_x_unwrapped"][0] / 16.0)) for k in range(6)))
    _save(a, "six", dict(nodes=a.nodes, status=summary["status"], message=summary["message"],
                      final_time=summary["final_time"], wall_seconds=wall,
                      steps=summary["steps"], remeshes=summary["remeshes"],
                      max_area_error=max(q["max_abs_area_error"] for q in summary["particles"]),
                      thinnest_gap=float(gmin), periodic_crossings=crossings,
                      centers=six_centers()))


def part_bench(a):
    """Median cost of one remesh + projection against one time step, single particle at
    paper resolution (H = 8, L = 16), after the flow has developed."""
    d = {"flow": {"Re": 0.125, "Ca": 0.2}, "channel": {"H": 8.0, "L": 16.0},
         "particles": [{"center": [8.0, 4.0]}], "mesh": mesh_keys(a.nodes),
         "time": {"t_end": 10.0, "dt": 0.01}}
    sim = Simulation(case_from_dict(d))
    sim.advance_to(0.2 if a.quick else 2.0)
    steps = []
    for _ in range(3 if a.quick else 15):
        t0 = time.perf_counter()
        sim.advance_to(sim.state.t + sim.dt)
        steps.append(time.perf_counter() - t0)
    remeshes = []
    for _ in range(5):
        t0 = time.perf_counter()
        sim.remesh_now("benchmark")
        remeshes.append(time.perf_counter() - t0)
    first = []
    for _ in range(3):      # the step after a remesh pays the new pattern and factorization
        t0 = time.perf_counter()
        sim.advance_to(sim.state.t + sim.dt)
        first.append(time.perf_counter() - t0)
        sim.remesh_now("benchmark")
    _save(a, "bench", dict(nodes=a.nodes, triangles=int(sim.problem.mesh.n_triangles),
                        step_median=statistics.median(steps),
                        remesh_median=statistics.median(remeshes),
                        first_step_after_remesh_median=statistics.median(first)))


# ---------------------------------------------------------------------- report
def _load(name):
    f = DATA / f"multi_{name}.json"
    return json.loads(f.read_text()) if f.exists() else None


def _separation(two) -> np.ndarray:
    """The x distance between the two centers, the shorter way round the period L = 8."""
    dx = np.abs(np.array(two["x1"]) - np.array(two["x0"])) % 8.0
    return np.minimum(dx, 8.0 - dx)


def _at(two, t_at: float) -> dict:
    """y of both centers, x separation and D of both at the output time nearest t_at."""
    t = np.array(two["t"])
    i = int(np.argmin(np.abs(t - t_at)))
    return dict(t=float(t[i]), y0=two["y0_t"][i], y1=two["y1_t"][i],
                dx=float(_separation(two)[i]), D0=two["D0_t"][i], D1=two["D1_t"][i])


def _settling(two, half: float = 4.0, band: float = 0.1) -> list[str]:
    """How the pair approaches half the period: the turning points of the x distance
    (taken one way round, in (0, 8)) after the last roll-over, which alternate about
    ``half``, and the time after which the separation stays within ``band`` of it."""
    t = np.array(two["t"])
    d = np.mod(np.array(two["x1"]) - np.array(two["x0"]), 8.0)
    sep = _separation(two)
    # turning points of d: sign changes of its slope, away from the wrap of d at 0 / 8
    slope = np.diff(d)
    turn = np.flatnonzero((slope[:-1] * slope[1:] < 0) & (np.abs(slope[:-1]) < 1.0)
                          & (np.abs(slope[1:]) < 1.0)) + 1
    kept = []
    for i in turn:              # a wiggle of less than 0.02 is not a turn of the encounter
        if not kept or abs(d[i] - d[kept[-1]]) >= 0.02:
            kept.append(i)
    out = [f"Turning points of the x distance (one way round; t: distance): "
           + ", ".join(f"{t[i]:.1f}: {d[i]:.3f}" for i in kept) + "."]
    outside = np.flatnonzero(np.abs(sep - half) > band)
    if outside.size == 0:
        out.append(f"The separation stays within {band:g} of {half:g} throughout.")
    elif outside[-1] + 1 < len(t):
        out.append(f"The separation is within {band:g} of {half:g} from t = "
                   f"{t[outside[-1] + 1]:.2f} to the end (t = {t[-1]:g}).")
    else:
        k = np.flatnonzero(t >= t[-1] - 2.0)[0]
        speed = (d[-1] - d[k]) / (t[-1] - t[k])
        out.append(f"At the end (t = {t[-1]:g}) the separation is {sep[-1]:.3f}, not yet "
                   f"within {band:g} of {half:g}; it changes at {abs(speed):.3f} per time "
                   "unit.")
    return out


def _two_figure(two, filename: str) -> None:
    """y(t), x(t) and the x separation of a two-particle run, in docs/figures/."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    FIGS.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for k in (0, 1):
        ax[0].plot(two["t"], two[f"y{k}_t"], label=f"particle {k}")
        ax[1].plot(two["t"], two[f"x{k}"], label=f"particle {k}")
    ax[2].plot(two["t"], _separation(two), color="k")
    ax[0].set_ylabel("y")
    ax[0].axhline(2.0, color="0.7", lw=0.8)
    ax[1].set_ylabel("x (unwrapped)")
    ax[2].set_ylabel("x separation")
    ax[2].axhline(4.0, color="0.7", lw=0.8)
    ax[2].set_xlabel("t")
    for axi in ax:
        axi.axvline(60.0, color="0.7", lw=0.8, ls=":")
    ax[0].legend()
    fig.suptitle(f"Two particles, H = 4, L = 8, Re = 0.1, Ca = 0.25 ({two['nodes']} nodes)")
    fig.tight_layout()
    fig.savefig(FIGS / filename, dpi=120)
    plt.close(fig)


def _figures(two, re_):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    FIGS.mkdir(parents=True, exist_ok=True)
    if two:
        _two_figure(two, "two_particles.png")
    if re_:
        fig, ax = plt.subplots(1, len(re_["shapes"]), figsize=(12, 3.2))
        for axi, (Re, xy) in zip(np.atleast_1d(ax), re_["shapes"].items()):
            xy = np.asarray(xy)
            c = xy.mean(0)
            axi.fill(xy[:, 0] - c[0], xy[:, 1] - c[1], alpha=0.4)
            axi.plot(np.append(xy[:, 0], xy[0, 0]) - c[0], np.append(xy[:, 1], xy[0, 1]) - c[1])
            axi.set_aspect("equal")
            axi.set_xlim(-1.3, 1.3)
            axi.set_ylim(-0.8, 0.8)
            row = next((r for r in re_["rows"] if f"{r['Re']:g}" == Re), None)
            note = "" if row is None or row["status"] == "completed" else \
                f"\n({row['status']} at t = {row['final_time']:.3g})"
            axi.set_title(f"Re = {Re}{note}", fontsize=9)
        fig.suptitle("Ca = 0.2, final shapes")
        fig.tight_layout()
        fig.savefig(FIGS / "finite_re_shapes.png", dpi=120)
        plt.close(fig)


def _two_section(two, name: str, single) -> list[str]:
    """The markdown of one stored two-particle run (``name``: its data file's)."""
    save_as = "" if name == "two" else f" --save-as {name}"
    lines = [f"**Two particles** (H = 4, L = 8, Re = 0.1, Ca = 0.25, centers (3, 2.5) and "
             f"(5, 1.5), {two['nodes']} surface nodes each), `{COMMAND} "
             f"two --nodes {two['nodes']} --t-end {two['final_time']:g}{save_as}`: status "
             f"{two['status']} at t = {two['final_time']:.4g}, {two['steps']} steps, "
             f"{two['remeshes']} remeshes "
             f"({100 * two['remeshes'] / max(two['final_time'], 1e-9):.0f} per 100 time "
             f"units), {two['rejected']} rejected steps, time tol {two['tol']:g}"
             + (f", Newton tol {two['newton_tol']:g}" if two.get("newton_tol") else "")
             + f", wall {two['wall_seconds']:.0f} s"
             + (f" ({two['wall_to_60']:.0f} s to t = 60)" if two.get("wall_to_60") else "")
             + ".", ""]
    ends = [_at(two, 60.0)] if two["final_time"] > 60.5 else []
    ends.append(_at(two, two["final_time"]))
    head = " | ".join(f"t = {e['t']:g}" for e in ends)
    lines += [f"| quantity | {head} | target (at t = 60) |",
              "|---|" + "---|" * len(ends) + "---|",
              "| y of the particles | " + " | ".join(
                  f"{e['y0']:.4f}, {e['y1']:.4f}" for e in ends) + " | 2 +/- 0.05 |",
              "| x separation | " + " | ".join(
                  f"{e['dx']:.4f}" for e in ends) + " | 4 +/- 0.1 |",
              "| D | " + " | ".join(f"{e['D0']:.4f}, {e['D1']:.4f}" for e in ends)
              + " | within 2% of one particle's |"]
    if single:
        lines.append("| D against one particle's | " + " | ".join(
            f"{abs(e['D0'] / single['D'] - 1):.2%}, {abs(e['D1'] / single['D'] - 1):.2%}"
            for e in ends) + " | < 2% |")
    lines.append(f"| max area error (whole run) | {two['max_area_error']:.2e} |"
                 + " |" * len(ends))
    if two["message"]:
        lines += ["", f"Message: {two['message']}"]
    figure = "two_particles.png" if name == "two" else f"{name}.png"
    return lines + [""] + _settling(two) + ["", f"![two particles](figures/{figure})", ""]


def render_section() -> str:
    """The many-particle section of docs/validation.md from the stored records."""
    runs = {n: _load(n) for n in ("two", "two_long", "re", "six", "bench")}
    two, re_, six, bench = (runs[n] for n in ("two", "re", "six", "bench"))
    singles = sorted((json.loads(f.read_text()) for f in DATA.glob("multi_single_*.json")),
                     key=lambda r: r["nodes"])
    by_nodes = {r["nodes"]: r for r in singles}
    lines = ["## Many particles (tools/validate/validate_multi.py)", ""]
    for name in ("two", "two_long"):
        if runs[name]:
            lines += _two_section(runs[name], name, by_nodes.get(runs[name]["nodes"]))
    for single in singles:
        lines += [f"One particle at the same Re, Ca and H with L = 4 (`... single --nodes "
                  f"{single['nodes']}`): D = {single['D']:.4f}, phi = {single['phi']:.2f} deg "
                  f"(status {single['status']}); the two-particle D of the same resolution "
                  "is compared with it above."]
        lines += [""]
    if re_:
        lines += [f"**Finite Re** (Ca = 0.2, H = 8, L = 16, {re_['nodes']} surface nodes, "
                  "starting in the developed shear flow), "
                  f"`{COMMAND} re`:", "",
                  "| Re | stress trace | status | t | D | phi (deg) | D range, last 5 "
                  "| max area error | steps | wall (s) |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in re_["rows"]:
            lines.append(f"| {r['Re']:g} | {r.get('stress_trace', 'transported')} "
                         f"| {r['status']} | {r['final_time']:.4g} | {r['D']:.4f} "
                         f"| {r['phi']:.2f} | {r['D_range_last5']:.1e} | "
                         f"{r['max_area_error']:.1e} | {r['steps']} | {r['wall_seconds']:.0f} |")
        for r in re_["rows"]:
            # the command of a row that the plain `re` part does not make
            trace = r.get("stress_trace", "transported")
            t_end = ("" if r["status"] != "completed" or abs(r["final_time"] - 30) < 1e-9
                     else f" --t-end-re {r['final_time']:g}")
            if trace != DEFAULT_TRACE or t_end:
                flag = f" --stress-trace {trace}" if trace != DEFAULT_TRACE else ""
                lines += ["", f"Re = {r['Re']:g}: `{COMMAND} re --res {r['Re']:g}{flag}{t_end}`"]
            if r["status"] != "completed":
                lines += ["", f"Re = {r['Re']:g} ({r.get('stress_trace', 'transported')} "
                          f"trace): {r['message']}"]
        lines += ["", "![finite Re shapes](figures/finite_re_shapes.png)", ""]
    if six:
        lines += [f"**Six particles** (H = 8, L = 16, Re = 0.1, Ca = 0.2, random centers, "
                  f"{six['nodes']} surface nodes), `{COMMAND} six`: "
                  f"status {six['status']} at t = {six['final_time']:.4g}; "
                  f"max area error {six['max_area_error']:.2e} (target {TARGETS['six_area_error'].text}); thinnest gap "
                  f"{six['thinnest_gap']:.4f} diameters; {six['periodic_crossings']} periodic "
                  f"crossings; {six['remeshes']} remeshes; {six['steps']} steps; wall "
                  f"{six['wall_seconds']:.0f} s."]
        if six["message"]:
            lines += ["", f"Message: {six['message']}"]
        lines += [""]
    if bench:
        lines += [f"**Remesh cost** ({bench['nodes']} surface nodes, {bench['triangles']} "
                  f"triangles), `{COMMAND} bench`: one remesh + projection "
                  f"{bench['remesh_median']:.3f} s (median of 5) against a time step "
                  f"{bench['step_median']:.3f} s (median of 15), ratio "
                  f"{bench['remesh_median'] / bench['step_median']:.1f}; the first step after "
                  f"a remesh {bench['first_step_after_remesh_median']:.3f} s (new pattern and "
                  f"factorization).", ""]
    return "\n".join(lines)


def page(old: str) -> str:
    """docs/validation.md with its many-particle section regenerated."""
    return replace_between(old, BEGIN, END, render_section() + "\n")


def report(a) -> int:
    """Regenerate the many-particle section (and, with ``--write``, its figures)."""
    if a.write:
        runs = {n: _load(n) for n in ("two", "two_long", "re")}
        _figures(runs["two"], runs["re"])
        if runs["two_long"]:
            _two_figure(runs["two_long"], "two_long.png")
    return 0 if update_page(DOC, page, a.write) else 1


PARTS = {"two": part_two, "single": part_single, "re": part_re, "six": part_six,
         "bench": part_bench}


def main(argv=None):
    ap = argparse.ArgumentParser(prog=COMMAND, description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("part", choices=tuple(PARTS) + ("all", "report"))
    ap.add_argument("--nodes", type=int, default=None,
                    help=f"surface nodes per particle (150; {QUICK_NODES} with --quick)")
    ap.add_argument("--quick", action="store_true", help="a short check of the script")
    ap.add_argument("--write", action="store_true",
                    help="store the figures in docs/data/ and regenerate the docs")
    ap.add_argument("--t-end", type=float, default=60.0, help="end time of the two-particle run")
    ap.add_argument("--tol", type=float, default=1e-3, help="time.tol of the two-particle run")
    ap.add_argument("--save-as", default="two", choices=("two", "two_long"),
                    help="the data file of the two-particle run: docs/data/multi_<name>.json "
                         "(the report shows both)")
    ap.add_argument("--t-end-re", type=float, default=30.0, help="end time of the Re runs")
    ap.add_argument("--stress-trace", default=DEFAULT_TRACE, choices=STRESS_TRACES,
                    help="solver.stress_trace of the Re runs")
    ap.add_argument("--res", type=float, nargs="*", default=(5.0, 10.0, 20.0, 50.0),
                    help="the Re values of the Re runs")
    ap.add_argument("--workdir", default=None, help="where the runs go (default: a temp dir)")
    ap.add_argument("--resume", action="store_true",
                    help="continue runs from the checkpoints in --workdir")
    a = ap.parse_args(argv)
    if a.quick and a.write:
        ap.error("--quick checks that the script runs; its figures are no result to --write")
    if a.part == "report":
        return report(a)
    a.nodes = a.nodes or (QUICK_NODES if a.quick else 150)
    if a.workdir is None:
        a.workdir = tempfile.mkdtemp(prefix="almansi_multi_")
    for name in (PARTS if a.part == "all" else (a.part,)):
        print(f"{name}:", flush=True)
        PARTS[name](a)
    return report(a) if a.write else 0


if __name__ == "__main__":
    sys.exit(main())
