"""The re test: Re = 50 and 100 at Ca = 0.2 from the developed shear flow, with the
default settings (criterion: almansi.validation.criteria.re_ok).  The records made
while the transported trace was the default ran it first and the constrained trace
where it failed; their rows say which trace each used."""
from __future__ import annotations

import math

from almansi.validation import criteria
from almansi.validation.paper import with_keys
from tools.validate.stress.common import base_case, record, run_case, show, trace_of, workdir

RE_VALUES = (50.0, 100.0)


def check(a) -> dict:
    T = a.times
    rows = []
    trace = trace_of(a)
    for Re in RE_VALUES:
        d = with_keys(base_case(a.nodes, T["re"], interval=0.25), flow={"Re": Re},
                      channel={"initial_flow": "shear"})
        o = run_case(a, d, workdir(a, "re") / f"re{Re:g}", f"Re={Re:g}")
        t, D = o.series.get("time"), o.series.get("p0_D")
        kind = criteria.classify(o.status, o.nonfinite, t, D, T["steady_window"])
        done = o.status == "completed" and o.has_rows
        per = criteria.periodicity(t, D) if o.status == "completed" else None
        r = dict(Re=Re, stress_trace=trace, outcome=kind, ok=criteria.re_ok(o.clean, kind),
                 D=o.final_D, phi=o.final_phi,
                 D_range_rel=criteria.relative_range(t, D, T["steady_window"]) if done
                 else math.nan,
                 period=per["period"] if per else math.nan) | o.figures()
        rows.append(r)
        show(r, ("Re", "stress_trace", "outcome", "final_time", "D", "phi",
                 "D_range_rel", "steps", "rejected", "wall_seconds", "message"))
    return record("re", a, "every run clean, and steady (D range over the last "
                  f"{T['steady_window']:g} time units < {criteria.STEADY_TOL:g} relative), "
                  "periodic (maxima of D in the second half of the run within 1% of D and "
                  "their spacings within 10%) or stopped with a SolverFailure",
                  all(r["ok"] for r in rows), rows, t_end=T["re"])
