"""The steady state as a window mean: the ``mean`` steady stop and what summary.json says
of a run's accuracy.

Steady tank-treading keeps a lasting oscillation of D and phi at about half the
revolution period of the material (about 6.5 time units at H/d = 8 for Ca = 0.02-0.5),
0.15-0.6% of D in range at 64 surface nodes (docs/notes/2026-12-16-memory-error.md).  A
steady value is then the mean over a window that spans that period, not the value at the
end, and the ``range`` stop (:class:`SteadyWatch`) may never fire
on a coarse mesh.  With ``time.steady_measure = "mean"`` the run stops once the window
means of every D and phi have changed by at most ``time.steady_tol`` (relative) over the
last :data:`SHIFT` of a window (:class:`MeanSteadyWatch`): the first verdict comes after
1 + SHIFT windows of output.

:func:`window_statistics` gives, from the time series of a run, the window means, their
last change and the range over the window; :func:`accuracy_summary` is the ``accuracy``
object of summary.json for a case with ``run.accuracy``.
"""
from __future__ import annotations

from collections import deque

import numpy as np

#: phi is relative to a right angle, as in the range stop (phi itself tends to 45
#: degrees as Ca -> 0 and falls with Ca; a relative error of phi itself would weigh a
#: given angle error by 1 / phi).
PHI_SCALE = 90.0
#: The mean stop compares the window mean now with the one this fraction of a window
#: before.  A quarter (half until 2026-12-25): the first verdict 1.25 windows after the
#: start instead of 1.5, about a fifth of the steps of a steady point, for a steady term
#: fitted at K_S = 0.0251 instead of 0.0196 and the same settings chosen at every request
#: (docs/notes/2026-12-25-time-to-answer.md).
SHIFT = 0.25


def _means(t: np.ndarray, values: np.ndarray, t_now: float, window: float) -> np.ndarray:
    """Mean of the rows with time in (t_now - window, t_now], per column."""
    sel = (t > t_now - window + 1e-9) & (t <= t_now + 1e-9)
    return values[sel].mean(axis=0)


def mean_change(t, D, phi, window: float):
    """The window means of D and phi at the last time, their relative change since
    :data:`SHIFT` of a window before, and the relative range of D and phi over the window.

    Parameters
    ----------
    t : (m,) array
        Output times (increasing); they must span at least 1 + SHIFT ``window``.
    D, phi : (m, n) arrays
        One column per particle.
    window : float

    Returns
    -------
    dict
        ``D``, ``phi`` (n,) window means; ``change`` (n,) the larger of the two relative
        changes; ``range`` (n,) the larger relative range (D relative to its mean, phi
        to 90 degrees, as for the range stop).
    """
    t, D, phi = np.asarray(t, float), np.asarray(D, float), np.asarray(phi, float)
    now, before = t[-1], t[-1] - SHIFT * window
    Dm, Pm = _means(t, D, now, window), _means(t, phi, now, window)
    Db, Pb = _means(t, D, before, window), _means(t, phi, before, window)
    sel = t > now - window + 1e-9
    scale_D, scale_P = np.maximum(np.abs(Dm), 1e-12), PHI_SCALE
    change = np.maximum(np.abs(Dm - Db) / scale_D, np.abs(Pm - Pb) / scale_P)
    rng = np.maximum(np.ptp(D[sel], axis=0) / scale_D, np.ptp(phi[sel], axis=0) / scale_P)
    return {"D": Dm, "phi": Pm, "change": change, "range": rng}


class SteadyWatch:
    """Decides when a run has reached its steady state: every particle's D and
    inclination phi vary by at most ``tol`` (relative; phi relative to 90 degrees) over
    the last ``window`` time units of output rows (0: never)."""

    #: rows kept and first verdict: after SPAN windows of output (less SLACK), with at
    #: least MIN_ROWS rows
    SPAN, SLACK, MIN_ROWS = 1.0, 0.0, 3

    def __init__(self, n_particles: int, tol: float, window: float):
        self.n, self.tol, self.window = n_particles, tol, window
        self.rows: deque = deque()
        self.t_first = None

    def reset(self) -> None:
        """Forget the rows seen so far (the window starts again at the next one)."""
        self.rows.clear()
        self.t_first = None

    def update(self, row: dict) -> bool:
        """Take one output row; whether the run is steady now."""
        if self.tol <= 0 or self.n == 0:
            return False
        t = row["time"]
        if self.t_first is None:
            self.t_first = t
        self.rows.append((t, [row[f"p{k}_D"] for k in range(self.n)],
                          [row[f"p{k}_phi"] for k in range(self.n)]))
        span = self.SPAN * self.window
        while self.rows and self.rows[0][0] < t - span - 1e-9:
            self.rows.popleft()
        if t - self.t_first < span - self.SLACK or len(self.rows) < self.MIN_ROWS:
            return False
        T = np.array([r[0] for r in self.rows])                    # (n_rows,)
        D = np.array([r[1] for r in self.rows])                    # (n_rows, n)
        phi = np.array([r[2] for r in self.rows])
        if not (np.isfinite(D).all() and np.isfinite(phi).all()):
            return False
        return self.steady(T, D, phi)

    def steady(self, T, D, phi) -> bool:
        """The range rule on the kept rows."""
        dD = np.ptp(D, axis=0) / np.maximum(np.abs(D).mean(axis=0), 1e-12)
        dphi = np.ptp(phi, axis=0) / 90.0
        return bool(max(dD.max(), dphi.max()) <= self.tol)


class MeanSteadyWatch(SteadyWatch):
    """Decides when a run has reached its steady state in the mean: the means over the
    last ``window`` of every particle's D and phi have changed by at most ``tol``
    (relative) since :data:`SHIFT` of a window before (0: never).  Same interface as
    :class:`SteadyWatch`."""

    SPAN, SLACK, MIN_ROWS = 1.0 + SHIFT, 1e-9, 6

    def steady(self, T, D, phi) -> bool:
        """The rule of the window means (:func:`mean_change`)."""
        return bool(mean_change(T, D, phi, self.window)["change"].max() <= self.tol)


def steady_watch(case):
    """The steady stop of ``case``: :class:`MeanSteadyWatch` for ``time.steady_measure =
    "mean"``, else the range rule of :class:`SteadyWatch`."""
    cls = MeanSteadyWatch if case.time.steady_measure == "mean" else SteadyWatch
    return cls(len(case.particles), case.time.steady_tol, case.time.steady_window)


def run_accuracy(case, timeseries: dict, message: str) -> dict:
    """The ``accuracy`` object of summary.json from a run's time series
    (:func:`almansi.config.accuracy.accuracy_summary`): the rows after any refined
    start-up, and whether the run ended at its steady stop (its stop message)."""
    from almansi.config.accuracy import accuracy_summary
    t = np.asarray(timeseries["time"], float)
    keep = np.isfinite(t)
    if case.mesh.startup_refine > 1:
        keep &= t > case.mesh.startup_time + 1e-9
    n = len(case.particles)
    D = np.array([np.asarray(timeseries[f"p{k}_D"], float)[keep] for k in range(n)]).T
    phi = np.array([np.asarray(timeseries[f"p{k}_phi"], float)[keep] for k in range(n)]).T
    times, window = t[keep], case.time.steady_window
    enough = times.size >= 3 and times[-1] - times[0] >= MeanSteadyWatch.SPAN * window - 1e-9
    stats = mean_change(times, D.reshape(-1, n), phi.reshape(-1, n), window) if enough else None
    return accuracy_summary(case, stats, stopped_steady=message.startswith(STEADY_MESSAGE))


#: How the message of a run that ended at its steady stop begins.
STEADY_MESSAGE = "steady state at t = "
