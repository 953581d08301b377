"""Study of 2026-12-25, conclusion in docs/notes/2026-12-25-solid-mach-number.md: does the
tank-treading material move faster than the shear waves of the solid, and is that where
the finite-Re runs stop?

The solid has no viscosity, and at Re > 0 its shear waves travel at
c = 1 / sqrt(Re Ca) (units gammadot d; design.md, section 2).  In the frame where the
tank-treading shape is steady (the channel's, for a centred particle) the material runs
round the surface.  Where it moves faster than c the steady equations of the solid are
hyperbolic, like a supersonic gas, and an elastic solid with no viscosity may carry
discontinuities of strain (shocks) there; the fluid outside damps only at the surface.

For each (Re, Ca) of ``--cases`` this drives the re stress test's case (the particle in
the developed shear flow, :func:`tools.validate.stress.reynolds.case_table`) at
``--nodes`` to ``--t-end``, stopped after ``--wall-cap`` seconds, and every ``--sample``
prints and records: the largest speed of the solid's nodes relative to the particle's
mean velocity, as a Mach number M = speed / c; the surface speed (smallest, median,
largest); the largest turn of the surface polygon at a node (degrees; a fold grows
from a few tens to over 90), the Mach number of the surface there and the material's
tangential velocity there relative to the node's (and how often that changes sign
round the surface); D; steps, rejected steps and remeshes.  Then how the run
ended.  ``--set`` applies case settings to every case (e.g. ``flow.viscosity_ratio=1``),
``--curvature-floor`` the floor of the tip targets; ``--workers`` runs that many cases
at once; ``--write`` stores the rows in docs/data/solid_mach.json.

    python -m tools.studies.solid_mach --nodes 64 --t-end 10 --wall-cap 900 --workers 2 \\
        --cases 50:0.2 70:0.2 100:0.2 100:0.1 --write
    python -m tools.studies.solid_mach --nodes 64 --t-end 8 --wall-cap 600 \\
        --cases 100:0.2 --set flow.viscosity_ratio=1 --write
    python -m tools.studies.solid_mach --nodes 64 --t-end 10 --wall-cap 600 \\
        --cases 100:0.2 --curvature-floor 0.03125 --write
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import time
from multiprocessing import get_context

import numpy as np

from almansi.config import apply_overrides, case_from_dict
from almansi.geometry import ale, gaps
from almansi.geometry.gaps import turning_angles
from almansi.simulation import Simulation
from almansi.validation.paper import with_keys
from tools.validate.stress import reynolds

OUT = pathlib.Path(__file__).resolve().parents[2] / "docs" / "data" / "solid_mach.json"


def wave_speed(Re: float, Ca: float) -> float:
    """Shear-wave speed of the undeformed solid, units gammadot d."""
    return 1.0 / math.sqrt(Re * Ca)


def sample(sim: Simulation, c: float) -> dict:
    """The figures of one output time."""
    mesh = sim.stepper.mesh_at(sim.state)
    vel = sim.stepper.nodal_velocity(sim.state.U)               # (n_n, 2)
    solid = np.unique(mesh.cells[mesh.region >= 1])
    V = vel[solid].mean(axis=0)
    speed = np.linalg.norm(vel[solid] - V, axis=1)
    surf = mesh.surfaces[0]
    s_speed = np.linalg.norm(vel[surf] - V, axis=1)
    P = mesh.vertices[surf]
    turn = np.degrees(np.abs(turning_angles(P)))
    i = int(np.argmax(turn))
    # the material's tangential velocity relative to the nodes', which sets the side of
    # the upwind normals (almansi.geometry.ale.MeshMotion.surface_velocity)
    motion = sim.stepper.motion
    n = ale.vertex_normals(P)
    tangent = np.stack([-n[:, 1], n[:, 0]], axis=1)
    targets = motion._targets(mesh)
    slide = motion._spacing_velocity(P, n, None if targets is None else targets[0])
    rel = np.sum((vel[surf] - V - slide) * tangent, axis=1)
    return dict(t=float(sim.state.t), mach=float(speed.max() / c),
                mach_at_sharpest=float(s_speed[i] / c),
                relative_tangential_at_sharpest=float(rel[i]),
                relative_tangential_sign_changes=int(np.sum(np.sign(rel) !=
                                                            np.sign(np.roll(rel, 1)))),
                surface_speed=[float(s_speed.min()), float(np.median(s_speed)),
                               float(s_speed.max())],
                max_turn=float(turn.max()), D=float(sim.row(0.0)["p0_D"]),
                steps=int(sim.state.step), rejected=int(sim.rejected),
                remeshes=int(sim.remeshes), surface_nodes=int(surf.size))


def run(Re: float, Ca: float, nodes: int, t_end: float, every: float, wall_cap: float,
        sets=(), floor: float | None = None) -> dict:
    """One case; its samples and how it ended (``floor``: the floor of the tip targets,
    :data:`almansi.geometry.gaps.CURVATURE_FLOOR`, for this run)."""
    kept = gaps.CURVATURE_FLOOR
    if floor is not None:
        gaps.CURVATURE_FLOOR = floor
    try:
        return _drive(Re, Ca, nodes, t_end, every, wall_cap, sets)
    finally:
        gaps.CURVATURE_FLOOR = kept


def _drive(Re, Ca, nodes, t_end, every, wall_cap, sets) -> dict:
    d = apply_overrides(with_keys(reynolds.case_table(Re, nodes, t_end), flow={"Ca": Ca}),
                        list(sets))
    sim = Simulation(case_from_dict(d, source=f"solid_mach:Re={Re:g},Ca={Ca:g}"))
    c = wave_speed(Re, Ca)
    t0 = time.perf_counter()
    rows, status, t = [], "completed", 0.0

    def cap(s):
        if time.perf_counter() - t0 > wall_cap:
            s.request_stop("wall cap")
    while t < t_end - 1e-12:
        t = min(t_end, t + every)
        try:
            sim.advance_to(t, on_step=cap)
            status = sim.stop_message or status
        except Exception as exc:            # a SolverFailure: how it ended is the result
            status = f"failed at t = {sim.state.t:.4g}: {str(exc).splitlines()[0][:160]}"
        rows.append(sample(sim, c))
        r = rows[-1]
        print(f"Re {Re:g} Ca {Ca:g}  t {r['t']:6.2f}  M {r['mach']:.2f}  surface speed "
              f"{r['surface_speed'][0]:.3f}/{r['surface_speed'][1]:.3f}/"
              f"{r['surface_speed'][2]:.3f}  turn {r['max_turn']:5.1f} (M there "
              f"{r['mach_at_sharpest']:.2f}, relative tangential "
              f"{r['relative_tangential_at_sharpest']:+.3f}, sign changes "
              f"{r['relative_tangential_sign_changes']})  D {r['D']:.4f}  "
              f"steps {r['steps']} ({r['rejected']} rejected)  remeshes {r['remeshes']}  "
              f"nodes {r['surface_nodes']}", flush=True)
        if status != "completed":
            break
    return dict(Re=Re, Ca=Ca, nodes=nodes, c=c, sets=list(sets), status=status,
                curvature_floor=gaps.CURVATURE_FLOOR,  # this run's (run() sets it)
                t=float(sim.state.t), wall_s=time.perf_counter() - t0, samples=rows)


def _run(args):
    return run(*args)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["50:0.2", "100:0.2"],
                    help="Re:Ca pairs")
    ap.add_argument("--nodes", type=int, default=64)
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--sample", type=float, default=0.5)
    ap.add_argument("--wall-cap", type=float, default=900.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument("--curvature-floor", type=float, default=None,
                    help="floor of the tip targets over the base spacing (default: "
                         "almansi.geometry.gaps.CURVATURE_FLOOR)")
    ap.add_argument("--write", action="store_true")
    a = ap.parse_args(argv)
    jobs = [(float(re), float(ca), a.nodes, a.t_end, a.sample, a.wall_cap, a.sets,
             a.curvature_floor)
            for re, ca in (c.split(":") for c in a.cases)]
    if a.workers > 1:
        with get_context("spawn").Pool(a.workers) as pool:
            out = pool.map(_run, jobs, chunksize=1)
    else:
        out = [_run(j) for j in jobs]
    print("\n| Re | Ca | c | M (largest) | outcome | t | steps | rejected | remeshes | wall (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in out:
        s = r["samples"]
        print(f"| {r['Re']:g} | {r['Ca']:g} | {r['c']:.3f} | "
              f"{max(x['mach'] for x in s):.2f} | {r['status']} | {r['t']:.2f} | "
              f"{s[-1]['steps']} | {s[-1]['rejected']} | {s[-1]['remeshes']} | "
              f"{r['wall_s']:.0f} |")
    if a.write:
        old = json.loads(OUT.read_text()) if OUT.exists() else []
        key = lambda r: (r["Re"], r["Ca"], r["nodes"], tuple(r["sets"]),
                         r.get("curvature_floor", gaps.CURVATURE_FLOOR))
        keep = [o for o in old if key(o) not in {key(r) for r in out}]
        OUT.write_text(json.dumps(keep + out, indent=1) + "\n")
        print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
