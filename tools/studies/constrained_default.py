"""Study of 2026-12-17, conclusion in docs/notes/2026-12-17-constrained-trace-default.md: the constrained trace of the solid stress as a candidate default, measured on the cases where the default solid breaks.

The stress tests (docs/stability.md) stop, with the default (transported) trace of the
solid stress, at Ca = 0.8 and 1.0, at Re = 50 and 100 and in a particle-wall film of
0.015 d, each when the solid stress becomes inadmissible at one node; and after the
walls stop the particle keeps a rest shape that is not round.  This script runs those
cases, one at a time, with either trace (``solver.stress_trace = "transported"``, the
default, or ``"constrained"``: tau_xx + tau_yy from det B = 1), and says how each ended
and what it took.  Every case is the single particle of the stress tests
(almansi.validation.paper.scaled_case_table: d = 1, H = 8, L = 16, Re = 0.125,
Ca = 0.2, walls started from rest, the element sizes scaled with the surface nodes),
with one change:

    ca<Ca>   Ca changed, to t = 30                          (the ca stress test)
    re<Re>   Re changed, from the developed shear flow, to t = 30   (the re test)
    film     H = 2, L = 8, the particle 0.015 d above the bottom wall, to t = 2
             (the wall configuration of the gap test)
    rest     the walls stop at t = 15, to t = 25: D of the rest shape at t = 25
             (the rest run of tools/studies/memory_error.py)

Two parts:

``reduced``
    The cases of tests/test_robust_solid.py at the resolutions and end times those tests
    use (:data:`REDUCED`), with both traces; stored in docs/data/robust_reduced.json.
``stress64``
    The cases above at 64 surface nodes (``--only`` some of them; ``--traces`` which
    traces), stored row by row in docs/data/robust_constrained_64.json beside the
    default-trace rows of the stored stress records (:data:`STORED`).
``fig9``
    The paper-resolution Ca sweep (Fig. 9) with each trace, from the stored sweep
    tables (docs/data/ca_sweep.csv: transported, ca_sweep_constrained.csv: constrained)
    against the precise sweep (ca_sweep_precise.csv: refined start-up, time.tol 1e-4),
    which the constrained trace had to match within 0.2% to become the default.

How a run ended (``end``): completed, or the kind of its SolverFailure -- inadmissible
stress, min_gap (the gap thinner than ``mesh.min_gap``, its state saved), mesh inverts,
other -- or crashed.  ``robust`` is what tests/test_robust_solid.py asks of the default
settings: ca, re: completed cleanly; film: completed, or stopped at min_gap, cleanly;
rest: completed with D below :func:`rest_threshold`.

    python -m tools.studies.constrained_default reduced [--traces ...] [--write]
    python -m tools.studies.constrained_default stress64 [--only ca0.8 ca1 re100 film rest]
                                                         [--traces constrained] [--write]
    python -m tools.studies.constrained_default report     # the stored rows as tables

``--quick`` runs every chosen case at 32 surface nodes to short end times (a check that
the script runs, no result; it refuses ``--write``).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import pathlib
import sys
import tempfile
import time

import numpy as np

from almansi.config import Case, load_case
from almansi.io.rundir import read_timeseries
from almansi.validation import criteria
from almansi.validation.paper import PAPER, scaled_case_table, with_keys
from almansi.validation.runs import run_table

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "data"
RECORDS = {"reduced": DATA / "robust_reduced.json",
           "stress64": DATA / "robust_constrained_64.json"}

TRACES = ("transported", "constrained")
#: the gap of the film case, in diameters (the gap test's)
FILM_GAP = 0.015
#: the walls stop at STOP_TIME; the rest D is read at the rest case's t_end
STOP_TIME = 15.0
#: the largest rest D at paper resolution (150 surface nodes) that a solid with a
#: faithful memory of its circle should leave
REST_D_PAPER = 1e-4
#: the window over which a completed run's D range is taken (the stress tests')
WINDOW = criteria.STEADY_WINDOW

#: the cases of tests/test_robust_solid.py: name -> (surface nodes, t_end); at 48
#: nodes the default trace stops in ca1 at t = 2.99 and in re100 at t = 3.53, and the
#: rest D settles by t = 17 (docs/data/robust_reduced.json); the film's stop (t = 1.73
#: at 64 nodes, after 2683 steps) is out of a test's reach: its test covers the
#: impulsive start in the film
REDUCED = {"ca1": (48, 4.0), "re100": (48, 5.0), "film": (48, 0.1), "rest": (48, 18.0)}
#: the cases of the stress64 part, the deciding ones first
STRESS64 = ("ca0.8", "ca1", "re100", "film", "rest",
            "ca0.02", "ca0.1", "ca0.2", "ca0.3", "ca0.5", "ca0.65", "re50")
#: the default-trace rows of the stored records at 64 nodes: case -> (file, row label);
#: the ca record with mesh.surface_max_turn = 10 is the current default's
STORED = {**{f"ca{c:g}": ("stress_ca_max_turn10.json", f"Ca={c:g}")
             for c in (0.02, 0.1, 0.2, 0.3, 0.5, 0.65, 0.8, 1.0)},
          "re50": ("stress_re.json", "Re=50 transported"),
          "re100": ("stress_re.json", "Re=100 transported"),
          "film": ("stress_gap.json", "wall transported"),
          "rest": ("memory_error.json", "default")}
QUICK_NODES = 32


def rest_threshold(nodes: int) -> float:
    """The largest rest D at ``nodes`` surface nodes: :data:`REST_D_PAPER` at paper
    resolution, scaled at first order in the surface spacing.

    The rest D of the current solver falls at order 1.2 in the surface spacing between
    64 and 150 nodes (docs/notes/2026-12-16-memory-error.md), so a change that brings it
    below 1e-4 at 150 nodes without changing that order brings it below this at fewer
    nodes; a second-order scaling would let the present error through at 64 nodes.
    """
    return REST_D_PAPER * PAPER.surface_nodes / nodes


def case_table(name: str, nodes: int, t_end: float | None = None) -> dict:
    """The case table of case ``name`` (module docstring) at ``nodes`` surface nodes,
    to ``t_end`` (default: the case's own)."""
    if name == "rest":
        return with_keys(scaled_case_table(nodes, t_end or 25.0, 0.25),
                         channel={"stop_time": STOP_TIME if t_end is None or t_end > 4.0
                                  else 0.5 * t_end})
    if name.startswith("ca"):
        return with_keys(scaled_case_table(nodes, t_end or 30.0, 0.5),
                         flow={"Ca": float(name[2:])})
    if name.startswith("re"):
        return with_keys(scaled_case_table(nodes, t_end or 30.0, 0.25),
                         flow={"Re": float(name[2:])}, channel={"initial_flow": "shear"})
    if name == "film":
        return with_keys(scaled_case_table(nodes, t_end or 2.0, 0.1),
                         channel={"H": 2.0, "L": 8.0},
                         particles=[{"center": [4.0, 0.5 + FILM_GAP], "diameter": 1.0}])
    raise ValueError(f"unknown case {name!r}")


def reduced_table(name: str) -> dict:
    """The case table of test ``name`` of tests/test_robust_solid.py (:data:`REDUCED`)."""
    nodes, t_end = REDUCED[name]
    return case_table(name, nodes, t_end)


class WallGap:
    """``on_step`` observer: the thinnest particle-wall gap (diameters) after every
    accepted step."""

    def __init__(self):
        self.step, self.thinnest = -1, math.inf

    def __call__(self, sim) -> None:
        if sim.state.step == self.step:
            return
        self.step = sim.state.step
        H = sim.problem.mesh.H
        for s, d in zip(sim.problem.mesh.surfaces, sim.diameters):
            y = sim.state.X[s][:, 1]
            self.thinnest = min(self.thinnest, float(min(y.min(), H - y.max()) / d))


class WallCap(Exception):
    """Raised by :class:`Capped` when a run has taken its wall time."""


class Capped:
    """``on_step`` observer: stop a run (as a crash of kind :class:`WallCap`) once it
    has taken ``seconds`` of wall time, then call ``inner``."""

    def __init__(self, seconds: float | None, inner=None):
        self.seconds, self.inner, self.t0 = seconds, inner, time.perf_counter()

    def __call__(self, sim) -> None:
        if self.inner is not None:
            self.inner(sim)
        if self.seconds and time.perf_counter() - self.t0 > self.seconds:
            raise WallCap(f"wall cap of {self.seconds:g} s at t = {sim.state.t:.6g} "
                          f"(dt = {sim.dt:.3g})")


def how_it_ended(status: str, message: str) -> str:
    """completed, crashed, or the kind of a SolverFailure (module docstring)."""
    if status == "crashed" and message.startswith("WallCap"):
        return "wall cap"
    if status != "failed":
        return status
    for key, kind in (("not admissible", "inadmissible stress"),
                      ("below mesh.min_gap", "min_gap"), ("mesh inverts", "mesh inverts")):
        if key in message:
            return kind
    return "other failure"


def measure(name: str, d: dict, trace: str | None, out: pathlib.Path,
            wall_cap: float | None = None) -> dict:
    """Run case table ``d`` of case ``name`` with ``solver.stress_trace = trace`` (None:
    as the table says) into ``out``, stopped after ``wall_cap`` seconds if given; its
    row of figures."""
    if trace is not None:
        d = with_keys(d, solver={"stress_trace": trace})
    trace = d.get("solver", {}).get("stress_trace", Case().solver.stress_trace)
    watch = WallGap() if name == "film" else None
    o = run_table(d, out, f"{name} {trace}", on_step=Capped(wall_cap, watch))
    t, D = o.series.get("time", np.zeros(0)), o.series.get("p0_D", np.zeros(0))
    nodes = d["mesh"]["surface_nodes"]
    done = o.status == "completed" and len(t) > 0
    end = how_it_ended(o.status, o.message)
    if end == "wall cap":
        return adopt(name, trace, out) | ({"thinnest_gap": watch.thinnest} if watch else {})
    row = dict(case=name, trace=trace, nodes=nodes, end=end) | o.figures()
    if name == "rest":
        # the walls at rest make the effective viscosity 0/0, a NaN in timeseries.csv
        # that is no failure of the solid: judge the particle's figures
        row["rest_D"] = float(D[-1]) if done else math.nan
        row["rest_threshold"] = rest_threshold(nodes)
        row["robust"] = bool(done and row["rest_D"] < row["rest_threshold"])
    else:
        row["outcome"] = criteria.classify(o.status, o.nonfinite, t, D, WINDOW) \
            if len(t) else o.status
        row["D_range_rel"] = criteria.relative_range(t, D, WINDOW) if done else math.nan
        ends = ("completed", "min_gap") if name == "film" else ("completed",)
        row["robust"] = bool(o.clean and end in ends)
    if watch is not None:
        row["thinnest_gap"] = watch.thinnest
    return row


def adopt(name: str, trace: str, out: pathlib.Path) -> dict:
    """The row of an unfinished run directory of case ``name`` (a run stopped by the
    wall cap or from outside, with no summary.json): its figures at its last output."""
    if (out / "summary.json").exists():
        raise SystemExit(f"{out} has a summary.json: the run ended, run it with measure")
    ts = read_timeseries(out)
    t, D = ts["time"], ts["p0_D"]
    last = {k: float(v[-1]) for k, v in ts.items()}
    case = load_case(out / "case.resolved.toml")
    log = (out / "run.log").read_text().splitlines()
    capped = [ln for ln in log if "stopped by WallCap: " in ln]
    message = capped[-1].split("stopped by ", 1)[1] if capped else \
        f"stopped from outside after its output at t = {last['time']:g}"
    return dict(case=name, trace=trace, nodes=case.mesh.surface_nodes,
                end="wall cap" if capped else "stopped from outside", status="stopped",
                final_time=last["time"], t_end=case.time.t_end,
                steps=int(last["step"]), rejected=int(last["rejected_steps"]),
                remeshes=int(last["remeshes"]), wall_seconds=last["wall_seconds"],
                last_dt=last["dt"], final_D=last["p0_D"], final_phi=last["p0_phi"],
                message=message,
                nonfinite=[k for k, v in ts.items() if v.dtype.kind == "f"
                           and not np.all(np.isfinite(v))],
                outcome="stopped", D_range_rel=math.nan, robust=None,
                D_min_last_5=float(criteria.window(t, D, WINDOW).min()),
                D_max_last_5=float(criteria.window(t, D, WINDOW).max()))


def show(r: dict) -> None:
    extra = (f", rest D {r['rest_D']:.3g} (threshold {r['rest_threshold']:.3g})"
             if "rest_D" in r else f", D range {r['D_range_rel']:.3g}")
    print(f"  {r['case']:>7} {r['trace']:>11} ({r['nodes']} nodes): {r['end']} at "
          f"t = {r['final_time']:.4g}, D {r['final_D']:.5g}{extra}, {r['steps']} steps, "
          f"{r['remeshes']} remeshes, {r['wall_seconds']:.0f} s, robust {r['robust']}"
          + (f"\n          {r['message']}" if r["message"] else ""), flush=True)


def stored_row(case: str) -> dict | None:
    """The default-trace row of ``case`` in the stored records at 64 nodes."""
    if case not in STORED:
        return None
    file, label = STORED[case]
    path = DATA / file
    if not path.exists():
        return None
    rec = json.loads(path.read_text())
    for r in rec["rows"]:
        if r.get("label", r.get("variant")) == label:
            return dict(record=file, command=rec.get("command", ""), **r)
    return None


def save(part: str, rows: list, command: str) -> pathlib.Path:
    """Merge ``rows`` into the stored record of ``part`` (keyed by case and trace)."""
    path = RECORDS[part]
    # re-read: a run of this script may have stored rows meanwhile
    old = json.loads(path.read_text()) if path.exists() else {}
    merged = {(r["case"], r["trace"]): r for r in old.get("rows", [])}
    merged.update({(r["case"], r["trace"]): r for r in rows})
    order = list(REDUCED) if part == "reduced" else list(STRESS64)
    keyed = sorted(merged.values(), key=lambda r: (order.index(r["case"])
                                                    if r["case"] in order else 99,
                                                    TRACES.index(r["trace"])))
    rec = dict(part=part, commands=sorted(set(old.get("commands", [])) | {command}),
               rows=keyed)
    if part == "stress64":
        rec["stored_default"] = {c: s for c in STRESS64 if (s := stored_row(c))}
    path.write_text(json.dumps(rec, indent=1, default=float))
    return path


def cell(r: dict | None) -> str:
    """How a row ended, in one table cell."""
    if r is None:
        return "-"
    status = r.get("status", r.get("rest_status", ""))     # memory_error rows: rest_status
    end = r.get("end") or how_it_ended(status, r.get("message", ""))
    if "rest_D" in r:
        return f"{end}, rest D {r['rest_D']:.2e}"
    s = f"{end} at t = {r['final_time']:.3g}" if end != "completed" else "completed"
    if end == "completed" and math.isfinite(r.get("D_range_rel", math.nan)) \
            and r["final_time"] >= 2 * WINDOW:             # a range over most of a run says nothing
        s += f", D {r['final_D']:.4f}, range {r['D_range_rel']:.2e}"
    return s


def report() -> str:
    """The stored rows of both parts as markdown tables."""
    lines = []
    for part, path in RECORDS.items():
        if not path.exists():
            continue
        rec = json.loads(path.read_text())
        rows = {(r["case"], r["trace"]): r for r in rec["rows"]}
        cases = list(dict.fromkeys(r["case"] for r in rec["rows"]))
        lines += [f"{part} ({', '.join(f'`{c}`' for c in rec['commands'])}):", ""]
        head = "| case | nodes | default trace | constrained trace | wall (s), default / constrained |"
        if part == "stress64":
            head = head.replace("| default trace |",
                                "| default trace, stored record | default trace, rerun |")
        lines += [head, "|" + "---|" * (head.count("|") - 1)]
        for c in cases:
            tr, co = rows.get((c, "transported")), rows.get((c, "constrained"))
            wall = " / ".join(f"{r['wall_seconds']:.0f}" if r else "-" for r in (tr, co))
            nodes = (tr or co)["nodes"]
            mid = f"{cell(tr)} | {cell(co)}"
            if part == "stress64":
                st = rec.get("stored_default", {}).get(c)
                wall_st = st.get("wall_seconds", st.get("rest_wall_s", math.nan)) if st else 0
                mid = f"{cell(st)} ({st['record']}, {wall_st:.0f} s) | {mid}" if st \
                    else f"- | {mid}"
            lines.append(f"| {c} | {nodes} | {mid} | {wall} |")
        lines.append("")
    return "\n".join(lines)


def fig9_table(data: pathlib.Path = ROOT / "docs" / "data") -> str:
    """D of the Ca sweep with each trace against the precise sweep (:data:`__doc__`)."""
    def read(name):
        with open(data / name, newline="") as f:
            return {float(r["flow.Ca"]): float(r["p0_D"]) for r in csv.DictReader(f)
                    if r["status"] == "completed"}
    precise, trans, cons = (read(n) for n in ("ca_sweep_precise.csv", "ca_sweep.csv",
                                              "ca_sweep_constrained.csv"))
    lines = ["| Ca | D, precise | D, transported | rel. | D, constrained | rel. |",
             "|---|---|---|---|---|---|"]
    worst = 0.0
    for ca in sorted(precise):
        p, t, c = precise[ca], trans.get(ca, math.nan), cons.get(ca, math.nan)
        worst = max(worst, abs(c / p - 1))
        lines.append(f"| {ca:g} | {p:.6f} | {t:.6f} | {t / p - 1:+.3%} | {c:.6f} "
                     f"| {c / p - 1:+.3%} |")
    return "\n".join(lines + ["", f"largest |D constrained / D precise - 1|: {worst:.3%}"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.studies.constrained_default",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=("reduced", "stress64", "adopt", "report", "fig9"),
                    help="adopt: store the rows of unfinished stress64 runs in --workdir")
    ap.add_argument("--only", nargs="+", default=None,
                    help="stress64: these cases (default: all of STRESS64)")
    ap.add_argument("--traces", nargs="+", choices=TRACES, default=None,
                    help="default: both for reduced, constrained for stress64")
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--wall-cap", type=float, default=None,
                    help="stop each run after this many wall seconds (recorded as such)")
    ap.add_argument("--quick", action="store_true",
                    help="32 surface nodes, short end times: a check, no result")
    ap.add_argument("--write", action="store_true", help="store the rows in docs/data/")
    a = ap.parse_args(argv)
    if a.quick and a.write:
        ap.error("--quick checks that the script runs; its figures are no result to --write")
    if a.part == "report":
        print(report())
        return 0
    if a.part == "fig9":
        print(fig9_table())
        return 0
    work = pathlib.Path(a.workdir or tempfile.mkdtemp(prefix="almansi_robust_"))
    print(f"runs in {work}", flush=True)
    if a.part == "reduced":
        cases = a.only or list(REDUCED)
        traces = a.traces or list(TRACES)
    else:
        cases = a.only or list(STRESS64)
        traces = a.traces or ["constrained"]
    rows = []
    for name in cases:
        for trace in traces:
            if a.quick:
                d = case_table(name, QUICK_NODES, 0.1 if name == "film" else 2.0)
            elif a.part == "reduced":
                d = reduced_table(name)
            else:
                d = case_table(name, 64)
            out = work / f"{name}_{trace}"
            rows.append(adopt(name, trace, out) if a.part == "adopt" else
                        measure(name, d, trace, out, a.wall_cap))
            show(rows[-1])
            if a.write:
                command = "python -m tools.studies.constrained_default " + " ".join(
                    sys.argv[1:] if argv is None else argv)
                part = "stress64" if a.part == "adopt" else a.part
                print(f"  stored in {save(part, rows[-1:], command)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
