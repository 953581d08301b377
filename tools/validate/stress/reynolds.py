"""The re test: Re = 50 and 100 at Ca = 0.2 from the developed shear flow, with the
default settings, to t = 100 (criterion: almansi.validation.criteria.re_verdict).

At these Re the channel flow settles by viscous diffusion over times of order Re, so the
test judges what D does once that relaxation is fitted and taken out, not whether D is
steady.  Records made while the transported trace was the default, to t = 30 under the
steady-or-periodic criterion, ran it first and the constrained trace where it failed;
their rows say which trace each used."""
from __future__ import annotations

import math

import numpy as np

from almansi.validation import criteria
from almansi.validation.paper import with_keys
from tools.validate.stress.common import (base_case, record, rows_of, run_case, show,
                                          trace_of, workdir)

RE_VALUES = (50.0, 100.0)


def case_table(Re: float, nodes: int, t_end: float) -> dict:
    """The test's case at one Re: the stress tests' particle in the developed shear."""
    return with_keys(base_case(nodes, t_end, interval=0.25), flow={"Re": Re},
                     channel={"initial_flow": "shear"})


def row(Re: float, a) -> dict:
    """Run the test's case at one Re and return its row."""
    T = a.times
    d = case_table(Re, a.nodes, T["re"])
    o = run_case(a, d, workdir(a, "re") / f"re{Re:g}", f"Re={Re:g}")
    t, D = o.series.get("time"), o.series.get("p0_D")
    kind = criteria.classify(o.status, o.nonfinite, t, D, T["steady_window"])
    done = o.status == "completed" and o.has_rows
    fit = criteria.re_residual(t if done else np.zeros(0), D, T["re_fit_from"])
    r = dict(Re=Re, stress_trace=trace_of(a), outcome=kind,
             ok=criteria.re_verdict(o.clean, o.status, fit["residual_range"]),
             D=o.final_D, phi=o.final_phi, D_inf=fit["limit"], tau_D=fit["tau"],
             residual_range=fit["residual_range"],
             D_range_rel=criteria.relative_range(t, D, T["steady_window"]) if done
             else math.nan) | o.figures()
    show(r, ("Re", "outcome", "final_time", "D", "D_inf", "tau_D", "residual_range",
             "steps", "rejected", "remeshes", "wall_seconds", "message"))
    return r


def check(a) -> dict:
    T = a.times
    rows = rows_of(row, RE_VALUES, a)
    return record("re", a, criteria.RE_CRITERION.format(
                      t_end=T["re"], t0=T["re_fit_from"], tol=criteria.RE_RESIDUAL_TOL),
                  all(r["ok"] for r in rows), rows, t_end=T["re"])
