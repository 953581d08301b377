"""Study of 2026-12-17, conclusion in docs/notes/2026-12-17-large-ca-step.md: what sets the step and the remeshing of one particle at large Ca (>= 1), and the cure.

One particle of the stress tests (almansi.validation.paper.scaled_case_table: d = 1,
H = 8, L = 16, Re = 0.125, walls started from rest, element sizes scaled with the
surface nodes) with ``solver.stress_trace = "constrained"`` at a chosen Ca, driven
step by step so that every step can be watched:

``watch``
    prints, every ``--sample``, the steps, the median and smallest dt of the interval,
    which part of the local error estimate was largest in its accepted steps (velocity,
    stress or surface, and at which polar angle of the surface, 0/180 = the tips;
    for the velocity part the polar angle from the nearer tip and the distance from the
    surface of the node where it peaks, negative inside the particle), the
    rejections by kind, the remeshes with their reasons and where the worst triangle
    sat, the surface node count, the shortest and longest surface edge and the spacing
    at the tips against its target.
``compare``
    runs each Ca of ``--ca`` with each variant of ``--variants`` (:data:`VARIANTS`:
    settings of the geometry's module constants: ``before`` the geometry before
    647115c, ``uniform-relax`` as at 647115c (and the defaults), ``tip-relax`` with
    ``ale.RELAX_SPEEDUP = 4``, ``follow`` with that and ``ale.FOLLOW_STRETCH``,
    ``after`` the defaults), one run at a time, and stores a row
    each (steps, rejected, remeshes, remeshes per step once steady, dt, D, its range
    over the last 5 time units, surface nodes, wall time) in docs/data/large_ca.json
    with ``--write``.
``report``
    the stored rows as a markdown table.

    nice -n 5 python -m tools.studies.large_ca watch --ca 1.0 --nodes 48 --t-end 12
    nice -n 5 python -m tools.studies.large_ca compare --ca 0.2 0.5 1.0 --nodes 64 \\
        --variants before after --t-end 30 --wall-cap 1500 --write
"""
from __future__ import annotations

import argparse
import json
import logging
import math
import pathlib
import sys
import time
from collections import Counter

import numpy as np

from almansi.config import case_from_dict
from almansi.errors import SolverFailure
from almansi.geometry.gaps import surface_targets
from almansi.geometry.quality import min_angles
from almansi.geometry.shape import polygon_area_centroid
from almansi.simulation import Simulation
from almansi.stepping import error_control
from almansi.validation import criteria
from almansi.validation.paper import scaled_case_table, with_keys

ROOT = pathlib.Path(__file__).resolve().parents[2]
RECORD = ROOT / "docs" / "data" / "large_ca.json"
WINDOW = criteria.STEADY_WINDOW

#: the variants of ``compare``: name -> {module path: {constant: value}}; "before"
#: is the geometry as it was before the cure, "after" the present defaults
GAPS, REMESHING = "almansi.geometry.gaps", "almansi.simulation.remeshing"
ALE = "almansi.geometry.ale"
VARIANTS: dict[str, dict] = {
    "before": {GAPS: {"CURVATURE_FLOOR": 0.25, "TARGET_GRADING": 0.0},
               REMESHING: {"MADE_QUALITY_FRACTION": 0.0},
               ALE: {"RELAX_SPEEDUP": 1.0, "FOLLOW_STRETCH": False}},
    # the defaults of 647115c (the first cure): one relaxation time, as the defaults now
    "uniform-relax": {ALE: {"RELAX_SPEEDUP": 1.0, "FOLLOW_STRETCH": False}},
    # the nodes relax up to 4x faster where the curvature target is refined
    "tip-relax": {ALE: {"RELAX_SPEEDUP": 4.0, "FOLLOW_STRETCH": False}},
    # and the tangential velocity that keeps the node distribution as the shape moves
    "follow": {ALE: {"RELAX_SPEEDUP": 4.0, "FOLLOW_STRETCH": True}},
    "graded": {GAPS: {"CURVATURE_FLOOR": 0.25}, REMESHING: {"MADE_QUALITY_FRACTION": 0.0},
               ALE: {"RELAX_SPEEDUP": 1.0}},
    "floor": {GAPS: {"TARGET_GRADING": 0.0}, REMESHING: {"MADE_QUALITY_FRACTION": 0.0},
              ALE: {"RELAX_SPEEDUP": 1.0}},
    "after": {}}


def case_table(ca: float, nodes: int, t_end: float, sets=()) -> dict:
    """The single particle at ``ca`` and ``nodes`` surface nodes with the constrained
    trace, to ``t_end``, plus ``sets`` (``section.key=value``)."""
    d = with_keys(scaled_case_table(nodes, t_end, 0.5), flow={"Ca": float(ca)},
                  solver={"stress_trace": "constrained"})
    for s in sets:
        key, val = s.split("=", 1)
        sec, k = key.split(".")
        try:
            val = json.loads(val)
        except ValueError:
            pass
        d = with_keys(d, **{sec: {k: val}})
    return d


# ---------------------------------------------------------------------- watching
class ErrorParts:
    """Wraps :meth:`ErrorControl.error` to keep, for each estimate, which part was
    largest (velocity, stress, surface) and the surface vertex of the surface part."""

    def __init__(self):
        self.last = None
        self._orig = error_control.ErrorControl.error
        watch = self

        def error(ec, history, new):
            err = watch._orig(ec, history, new)
            if err is not None:
                watch.last = watch.parts(ec, history, new)
            return err
        error_control.ErrorControl.error = error

    def close(self):
        error_control.ErrorControl.error = self._orig

    @staticmethod
    def parts(ec, history, new) -> dict:
        if ec.order == 2:
            s = (history[-1], history[-2], history[-3])
            w, factor = error_control.extrapolation_weights(history, new.t), 2 / 7
        else:
            s = (history[-1], history[-2])
            dt, dt_prev = new.t - s[0].t, s[0].t - s[1].t
            w = ((new.t - s[1].t) / dt_prev, -dt / dt_prev)
            factor = dt / (2 * dt + dt_prev)
        out = {}
        names = ["velocity", "stress"] if len(ec.slots) == 2 else ["stress"]
        for name, sl in zip(names, ec.slots):
            pred = sum(wk * sk.U[sl] for wk, sk in zip(w, s))
            scale = ec.tol * max(1.0, float(np.max(np.abs(new.U[sl]))))
            e = np.abs(new.U[sl] - pred)
            out[name] = factor * float(e.max()) / scale
            out[name + "_index"] = int(sl[int(np.argmax(e))])
        sv = ec.surface
        pred = sum(wk * sk.X[sv] for wk, sk in zip(w, s))
        e = np.abs(new.X[sv] - pred).max(1)
        out["surface"] = factor * float(e.max()) / (ec.tol * ec.length_scale)
        out["surface_vertex"] = int(sv[int(np.argmax(e))])
        return out


class Rejections(logging.Handler):
    """Counts the step rejections of the run log by kind."""

    KINDS = (("local error", "error"), ("Newton failed", "newton"),
             ("inverts", "inverts"), ("not admissible", "stress"))

    def __init__(self):
        super().__init__(logging.INFO)
        self.counts = Counter()

    def emit(self, record):
        msg = record.getMessage()
        if not msg.startswith("step rejected"):
            return
        for key, kind in self.KINDS:
            if key in msg:
                self.counts[kind] += 1
                return
        self.counts["other"] += 1


def polar_angle(sim, xy: np.ndarray) -> np.ndarray:
    """Polar angle (degrees in [0, 180): a tip at 0 and the other at 180 read as 0)
    of points ``xy`` about the particle's centroid, from its major axis."""
    mesh = sim.stepper.mesh_at(sim.state)
    _, c = polygon_area_centroid(mesh.vertices[mesh.surfaces[0]])
    phi = _major_axis(mesh.vertices[mesh.surfaces[0]])
    a = np.degrees(np.arctan2(xy[..., 1] - c[1], xy[..., 0] - c[0])) - phi
    return np.mod(a, 180.0)


def _major_axis(P: np.ndarray) -> float:
    """Angle (degrees) of the principal axis of the polygon's vertex cloud."""
    Q = P - P.mean(0)
    w, v = np.linalg.eigh(Q.T @ Q)
    return float(np.degrees(np.arctan2(v[1, 1], v[0, 1])))


def surface_report(sim) -> dict:
    """Surface node count, edge lengths and the tip spacing against its target."""
    mesh = sim.stepper.mesh_at(sim.state)
    P = mesh.vertices[mesh.surfaces[0]]
    seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
    h = surface_targets([P], mesh.L, mesh.H, sim.case.mesh.gap_elements,
                        sim.base_spacing, sim.case.surface_turn_limit())[0]
    h_edge = 0.5 * (h + np.roll(h, -1))
    ang = polar_angle(sim, 0.5 * (P + np.roll(P, -1, 0)))
    tip = np.minimum(ang, 180.0 - ang) < 15.0
    return dict(nodes=P.shape[0], seg_min=float(seg.min()), seg_max=float(seg.max()),
                tip_ratio=float(np.max(seg[tip] / h_edge[tip])) if tip.any() else math.nan,
                worst_ratio=float(np.max(seg / h_edge)),
                worst_angle=float(ang[int(np.argmax(seg / h_edge))]))


def worst_triangle(sim) -> str:
    """Where the smallest angle of the mesh sits: its value, inside or outside the
    particle, distance of its centroid from the surface and polar angle."""
    mesh = sim.stepper.mesh_at(sim.state)
    a = min_angles(mesh)
    t = int(np.argmin(a))
    xy = mesh.vertices[mesh.triangles[t]].mean(0)
    P = mesh.vertices[mesh.surfaces[0]]
    dist = float(np.min(np.linalg.norm(P - xy, axis=1)))
    where = "solid" if mesh.region[t] > 0 else "fluid"
    return (f"min angle {a[t]:.1f} in the {where} {dist:.3f} from the surface at "
            f"{float(polar_angle(sim, xy)):.0f} deg")


def velocity_site(sim, index: int) -> tuple[float, float]:
    """Polar angle and distance from the surface (negative inside the particle) of the
    velocity unknown ``index`` (either component) of ``sim``'s current mesh."""
    mesh = sim.stepper.mesh_at(sim.state)
    dof = index % mesh.n_vel
    node = int(np.flatnonzero(mesh.vel_dof == dof)[0])
    xy = mesh.nodes[node]
    P = mesh.vertices[mesh.surfaces[0]]
    from matplotlib.path import Path
    dist = float(np.min(np.linalg.norm(P - xy, axis=1)))
    inside = bool(Path(P).contains_point(xy))
    return float(polar_angle(sim, xy)), -dist if inside else dist


class Watch:
    """``on_step`` observer of :func:`watch`: counts per interval."""

    def __init__(self, sim, parts: ErrorParts):
        self.sim, self.parts = sim, parts
        self.step, self.remeshes = sim.state.step, sim.remeshes
        self.reset()
        self.events = []

    def reset(self):
        self.dts, self.limit, self.angles, self.v_where = [], Counter(), [], []

    def __call__(self, sim):
        if sim.state.step != self.step:
            self.step = sim.state.step
            self.dts.append(sim.state.dt_prev)
            p = self.parts.last
            if p is not None:
                kind = max(("velocity", "stress", "surface"), key=lambda k: p.get(k, -1))
                self.limit[kind] += 1
                if kind == "surface":
                    mesh = sim.stepper.mesh_at(sim.state)
                    self.angles.append(float(polar_angle(sim, mesh.vertices[p["surface_vertex"]])))
                if kind == "velocity":
                    self.v_where.append(velocity_site(sim, p["velocity_index"]))
        if sim.remeshes != self.remeshes:
            self.remeshes = sim.remeshes
            self.events.append((sim.state.t, sim.state.step, sim.last_remesh_reason))


def watch(a) -> int:
    d = case_table(a.ca, a.nodes, a.t_end, a.set)
    case = case_from_dict(d, source="large_ca")
    apply_variant(a.variant)
    sim = Simulation(case)
    parts, rej = ErrorParts(), Rejections()
    logging.getLogger("almansi.run").addHandler(rej)
    logging.getLogger("almansi.run").setLevel(logging.INFO)
    w = Watch(sim, parts)
    # the quality of the mesh just before each remesh: wrap the policy
    cb = sim.callbacks["remesh"]
    inner = cb.func

    def policy(s):
        from almansi.simulation.remeshing import remesh_reason
        why = remesh_reason(s)
        if why:
            sr = surface_report(s)
            print(f"   remesh at t = {s.state.t:.3f} (step {s.state.step}): {why}; "
                  f"{worst_triangle(s)}; surface {sr['nodes']} nodes, worst edge "
                  f"{sr['worst_ratio']:.2f} x target at {sr['worst_angle']:.0f} deg",
                  flush=True)
            if a.dump:
                mesh = s.stepper.mesh_at(s.state)
                dumps[f"before_{len(dumps) // 2}"] = mesh.vertices[mesh.surfaces[0]].copy()
        inner(s)
        if why and a.dump:
            mesh = s.problem.mesh
            dumps[f"after_{len(dumps) // 2}"] = mesh.vertices[mesh.surfaces[0]].copy()
            np.savez(a.dump, **dumps)
    cb.func = policy
    dumps = {}
    t0 = time.perf_counter()
    print(f"# Ca = {a.ca}, {a.nodes} nodes, variant {a.variant}, " + " ".join(a.set))
    print(f"{'t':>6} {'steps':>6} {'dt med':>8} {'dt min':>8} {'D':>7} {'rm':>3} "
          f"{'limit v/s/x':>12} {'x angle':>7} {'v at (deg, dist)':>16} {'rejected':>24} {'nodes':>5} "
          f"{'seg min':>7} {'seg max':>7} {'tip/tg':>6} {'wall':>5}", flush=True)
    n = int(round(a.t_end / a.sample))
    for i in range(1, n + 1):
        try:
            sim.advance_to(i * a.sample, on_step=w)
        except SolverFailure as exc:
            print(f"FAILED: {exc}")
            break
        sr = surface_report(sim)
        lim = "/".join(str(w.limit[k]) for k in ("velocity", "stress", "surface"))
        ang = f"{np.median(w.angles):7.0f}" if w.angles else "      -"
        if w.v_where:
            va = np.array(w.v_where)
            tipish = np.minimum(va[:, 0], 180 - va[:, 0])
            vat = f"{np.median(tipish):6.0f} {np.median(va[:, 1]):+9.4f}"
        else:
            vat = f"{'-':>16}"
        rj = ",".join(f"{k}:{v}" for k, v in sorted(rej.counts.items())) or "-"
        print(f"{sim.state.t:6.2f} {sim.state.step:6d} {np.median(w.dts):8.2e} "
              f"{min(w.dts):8.2e} {sim.row(0.0)['p0_D']:7.4f} {sim.remeshes:3d} {lim:>12} "
              f"{ang} {vat} {rj:>24} {sr['nodes']:5d} {sr['seg_min']:7.4f} {sr['seg_max']:7.4f} "
              f"{sr['tip_ratio']:6.2f} {time.perf_counter() - t0:5.0f}", flush=True)
        rej.counts.clear()
        w.reset()
        if a.wall_cap and time.perf_counter() - t0 > a.wall_cap:
            print(f"wall cap of {a.wall_cap:g} s")
            break
    parts.close()
    return 0


# ---------------------------------------------------------------------- comparing
#: remeshes and steps are counted from this time on as those of the steady shape
STEADY_FROM = 10.0


class WallCap(Exception):
    """A run has taken its wall time."""


def measure(ca: float, nodes: int, variant: str, t_end: float, wall_cap=None,
            sets=()) -> dict:
    """One run of the particle at ``ca`` with ``variant``; its row of figures."""
    apply_variant("after")                 # the defaults first, then the variant's
    saved = {m: {k: getattr(sys.modules[m], k) for k in c} for m, c in VARIANTS["before"].items()}
    apply_variant(variant)
    case = case_from_dict(case_table(ca, nodes, t_end, sets), source="large_ca")
    rej = Rejections()
    logger = logging.getLogger("almansi.run")
    logger.addHandler(rej)
    logger.setLevel(logging.INFO)
    t0 = time.perf_counter()
    sim = Simulation(case)
    rows, remesh_steps, end, message = [], [], "completed", ""
    last = {"remeshes": 0}

    def on_step(s):
        if s.remeshes != last["remeshes"]:
            last["remeshes"] = s.remeshes
            remesh_steps.append((s.state.t, s.state.step, s.last_remesh_reason))
        if wall_cap and time.perf_counter() - t0 > wall_cap:
            raise WallCap(f"wall cap of {wall_cap:g} s at t = {s.state.t:.4g}")
    try:
        for i in range(1, int(round(t_end / 0.5)) + 1):
            sim.advance_to(0.5 * i, on_step=on_step)
            r = sim.row(t0)
            P = sim.stepper.mesh_at(sim.state).vertices[sim.problem.mesh.surfaces[0]]
            rows.append(dict(t=sim.state.t, step=sim.state.step, dt=sim.state.dt_prev,
                             D=r["p0_D"], nodes=P.shape[0], remeshes=sim.remeshes))
    except SolverFailure as exc:
        end, message = "failed", str(exc)
    except WallCap as exc:
        end, message = "wall cap", str(exc)
    finally:
        logger.removeHandler(rej)
        for m, c in saved.items():
            for k, v in c.items():
                setattr(sys.modules[m], k, v)
    wall = time.perf_counter() - t0
    t = np.array([r["t"] for r in rows])
    D = np.array([r["D"] for r in rows])
    steady = [x for x in remesh_steps if x[0] >= STEADY_FROM]
    steps_steady = sim.state.step - next((r["step"] for r in rows if r["t"] >= STEADY_FROM),
                                         sim.state.step)
    late = t >= t[-1] - WINDOW if len(t) else t
    full = len(t) and t[-1] >= 2 * WINDOW
    reasons = Counter(why.split(" ")[0] + " " + why.split(" ")[1] for _, _, why in remesh_steps)
    return dict(
        ca=ca, nodes=nodes, variant=variant + (f" + {' '.join(sets)}" if sets else ""),
        end=end, message=message,
        final_time=float(sim.state.t), t_end=t_end, steps=int(sim.state.step),
        rejected=int(sim.rejected), rejected_by=dict(rej.counts), remeshes=int(sim.remeshes),
        remesh_reasons=dict(reasons),
        remeshes_steady=len(steady), steps_steady=int(steps_steady),
        steps_per_remesh_steady=(steps_steady / len(steady) if steady else math.inf),
        dt_mean_last=_mean_step(rows, late) if full else math.nan,
        dt_min_after_5=min((r["dt"] for r in rows if r["t"] >= 5.0), default=math.nan),
        final_D=float(D[-1]) if len(D) else math.nan,
        D_range_rel=float(criteria.relative_range(t, D, WINDOW)) if full else math.nan,
        nodes_final=int(rows[-1]["nodes"]) if rows else nodes,
        nodes_max=max((r["nodes"] for r in rows), default=nodes),
        wall_seconds=wall, series=dict(t=t.tolist(), D=D.tolist(),
                                       step=[r["step"] for r in rows],
                                       nodes=[r["nodes"] for r in rows]),
        remesh_log=[[float(a), int(b), c] for a, b, c in remesh_steps])


def _mean_step(rows, mask) -> float:
    """The mean step over the sampled rows selected by ``mask``."""
    sel = [r for r, m in zip(rows, mask) if m]
    if len(sel) < 2:
        return math.nan
    return (sel[-1]["t"] - sel[0]["t"]) / max(1, sel[-1]["step"] - sel[0]["step"])


def show(r: dict) -> None:
    print(f"  Ca = {r['ca']:g} {r['variant']:>7} ({r['nodes']} nodes): {r['end']} at "
          f"t = {r['final_time']:.4g}; {r['steps']} steps ({r['rejected']} rejected "
          f"{r['rejected_by']}), {r['remeshes']} remeshes {r['remesh_reasons']}; from t = "
          f"{STEADY_FROM:g}: {r['remeshes_steady']} remeshes in {r['steps_steady']} steps; "
          f"mean dt (last 5) {r['dt_mean_last']:.3g}, min dt (t >= 5) "
          f"{r['dt_min_after_5']:.3g}; D {r['final_D']:.5f}, range {r['D_range_rel']:.2e}; "
          f"nodes {r['nodes_final']} (max {r['nodes_max']}); {r['wall_seconds']:.0f} s"
          + (f"\n      {r['message']}" if r["message"] else ""), flush=True)


def save(rows: list, command: str) -> None:
    """Merge ``rows`` into :data:`RECORD`, keyed by (Ca, nodes, variant, t_end)."""
    old = json.loads(RECORD.read_text()) if RECORD.exists() else {}
    key = lambda r: (r["ca"], r["nodes"], r["variant"], r["t_end"])
    merged = {key(r): r for r in old.get("rows", [])}
    merged.update({key(r): r for r in rows})
    rec = dict(commands=sorted(set(old.get("commands", [])) | {command}),
               rows=sorted(merged.values(), key=lambda r: (r["nodes"], r["ca"], r["variant"])))
    RECORD.write_text(json.dumps(rec, indent=1, default=float))


def report() -> str:
    rec = json.loads(RECORD.read_text())
    head = ("| Ca | nodes | variant | end | t | steps | rejected | remeshes | from t = 10: "
            "remeshes / steps | mean dt, last 5 | min dt, t >= 5 | D | D range | "
            "surface nodes (max) | wall (s) |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rec["rows"]:
        lines.append(
            f"| {r['ca']:g} | {r['nodes']} | {r['variant']} | {r['end']} | "
            f"{r['final_time']:.4g} | {r['steps']} | {r['rejected']} | {r['remeshes']} | "
            f"{r['remeshes_steady']} / {r['steps_steady']} | {r['dt_mean_last']:.3g} | "
            f"{r['dt_min_after_5']:.3g} | {r['final_D']:.5f} | {r['D_range_rel']:.2e} | "
            f"{r['nodes_final']} ({r['nodes_max']}) | {r['wall_seconds']:.0f} |")
    return "\n".join(lines)


def apply_variant(name: str) -> None:
    """Set the module constants of variant ``name`` (:data:`VARIANTS`)."""
    import importlib
    for mod, consts in VARIANTS[name].items():
        m = importlib.import_module(mod)
        for k, v in consts.items():
            setattr(m, k, v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.studies.large_ca",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=("watch", "compare", "report"))
    ap.add_argument("--ca", type=float, nargs="+", default=[1.0])
    ap.add_argument("--nodes", type=int, default=64)
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--sample", type=float, default=0.5)
    ap.add_argument("--variant", default="after")
    ap.add_argument("--variants", nargs="+", default=["after"])
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--wall-cap", type=float, default=None)
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--dump", default="", help="watch: the surfaces before and after each "
                    "remesh, to this .npz")
    a = ap.parse_args(argv)
    if a.part == "watch":
        a.ca = a.ca[0]
        return watch(a)
    if a.part == "report":
        print(report())
        return 0
    for ca in a.ca:
        for v in a.variants:
            r = measure(ca, a.nodes, v, a.t_end, a.wall_cap, a.set)
            show(r)
            if a.write:
                save([r], "python -m tools.studies.large_ca " + " ".join(
                    sys.argv[1:] if argv is None else argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
