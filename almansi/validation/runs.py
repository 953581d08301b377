"""Running a validation case and saying how it ended.

:func:`run_table` runs a case table into a run directory and returns an
:class:`Outcome` (status, summary figures, the outputs holding a NaN or inf, the time
series); a SolverFailure is an outcome, and so is any other exception (a crash), and so
is a run stopped before its end by a wall-clock cap.  :func:`outcome_of` reads the
outcome of a run directory made earlier (also one interrupted from outside).
:func:`run_or_resume` runs a case, or continues the checkpoint of an earlier run of it.
:func:`integrate` and :func:`sample_rows` drive a :class:`~almansi.simulation.Simulation`
directly, sampling its diagnostics row at fixed times.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import pathlib
import re
import time

import numpy as np

from almansi.config import apply_overrides, case_from_dict
from almansi.errors import SolverFailure
from almansi.io.results import shape_files
from almansi.io.rundir import RunDirectory, read_timeseries
from almansi.simulation import Simulation, resume, run
from almansi.simulation.steady import STEADY_MESSAGE
from almansi.validation.criteria import is_clean


def short(message: str) -> str:
    """A failure message without its 'last good state' tail (the state's time is the
    final time, and whether it was saved is stored on its own)."""
    return re.sub(r" \(last good state at [^()]*\)$", "", message)


@dataclasses.dataclass
class Outcome:
    """How one run ended, with its time series (not stored)."""

    label: str
    status: str                 # completed | failed | crashed | stopped
    summary_status: str         # the status in summary.json ("" if there is none)
    message: str
    final_time: float
    t_end: float
    steps: int
    rejected: int
    remeshes: int
    wall_seconds: float
    nonfinite: list             # outputs holding a NaN or inf
    last_good_saved: bool
    final_D: float              # of particle 0 at the final time (summary.json)
    final_phi: float
    series: dict = dataclasses.field(default_factory=dict, repr=False)

    @property
    def clean(self) -> bool:
        """Completed, or stopped with a SolverFailure, and no NaN in the outputs."""
        return is_clean(self.status, self.summary_status, self.message,
                        self.last_good_saved, self.nonfinite)

    @property
    def has_rows(self) -> bool:
        return bool(len(self.series.get("time", ())))

    def figures(self) -> dict:
        """The stored figures (no series)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
             if f.name != "series"}
        d["message"] = short(self.message)
        d["clean"] = self.clean
        return d


def nonfinite_outputs(out: pathlib.Path) -> list[str]:
    """Outputs of a run directory that hold a NaN or inf: time-series columns, shape
    files, particle figures of the summary, arrays of the last good state."""
    bad = []
    if (out / "timeseries.csv").exists():
        for name, col in read_timeseries(out).items():
            if col.dtype.kind == "f" and not np.all(np.isfinite(col)):
                bad.append(f"timeseries.csv:{name}")
    for f in shape_files(out):
        values = np.genfromtxt(f, delimiter=",", skip_header=2)
        if values.size and not np.all(np.isfinite(values)):
            bad.append(f"shapes/{f.name}")
    summary = out / "summary.json"
    if summary.exists():
        for k, p in enumerate(json.loads(summary.read_text()).get("particles", [])):
            bad += [f"summary.json:p{k}_{key}" for key, v in p.items()
                    if isinstance(v, float) and not math.isfinite(v)]
    state = out / "last_good_state.npz"
    if state.exists():
        with np.load(state) as z:
            bad += [f"{state.name}:{k}" for k in ("U", "X") if not np.all(np.isfinite(z[k]))]
    return bad


def run_table(d: dict, out: pathlib.Path, label: str, settings=(), on_step=None,
              source: str = "validation", wall_cap: float | None = None) -> Outcome:
    """Run case table ``d`` into ``out`` and say how it ended.

    Parameters
    ----------
    d : dict
        The case table.
    out : pathlib.Path
        The run directory (replaced if it exists).
    label : str
        A name of the run, kept in the outcome.
    settings : sequence of str
        ``KEY=VALUE`` overrides applied to ``d`` first, as ``--set`` does.
    on_step : callable, optional
        Called with the simulation after every step attempt.
    source : str
        Where the case comes from, for its error messages.
    wall_cap : float, optional
        Wall-clock seconds after which the run is stopped at the end of a step (status
        ``stopped``, its summary and checkpoint written: ``almansi resume`` continues
        it).
    """
    if settings:
        d = apply_overrides(copy.deepcopy(d), list(settings))
    case = case_from_dict(d, source=f"{source}:{label}")
    t0 = time.perf_counter()

    def watch(sim):
        if on_step is not None:
            on_step(sim)
        if wall_cap and time.perf_counter() - t0 > wall_cap and not sim.stop_message:
            sim.request_stop(f"wall cap of {wall_cap:g} s at t = {sim.state.t:.6g}")
    status, message = None, ""
    try:
        run(case, RunDirectory.create(out, force=True), quiet=True,
            on_step=watch if (on_step is not None or wall_cap) else None)
    except SolverFailure as exc:
        status, message = "failed", str(exc)
    except Exception as exc:                     # a crash: exactly what must not happen
        status, message = "crashed", f"{type(exc).__name__}: {' '.join(str(exc).split())}"
    return outcome_of(out, label, case.time.t_end, status, message,
                      time.perf_counter() - t0)


def outcome_of(out: pathlib.Path, label: str, t_end: float, status: str | None = None,
               message: str = "", wall_seconds: float = math.nan) -> Outcome:
    """The outcome of the run in directory ``out`` (to ``t_end``).

    ``status`` and ``message`` are those of the call that ran it (:func:`run_table`);
    without them they are read from its summary.json: ``completed`` or ``failed`` as
    written there, ``stopped`` for a run that ended before ``t_end`` without failing
    and not at its steady state (a wall-clock cap, a callback's stop, an interrupt) or
    left no summary (killed).
    """
    summary = json.loads((out / "summary.json").read_text()) \
        if (out / "summary.json").exists() and status != "crashed" else {}
    series = read_timeseries(out) if (out / "timeseries.csv").exists() else {}
    times = series.get("time", np.zeros(0))
    final_time = summary.get("final_time", float(times[-1]) if len(times) else 0.0)
    if status is None:
        status = summary.get("status", "stopped")
        message = summary.get("message", "no summary.json: stopped from outside")
        if status == "failed":
            message = short(message)
    early = final_time < t_end - 1e-9 * max(1.0, t_end)
    if status in ("completed", "interrupted") and early \
            and not summary.get("message", "").startswith(STEADY_MESSAGE):
        status = "stopped"                    # (a steady stop is a completed run)
        message = summary.get("message", message)
    p0 = (summary.get("particles") or [{}])[0]
    # without a summary (a run killed from outside) the counts of its last row
    last = {k: v[-1] for k, v in series.items()} if len(times) and not summary else {}
    return Outcome(label=label, status=status, summary_status=summary.get("status", ""),
                   message=message, final_time=final_time,
                   t_end=t_end, steps=int(summary.get("steps", last.get("step", -1))),
                   rejected=int(summary.get("rejected_steps", last.get("rejected_steps", -1))),
                   remeshes=int(summary.get("remeshes", last.get("remeshes", -1))),
                   wall_seconds=float(summary.get("wall_seconds",
                                                  last.get("wall_seconds", wall_seconds))),
                   nonfinite=nonfinite_outputs(out),
                   last_good_saved=(out / "last_good_state.npz").exists(),
                   final_D=p0.get("D", last.get("p0_D", math.nan)),
                   final_phi=p0.get("phi", last.get("p0_phi", math.nan)),
                   series=series)


def run_or_resume(d: dict, out: pathlib.Path, resume_run: bool = False,
                  source: str = "validation"):
    """Run case table ``d`` into ``out`` or, with ``resume_run`` and a checkpoint there,
    continue it (to the table's ``t_end``, which may extend a finished run).

    Returns
    -------
    summary : dict
        The run's summary (with the failure message of a SolverFailure).
    ts : numpy structured array
        Its ``timeseries.csv``.
    wall : float
        Wall seconds (of all legs of a resumed run).
    """
    case = case_from_dict(d, source=source)
    t0 = time.perf_counter()
    try:
        if resume_run and (out / "checkpoint.npz").exists():
            summary = resume(out, quiet=True, t_end=case.time.t_end)
        else:
            summary = run(case, RunDirectory.create(out, force=True), quiet=True)
    except SolverFailure as exc:
        summary = json.loads((out / "summary.json").read_text())
        summary["message"] = str(exc)
    wall = summary.get("wall_seconds", time.perf_counter() - t0)
    ts = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    return summary, ts, wall


def sample_rows(sim: Simulation, t_end: float, interval: float) -> dict:
    """Advance ``sim`` to ``t_end`` one ``interval`` at a time (the steps of a run with
    that output interval); its diagnostics rows as columns."""
    rows = []
    t0 = time.perf_counter()
    for i in range(1, int(round(t_end / interval)) + 1):
        sim.advance_to(i * interval)
        rows.append(sim.row(t0))
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def integrate(case, sample: float = 0.1, callback=None):
    """Run ``case`` to its t_end, sampling the diagnostics every ``sample`` (and
    restarting the time history where the walls stop).

    Parameters
    ----------
    case : almansi.config.schema.Case
    sample : float
        The sampling interval.
    callback : callable, optional
        ``callback(sim) -> dict`` of extra columns at every sample.

    Returns
    -------
    sim : Simulation
    series : dict of ndarray
    wall : float
        Wall seconds of the run.
    """
    sim = Simulation(case)
    rows = []
    t0 = time.perf_counter()
    times = np.arange(sample, case.time.t_end + 0.5 * sample, sample)
    stop = case.channel.stop_time
    for t in times:
        sim.advance_to(float(t))
        if stop is not None and abs(t - stop) < 1e-9:
            sim.restart_history()
        row = sim.row(t0)
        if callback is not None:
            row.update(callback(sim))
        rows.append(row)
    series = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    return sim, series, time.perf_counter() - t0
