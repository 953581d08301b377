"""The ca test: Ca = 0.02 ... 1.0 to t = 30; the largest steady Ca and what the larger
ones do (criterion: almansi.validation.criteria.ca_verdict)."""
from __future__ import annotations

import math

import numpy as np

from almansi.validation import criteria
from almansi.validation.paper import with_keys
from tools.validate.stress.common import base_case, record, rows_of, run_case, show, workdir

CA_VALUES = (0.02, 0.1, 0.2, 0.3, 0.5, 0.65, 0.8, 1.0)


def row(ca: float, a) -> dict:
    """Run the test's case at one Ca and return its row."""
    T = a.times
    d = with_keys(base_case(a.nodes, T["ca"]), flow={"Ca": ca})
    o = run_case(a, d, workdir(a, "ca") / f"ca{ca:g}", f"Ca={ca:g}")
    t, D = o.series.get("time"), o.series.get("p0_D")
    kind = criteria.classify(o.status, o.nonfinite, t, D, T["steady_window"])
    per = criteria.periodicity(t, D) if kind == "unsteady" else None
    done = o.status == "completed" and o.has_rows
    r = dict(Ca=ca, outcome=kind, D=o.final_D, phi=o.final_phi,
             D_range_rel=criteria.relative_range(t, D, T["steady_window"]) if done
             else math.nan,
             period=per["period"] if per else math.nan,
             max_area_error=float(np.max(np.abs(o.series["p0_area_error"])))
             if o.has_rows else math.nan) | o.figures()
    show(r, ("Ca", "outcome", "final_time", "D", "phi", "D_range_rel", "steps",
             "rejected", "wall_seconds", "nonfinite", "message"))
    return r


def check(a) -> dict:
    T = a.times
    # the longest runs first (the largest Ca that still completes, about 0.6)
    rows = rows_of(row, CA_VALUES, a, first=sorted(CA_VALUES, key=lambda c: abs(c - 0.6)))
    passed, largest = criteria.ca_verdict(rows)
    beyond = [dict(Ca=r["Ca"], outcome=r["outcome"], final_time=r["final_time"],
                   message=r["message"]) for r in rows if largest is None or r["Ca"] > largest]
    rec = record("ca", a, criteria.CA_CRITERION.format(w=T["steady_window"],
                                                       tol=criteria.STEADY_TOL),
                 passed, rows, t_end=T["ca"], largest_steady_ca=largest, beyond=beyond)
    print(f"  largest steady Ca: {largest}")
    return rec
