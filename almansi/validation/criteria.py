"""The verdicts of the numerical-stability stress tests and the relaxation fit of
finite-Re runs.

How a run ended, as every criterion uses it:

* clean: no NaN or inf in ``timeseries.csv``, the shape files or the particle figures of
  ``summary.json``, and the run either completed, or stopped with a SolverFailure
  (summary status "failed", a message, and ``last_good_state.npz`` saved), or was
  stopped from outside before its end (a wall-clock cap, an interrupt); an exception of
  any other kind is a crash;
* steady: completed, and D varied by less than :data:`STEADY_TOL` (1e-3) of its mean
  over the last :data:`STEADY_WINDOW` (5) time units;
* periodic: completed, not steady, and the second half of the run holds at least three
  maxima of D whose values agree within 1% of D and whose spacings agree within 10%.

The D range over a window is the peak-to-peak of D over the last ``window`` time units
over its mean (:func:`relative_range`).

The tests' criteria (tools/validate/stress):

* ca: every run clean, at least one Ca steady, every Ca up to the largest steady one
  steady; beyond it any clean end (:func:`ca_verdict`);
* re: every run clean and completed to its end time, and what is left of D once the
  fitted viscous relaxation is taken out (:func:`relaxation_fit`, over t >=
  :data:`RE_FIT_FROM`) varies by less than :data:`RE_RESIDUAL_TOL` (1%) of D_inf over
  every 5 time units (:func:`re_verdict`);
* dt: every run clean; adaptive runs complete with D within :data:`DT_TOL` (0.5%) of
  the reference's, fixed-step runs the same or stopped with a SolverFailure;
* gap: the gap comes down to :data:`GAP_REACH` d or less, no overlap, clean, and either
  complete with at least :data:`GAP_ELEMENTS` triangles across the gap at every step, or
  stopped with the mesh.min_gap message and the last good state saved;
* long: completed, clean, the drifts of D and of the area below :data:`LONG_TOL` (0.1%);
* perturb: both runs complete with finite figures, D and phi within
  :data:`PERTURB_TOL` (0.5%) of the unperturbed mesh's.

Relaxation: over t >= t0 a finite-Re record is fitted with
D(t) = D_inf + A exp(-(t - t0) / tau) (:func:`relaxation_fit`); it relaxes when the
time constant is positive and below ten fitted spans and A exceeds three times the
fit's residual (:func:`relaxes`).
"""
from __future__ import annotations

import math

import numpy as np

#: steadiness: relative range of D over the last STEADY_WINDOW time units below STEADY_TOL
STEADY_TOL, STEADY_WINDOW = 1e-3, 5.0
#: periodicity: at least PERIODIC_MAXIMA maxima of D in the second half, whose values
#: agree within PERIODIC_PEAK_SPREAD of D and whose spacings within PERIODIC_SPACING_SPREAD
PERIODIC_MAXIMA, PERIODIC_PEAK_SPREAD, PERIODIC_SPACING_SPREAD = 3, 0.01, 0.1
#: re test: the fit of the viscous relaxation starts at RE_FIT_FROM; what it leaves of D
#: must vary by less than RE_RESIDUAL_TOL of D_inf over every 5 time units.  At Re >= 20
#: the channel flow settles by viscous diffusion with a time constant of 1.5-1.8 Re
#: (docs/notes/2026-12-16-re50-relaxation.md), so no run of 100 shear times is steady
#: to STEADY_TOL; 1% separates that relaxation (what it leaves varies by 0.24-0.55% over
#: 5 time units at Re = 50, 150 nodes, refined start-up; docs/data/re_relaxation.json)
#: from the lasting swings of a solid whose memory fails (2.7-8.4% at 64-150 nodes).
RE_FIT_FROM, RE_RESIDUAL_TOL = 30.0, 1e-2
#: dt test: D of every accurate run within DT_TOL of the reference's
DT_TOL = 5e-3
#: gap test: the gap to reach (diameters), the triangles that must lie across it
GAP_REACH, GAP_ELEMENTS = 0.02, 4
#: long test: the largest drift of D and of the area
LONG_TOL = 1e-3
#: perturb test: the largest change of D and phi
PERTURB_TOL = 5e-3


# ---------------------------------------------------------------------- how a run ended
def is_clean(status: str, summary_status: str, message: str, last_good_saved: bool,
             nonfinite) -> bool:
    """Whether a run ended cleanly (module docstring).

    Parameters
    ----------
    status : str
        How the call ended: ``"completed"``, ``"failed"`` (a SolverFailure),
        ``"crashed"`` (any other exception) or ``"stopped"`` (before its end, from
        outside: a wall-clock cap or an interrupt).
    summary_status : str
        The status in the run's ``summary.json`` (``""`` without one).
    message : str
        The failure message.
    last_good_saved : bool
        Whether ``last_good_state.npz`` was written.
    nonfinite : sequence
        The outputs that hold a NaN or inf.
    """
    done = status == summary_status == "completed"
    failed = status == summary_status == "failed" and bool(message) and last_good_saved
    # stopped from outside before its end (a wall-clock cap, an interrupt): no verdict
    # on the method, but its outputs must be finite
    stopped = status == "stopped"
    return (done or failed or stopped) and not nonfinite


def window(t: np.ndarray, y: np.ndarray, width: float) -> np.ndarray:
    """The values of ``y`` over the last ``width`` time units of ``t``."""
    return y[t >= t[-1] - width - 1e-9]


def relative_range(t: np.ndarray, y: np.ndarray, width: float) -> float:
    """Peak-to-peak of ``y`` over the last ``width`` time units, over its mean there."""
    v = window(t, y, width)
    return float(np.ptp(v) / abs(np.mean(v)))


def steady_value(t: np.ndarray, y: np.ndarray, width: float = 4.0) -> tuple[float, float]:
    """Mean and half peak-to-peak of ``y`` over the last ``width`` time units."""
    sel = t >= t[-1] - width
    return float(np.mean(y[sel])), float(0.5 * np.ptp(y[sel]))


def periodicity(t: np.ndarray, D: np.ndarray) -> dict | None:
    """Period and spreads of the maxima of D over the second half of a series.

    Returns
    -------
    dict or None
        ``period`` (mean spacing of the maxima), ``peak_spread`` (range of the maxima
        over the mean of D), ``period_spread`` (range of the spacings over their mean),
        ``maxima``; None when there are fewer than three maxima.
    """
    sel = t >= 0.5 * t[-1]
    t, D = t[sel], D[sel]
    k = np.flatnonzero((D[1:-1] > D[:-2]) & (D[1:-1] >= D[2:])) + 1
    if len(k) < PERIODIC_MAXIMA:
        return None
    gaps = np.diff(t[k])
    return dict(period=float(np.mean(gaps)),
                peak_spread=float(np.ptp(D[k]) / np.mean(D)),
                period_spread=float(np.ptp(gaps) / np.mean(gaps)), maxima=int(len(k)))


def classify(status: str, nonfinite, t: np.ndarray, D: np.ndarray,
             width: float = STEADY_WINDOW, tol: float = STEADY_TOL) -> str:
    """How a run ended: ``steady``, ``periodic``, ``unsteady`` (completed, neither),
    ``failed`` or ``crashed``; ``"<status>, NaN in output"`` when an output holds a NaN
    or inf.

    Parameters
    ----------
    status : str
        ``completed``, ``failed`` or ``crashed``.
    nonfinite : sequence
        The outputs holding a NaN or inf.
    t, D : ndarray
        The time series of D of particle 0.
    width, tol : float
        The window and the relative range of the steady criterion.
    """
    if nonfinite:
        return f"{status}, NaN in output"
    if status != "completed":
        return status
    if relative_range(t, D, width) < tol:
        return "steady"
    p = periodicity(t, D)
    if p and p["peak_spread"] < PERIODIC_PEAK_SPREAD \
            and p["period_spread"] < PERIODIC_SPACING_SPREAD:
        return "periodic"
    return "unsteady"


# ---------------------------------------------------------------------- the tests' verdicts
CA_CRITERION = ("every run clean; at least one Ca steady (D range over the last {w:g} time "
                "units < {tol:g} relative) and every Ca up to the largest steady one steady; "
                "beyond it completed unsteady or stopped with a SolverFailure")


def ca_verdict(rows: list) -> tuple[bool, float | None]:
    """PASS or FAIL of the ca test from its rows, and the largest steady Ca.

    Each row needs ``Ca``, ``outcome`` (:func:`classify`) and ``clean``; this sets its
    ``ok``: clean, and steady unless its Ca lies beyond the largest steady one.
    """
    steady = [r["Ca"] for r in rows if r["outcome"] == "steady"]
    largest = max(steady) if steady else None
    for r in rows:
        beyond = largest is not None and r["Ca"] > largest
        r["ok"] = bool(r["clean"] and (r["outcome"] == "steady" or beyond))
    return largest is not None and all(r["ok"] for r in rows), largest


RE_CRITERION = ("every run clean and completed to t = {t_end:g}, and D, once the fitted "
                "viscous relaxation D_inf + A exp(-(t - {t0:g}) / tau) is taken out, varies "
                "by less than {tol:g} of D_inf over every 5 time units after t = {t0:g}")


def re_residual(t: np.ndarray, D: np.ndarray, t_from: float = RE_FIT_FROM) -> dict:
    """The relaxation fit of a finite-Re record and the largest range of what it leaves
    over 5 time units (``residual_range``, relative to D_inf); NaN figures when the
    record ends before ``t_from + 10``."""
    if len(t) == 0 or t[-1] < t_from + 10.0:
        return dict(limit=math.nan, tau=math.nan, residual_range=math.nan)
    fit = relaxation_fit(t, D, t_from)
    return dict(limit=fit["limit"], tau=fit["tau"] if relaxes(fit, t[-1] - t_from)
                else math.nan,
                residual_range=float(residual_ranges(t, D, fit, t_from).max()))


def re_verdict(clean: bool, status: str, residual_range: float) -> bool:
    """A row of the re test: clean, completed, and the residual range below
    :data:`RE_RESIDUAL_TOL`."""
    return bool(clean and status == "completed" and residual_range < RE_RESIDUAL_TOL)


def dt_ok(clean: bool, status: str, adaptive: bool, D_rel_diff: float) -> bool:
    """A row of the dt test: clean; completed with D within :data:`DT_TOL` of the
    reference's, or, for a fixed step, stopped with a SolverFailure."""
    accurate = status == "completed" and D_rel_diff < DT_TOL
    return bool(clean and (accurate if adaptive else accurate or status == "failed"))


def gap_ok(reached: float, overlap: str, clean: bool, status: str, message: str,
           last_good_saved: bool, fewest_across) -> bool:
    """A row of the gap test (module docstring); ``reached`` is the thinnest gap in
    diameters, ``fewest_across`` the fewest triangles across it (None: never counted)."""
    resolved = status == "completed" and (fewest_across or 0) >= GAP_ELEMENTS
    stopped = status == "failed" and "mesh.min_gap" in message and last_good_saved
    return bool(reached <= GAP_REACH and not overlap and clean and (resolved or stopped))


def mean_drift(t: np.ndarray, v: np.ndarray, width: float, mean_over: float,
               scale: float) -> float:
    """Change of the mean of ``v`` between the first and the last ``mean_over`` time
    units of the last ``width`` time units, over ``scale`` (the long test's drift)."""
    start = t[-1] - width
    first = v[(t >= start - 1e-9) & (t <= start + mean_over + 1e-9)]
    end = v[t >= t[-1] - mean_over - 1e-9]
    return float(abs(np.mean(end) - np.mean(first)) / scale)


def long_ok(clean: bool, status: str, D_drift: float, area_drift: float) -> bool:
    """The long test: completed, clean, both drifts below :data:`LONG_TOL`."""
    return bool(clean and status == "completed" and D_drift < LONG_TOL
                and area_drift < LONG_TOL)


def perturb_ok(rows: list) -> bool:
    """The perturb test from its two rows (the mesh as made, then the perturbed one)."""
    p = rows[1]
    return bool(all(r["status"] == "completed" and r["finite"] for r in rows)
                and p["D_rel_diff"] < PERTURB_TOL and p["phi_rel_diff"] < PERTURB_TOL)


# ---------------------------------------------------------------------- relaxation
def relaxation_fit(t: np.ndarray, D: np.ndarray, t_from: float) -> dict:
    """Least-squares fit of D(t) = D_inf + A exp(-(t - t_from) / tau) over t >= t_from.

    Returns
    -------
    dict
        ``limit`` (D_inf), ``amplitude`` (A), ``tau`` (NaN when the fit does not
        converge: no relaxation), and what is left over: ``residual_std`` and
        ``residual_max``, relative to D_inf.
    """
    from scipy.optimize import curve_fit

    m = t >= t_from
    tt, DD = t[m], D[m]

    def model(x, d_inf, amp, tau):
        return d_inf + amp * np.exp(-(x - t_from) / tau)
    try:
        (d_inf, amp, tau), _ = curve_fit(model, tt, DD, p0=(DD[-1], DD[0] - DD[-1], 30.0))
    except RuntimeError:                     # no convergence: no relaxation to report
        d_inf, amp, tau = float(DD.mean()), 0.0, math.nan
    res = DD - (model(tt, d_inf, amp, tau) if np.isfinite(tau) else d_inf)
    return dict(limit=float(d_inf), amplitude=float(amp), tau=float(tau),
                residual_std=float(res.std() / d_inf),
                residual_max=float(np.abs(res).max() / d_inf))


def relaxes(fit: dict, span: float) -> bool:
    """Whether a fit found a relaxation inside the fitted ``span``: a positive time
    constant shorter than ten spans and an amplitude above 3x the residual, rather than
    a flat or noisy record."""
    return bool(0.0 < fit["tau"] < 10 * span
                and abs(fit["amplitude"]) > 3 * fit["residual_std"] * abs(fit["limit"]))


def drift(t: np.ndarray, v: np.ndarray, t_from: float, width: float = 10.0) -> float:
    """Mean of ``v`` over the last ``width`` time units over its mean over the first
    ``width`` after ``t_from``, minus 1."""
    first = v[(t >= t_from) & (t <= t_from + width)].mean()
    return float(v[t >= t[-1] - width].mean() / first - 1)


def residual_ranges(t: np.ndarray, v: np.ndarray, fit: dict, t_from: float,
                    width: float = 5.0) -> np.ndarray:
    """Range of what the fit leaves over in each ``width`` after ``t_from``, relative to
    the fit's limit (the steady criterion's measure once the relaxation is taken out);
    without a relaxation, of ``v`` itself."""
    if relaxes(fit, t[-1] - t_from):
        v = v - fit["amplitude"] * np.exp(-(t - t_from) / fit["tau"])
    lows = np.arange(t_from, t[-1] - width + 1e-9, width)
    return np.array([np.ptp(v[(t >= lo) & (t <= lo + width)]) for lo in lows]) / fit["limit"]
