"""Study of 2026-12-25, conclusion in docs/notes/2026-12-25-tip-refinement-cost.md: what
the curvature refinement of the surface nodes at sharp tips (``mesh.surface_max_turn``)
costs where tips are sharp, and what it buys.

Two scenes of the stress tests at reduced resolution, each with the settings of
``--set`` (repeatable; none: the defaults), stopped after ``--wall-cap`` seconds:

``re100``
    Re = 100, Ca = 0.2, from the developed shear flow (the re stress test's case), to
    ``--t-end`` (default 15).
``ca``
    one particle at Ca = ``--ca`` (Re = 0.125, the ca stress test's case), to
    ``--t-end``; with ``--window-from T`` the steps and rejections counted from t = T.

Each prints one line: how the run ended, t reached, steps, rejected steps, remeshes,
the surface node count at the end, wall seconds and D.

    python -m tools.studies.tip_refinement re100 --nodes 64 --t-end 15 --wall-cap 900 \\
        [--set mesh.surface_max_turn=0]
    python -m tools.studies.tip_refinement ca --ca 1.0 --nodes 64 --t-end 4.5 \\
        --window-from 3 [--set mesh.surface_max_turn=0]
"""
from __future__ import annotations

import argparse
import time

from almansi.config import apply_overrides, case_from_dict
from almansi.simulation import Simulation
from almansi.validation.paper import scaled_case_table, with_keys
from tools.validate.stress import reynolds


def table(scene: str, nodes: int, t_end: float, ca: float) -> dict:
    if scene == "re100":
        return reynolds.case_table(100.0, nodes, t_end)
    return with_keys(scaled_case_table(nodes, t_end, 0.25), flow={"Ca": ca})


def run(scene: str, nodes: int, t_end: float, ca: float, sets, wall_cap: float | None,
        window_from: float = 0.0) -> dict:
    """Drive the scene step by step; the figures of its end."""
    d = apply_overrides(table(scene, nodes, t_end, ca), list(sets))
    sim = Simulation(case_from_dict(d, source=f"tip_refinement:{scene}"))
    t0 = time.perf_counter()
    status = "completed"
    s0 = r0 = m0 = 0
    if window_from > 0:
        sim.advance_to(window_from)
        s0, r0, m0 = sim.state.step, sim.rejected, sim.remeshes

    def cap(s):
        if wall_cap and time.perf_counter() - t0 > wall_cap:
            s.request_stop("wall cap")
    try:
        sim.advance_to(t_end, on_step=cap)
        status = sim.stop_message or status
    except Exception as exc:               # a SolverFailure: how it ended is the result
        status = f"failed: {exc}"
    row = sim.row(0.0)
    return dict(scene=scene, sets=list(sets), status=status, t=sim.state.t,
                steps=sim.state.step - s0, rejected=sim.rejected - r0,
                remeshes=sim.remeshes - m0, surface_nodes=int(len(sim.problem.mesh.surfaces[0])),
                wall_s=time.perf_counter() - t0, D=row["p0_D"])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", choices=("re100", "ca"))
    ap.add_argument("--nodes", type=int, default=64)
    ap.add_argument("--t-end", type=float, default=15.0)
    ap.add_argument("--ca", type=float, default=1.0)
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument("--wall-cap", type=float, default=None)
    ap.add_argument("--window-from", type=float, default=0.0)
    a = ap.parse_args(argv)
    r = run(a.scene, a.nodes, a.t_end, a.ca, a.sets, a.wall_cap, a.window_from)
    print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                    for k, v in r.items()), flush=True)


if __name__ == "__main__":
    main()
