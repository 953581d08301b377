"""The run: a case integrated to ``time.t_end`` into a run directory, with outputs,
checkpoints, a steady stop and interrupts, all as callbacks on the simulation.

A run starts from rest (walls started impulsively at t = 0, stopped impulsively at
``channel.stop_time`` if given), or with ``start.from_run`` at t = 0 from another run's
state (:mod:`almansi.simulation.transfer`), and integrates to ``time.t_end``, landing exactly on every
output time and on the wall stop.  The run registers these callbacks on its
:class:`~almansi.simulation.engine.Simulation` (after the simulation's own ``remesh``),
each with its schedule (:mod:`almansi.simulation.callbacks`):

``interrupt``, ``progress`` (every attempt)
    a first Ctrl-C (SIGINT) ends the run after the current step; the progress display.
``outputs`` (output times)
    a row of ``timeseries.csv``, the shapes, the probes and, every
    ``output.fields_interval``, the ParaView fields (:mod:`almansi.io.outputs`); the output
    time counts as done in the same assignment, so that an interrupt anywhere leaves a
    record a resume can continue from.
``steady`` (output times)
    with ``time.steady_tol`` > 0, ends the run once every D and phi vary by at most that
    over ``time.steady_window`` time units (after a refined start-up).
``checkpoint`` (output times, at most every ``output.checkpoint_interval`` seconds, and
    at the first output time)
    ``checkpoint.npz`` (:mod:`almansi.simulation.checkpoint`); also written at the end, on
    a solver failure and on an interrupt.

User callbacks (``callbacks=`` of :func:`run`) come after these.  :func:`resume` continues
a run directory from its checkpoint to ``t_end`` and writes the same outputs as an
uninterrupted run: the same steps, to the last bit.  A second Ctrl-C stops at once,
keeping the last checkpoint.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import pathlib
import signal
import threading
import time as _time

import numpy as np

from almansi._version import __version__
from almansi.config import Case, case_notes, load_case
from almansi.errors import CaseError, CheckpointError, SolverFailure
from almansi.io import outputs as out
from almansi.io.oscillatory import oscillatory_summary
from almansi.io.rheology import rheology_averages
from almansi.io.rundir import CHECKPOINT, RESOLVED_CASE, RUN_LOG, RunDirectory, read_timeseries
from almansi.simulation import checkpoint as ck
from almansi.simulation.callbacks import (Callback, EveryAttempt, Moment, OutputTimes,
                                          WallTimeInterval)
from almansi.simulation.engine import Simulation, log
from almansi.simulation.progress import Notice, Progress
from almansi.simulation.setup import output_events
from almansi.simulation.steady import (STEADY_MESSAGE, SteadyWatch,  # noqa: F401 (re-exported)
                                      run_accuracy, steady_watch)
from almansi.simulation.transfer import continued_simulation, read_source, source_path


@dataclasses.dataclass
class RunBook:
    """Output bookkeeping of a run, saved in its checkpoint (keys ``run.*``)."""

    index: int = 0                # output times written = index of the next shape file
    n_fields: int = 0             # index of the next fields file
    max_area_err: float = 0.0     # largest |area error| of any particle at an output time
    events_done: int = 0          # events (output times, wall stop) completed
    wall_seconds: float = 0.0     # wall-clock time used so far (over all continuations)


class _RunLog:
    """``run.log`` of one run: a file handler on the run's log for the duration of a
    ``with`` block (the logger's level and handlers are put back afterwards)."""

    def __init__(self, path, append: bool):
        self.path, self.append = pathlib.Path(path), append

    def __enter__(self):
        self.handler = logging.FileHandler(self.path, mode="a" if self.append else "w",
                                           encoding="utf-8")
        self.handler.setFormatter(logging.Formatter("%(asctime)s %(message)s",
                                                    "%Y-%m-%d %H:%M:%S"))
        self.level = log.level
        log.addHandler(self.handler)
        if log.getEffectiveLevel() > logging.INFO:
            log.setLevel(logging.INFO)
        return self

    def __exit__(self, kind, exc, tb):
        if kind is not None and not issubclass(kind, (KeyboardInterrupt, SolverFailure)):
            log.error("stopped by %s: %s", kind.__name__, " ".join(str(exc).splitlines()))
        log.removeHandler(self.handler)
        log.setLevel(self.level)
        self.handler.close()


class _DeferredInterrupt:
    """While active, a first SIGINT only sets ``requested`` (the run stops at the end of
    the current step, in a consistent state); a second one raises KeyboardInterrupt at
    once.  Outside the main thread, or when SIGINT is ignored, nothing is changed."""

    def __enter__(self):
        self.requested = False
        self._old = None
        if threading.current_thread() is threading.main_thread():
            old = signal.getsignal(signal.SIGINT)
            if old not in (signal.SIG_IGN, None):
                self._old = old
                signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)

    def check(self, sim=None) -> None:
        """Raise KeyboardInterrupt if an interrupt was requested."""
        if self.requested:
            raise KeyboardInterrupt


def run(case: Case, rundir, quiet: bool = False, on_step=None, callbacks=None) -> dict:
    """Run a case into ``rundir`` (a :class:`~almansi.io.rundir.RunDirectory`); return the
    summary.

    Parameters
    ----------
    case : Case
    rundir : RunDirectory
    quiet : bool, optional
        No progress display.
    on_step : callable, optional
        ``on_step(sim)`` after every accepted or rejected step (a callback with the
        :class:`~almansi.simulation.callbacks.EveryAttempt` schedule).
    callbacks : dict of str to Callback, optional
        Added to the simulation after the run's own (:mod:`almansi.simulation.callbacks`),
        e.g. ``{"watch": Callback(func, TimeInterval(0.1))}``.  They must not change the
        simulation.

    Raises
    ------
    CaseError
        If ``start.from_run`` names no usable state for the case (before anything is
        written; :mod:`almansi.simulation.transfer`).
    SolverFailure
        When the method cannot continue (after writing the summary and the checkpoint).
    KeyboardInterrupt
        After an interrupt (likewise).
    """
    if case.start.from_run is not None:
        if source_path(case) == rundir.path.resolve():
            raise CaseError(f"{case.source}: start.from_run: {rundir.path}: is the run's own "
                            "directory; start from another run")
        read_source(case)                       # refused before anything is written
    rundir.write_resolved(case)
    with _RunLog(rundir.path / RUN_LOG, append=False):
        log.info("almansi %s: run of %s (%d particle(s)) to t_end = %g in %s", __version__,
                 case.source, len(case.particles), case.time.t_end, rundir.path)
        for note in case_notes(case):          # --set overrides, experimental options
            log.info("case: %s", note)
        n_nodes = case.mesh.surface_nodes * max(1.0, case.mesh.startup_refine)
        if case.start.from_run is not None:
            with Notice("building the problem on the state of start.from_run", quiet=quiet):
                sim, start = continued_simulation(case)
            log.info("start: the state of %s at t = %.6g (step %d), its stress x %s (B kept); "
                     "time from 0", start.source, start.time, start.step,
                     ", ".join(f"{f:.6g}" for f in start.factors) or "-")
        else:
            with Notice(f"meshing and building the problem ({len(case.particles)} "
                        f"particle(s), {n_nodes:g} surface nodes each)", quiet=quiet):
                sim = Simulation(case)
        if case.start.from_run is None:
            log.info("start: %s (%s)", *sim.start_shape)
        log.info("mesh: %d triangles, %d unknowns", sim.problem.mesh.n_triangles, sim.problem.n)
        return _Run(case, rundir, sim, RunBook(), quiet, resumed=False,
                    callbacks=_user_callbacks(on_step, callbacks)).loop()


def resume(path, quiet: bool = False, t_end: float | None = None, callbacks=None) -> dict:
    """Continue the run in directory ``path`` from its ``checkpoint.npz`` to ``t_end``.

    The outputs written after the checkpoint (rows of ``timeseries.csv`` and
    ``probes.csv`` after its time, later shape and field files, their ``run.pvd``
    entries) are removed first; the run then writes the same outputs an uninterrupted
    run would.  ``run.log`` is continued.

    Parameters
    ----------
    path : str or os.PathLike
        A run directory holding ``case.resolved.toml`` and ``checkpoint.npz``.
    quiet : bool, optional
        No progress output.
    t_end : float, optional
        A new end time (after the checkpoint's time): extends a run, also one that
        completed, which keeps the checkpoint of its end.  ``case.resolved.toml`` is
        rewritten with it; the continued run writes what a run to the new ``t_end``
        would have written after the checkpoint.
    callbacks : dict of str to Callback, optional
        As for :func:`run`.

    Returns
    -------
    dict
        The summary (also written to ``summary.json``).

    Raises
    ------
    CaseError
        If ``path`` is not a run directory with a usable checkpoint, or ``t_end`` is not
        after the checkpoint (one-line message naming the path).
    SolverFailure, KeyboardInterrupt
        As :func:`run`.
    """
    path = pathlib.Path(path)
    resolved, ck_file = path / RESOLVED_CASE, path / CHECKPOINT
    if not path.is_dir():
        raise CaseError(f"{path}: not a run directory (no such directory)")
    for f in (resolved, ck_file):
        if not f.is_file():
            raise CaseError(f"{path}: not a run directory to resume (no {f.name})")
    case = load_case(resolved)
    try:
        snap = ck.load(ck_file)
        book = RunBook(**ck.unpack("run", snap, like=dataclasses.asdict(RunBook())))
    except (CheckpointError, TypeError) as exc:
        raise CheckpointError(f"{ck_file}: {exc}") from None
    rundir = RunDirectory(path)
    if t_end is not None:
        case, book = _extended(case, book, snap, float(t_end), path)
        rundir.write_resolved(case)
    with _RunLog(path / RUN_LOG, append=True):
        try:
            with Notice("rebuilding the problem from the checkpoint", quiet=quiet):
                sim = Simulation.restore(case, snap)
        except CheckpointError as exc:
            raise CheckpointError(f"{ck_file}: {exc}") from None
        log.info("almansi %s: resume of %s from the checkpoint at t = %.6g (step %d)%s",
                 __version__, path, sim.state.t, sim.state.step,
                 "" if t_end is None else f", extended to t_end = {case.time.t_end:g}")
        out.truncate_outputs(path, sim.state.t, book.index, book.n_fields,
                             probes=bool(case.output.probes))
        return _Run(case, rundir, sim, book, quiet, resumed=True,
                    callbacks=_user_callbacks(None, callbacks)).loop()


def _user_callbacks(on_step, callbacks) -> dict:
    extra = dict(callbacks or {})
    if on_step is not None:
        extra["on_step"] = Callback(on_step, EveryAttempt())
    return extra


def _extended(case: Case, book: RunBook, snap: dict, t_end: float, path) -> tuple:
    """``case`` with the end time ``t_end``, and ``book`` with the events of the new
    event list that the checkpoint at time t has done (those up to t)."""
    try:
        t = ck.state_time(snap)
    except CheckpointError as exc:
        raise CheckpointError(f"{path / CHECKPOINT}: {exc}") from None
    if not math.isfinite(t_end):
        raise CaseError(f"{path}: cannot extend the run to t_end = {t_end:g}: the end time "
                        f"must be a finite number")
    if not t_end > t * (1 + 1e-12) + 1e-12:
        raise CaseError(f"{path}: cannot extend the run to t_end = {t_end:g}: its checkpoint "
                        f"is at t = {t:.6g}")
    case = dataclasses.replace(case, time=dataclasses.replace(case.time, t_end=t_end))
    events, _ = output_events(case)
    done = sum(1 for e in events if e <= t + 1e-12 * max(1.0, t))
    return case, dataclasses.replace(book, events_done=done)


class _Run:
    """The time loop of :func:`run` and :func:`resume`: from the state of ``sim`` and the
    bookkeeping ``book`` to ``t_end``, writing outputs, checkpoints and the summary."""

    def __init__(self, case: Case, rundir, sim: Simulation, book: RunBook, quiet: bool,
                 resumed: bool, callbacks: dict):
        self.case, self.rundir, self.sim, self.book = case, rundir, sim, book
        self.resumed = resumed
        self.wall0 = _time.perf_counter() - book.wall_seconds
        self.ck_path = rundir.path / CHECKPOINT
        self.progress = Progress(case.time.t_end, quiet=quiet)
        self.steady = steady_watch(case)              # time.steady_measure: range or mean
        self.last_row: dict | None = None
        self._saved_key = None                      # what the last checkpoint held
        self._extra = callbacks

    # ------------------------------------------------------------------ callbacks
    def write_outputs(self, sim: Simulation) -> None:
        """Everything written at an output time: a row of the time series, the shapes,
        the probes and (every ``output.fields_interval``) the fields; the output time
        then counts as done."""
        book, case = self.book, self.case
        row = sim.row(self.wall0)
        self.last_row = row
        self.ts.append(row)
        out.write_shapes(self.rundir, book.index, sim.stepper, sim.state)
        if self.probes is not None:
            self.probes.append(out.probe_row(sim.stepper, sim.state, case.output.probes))
        # fields at the first output time at or after each multiple of the interval
        fi = case.output.fields_interval
        n_fields = book.n_fields
        if fi > 0 and sim.state.t >= n_fields * fi * (1 - 1e-9):
            out.write_fields(self.rundir, sim.stepper, sim.state, self.pvd, n_fields)
            n_fields = int(np.floor(sim.state.t / fi * (1 + 1e-9))) + 1
        area_err = max([book.max_area_err] + [abs(row[f"p{k}_area_error"])
                                              for k in range(len(case.particles))])
        log.info("output %d: t = %.6g, step %d, dt %.3e, newton %d", book.index + 1,
                 sim.state.t, sim.state.step, row["dt"], row["newton_iterations"])
        # one assignment: an interrupt leaves either the old record or the new one
        self.book = dataclasses.replace(book, index=book.index + 1, n_fields=n_fields,
                                        max_area_err=area_err,
                                        events_done=book.events_done + 1)

    def steady_stop(self, sim: Simulation) -> None:
        """End the run at a steady state (``time.steady_tol``)."""
        if sim.startup_pending:
            # a steady state is judged on the case's own surfaces: the window starts at
            # the first output after the start-up
            self.steady.reset()
        elif self.last_row is not None and self.steady.update(self.last_row):
            c = self.case.time
            what = ("the window means of D and phi changed by at most"
                    if c.steady_measure == "mean" else "D and phi within")
            sim.request_stop(f"{STEADY_MESSAGE}{sim.state.t:.6g}: {what} "
                             f"{c.steady_tol:g} over the last {c.steady_window:g} time units")

    def output_checkpoint(self, sim: Simulation) -> None:
        if not sim.stop_message:               # a stopping run writes its end checkpoint
            self.checkpoint("output")

    def checkpoint(self, why: str) -> None:
        sim = self.sim
        key = (sim.state.step, sim.state.t, sim.rejected, sim.remeshes, self.book.events_done)
        if self._saved_key == key:
            return                                 # nothing new since the last one
        self._saved_key = key
        t0 = _time.perf_counter()
        saved = dataclasses.replace(self.book, wall_seconds=t0 - self.wall0)
        size = ck.save(self.ck_path, sim.snapshot() | ck.pack("run", dataclasses.asdict(saved)))
        log.info("checkpoint (%s) at t = %.6g, step %d: %s, %.1f MB in %.2f s", why,
                 sim.state.t, sim.state.step, self.ck_path.name, size / 1e6,
                 _time.perf_counter() - t0)

    def _install(self, interrupt) -> None:
        sim, case = self.sim, self.case
        sim.add_callback("interrupt", interrupt.check, EveryAttempt())
        sim.add_callback("progress", self.progress.update, EveryAttempt())
        sim.add_callback("outputs", self.write_outputs, OutputTimes())
        sim.add_callback("steady", self.steady_stop, OutputTimes())
        sim.add_callback("checkpoint", self.output_checkpoint,
                         WallTimeInterval(case.output.checkpoint_interval))
        for name, cb in self._extra.items():
            if name in sim.callbacks:
                raise ValueError(f"a callback named {name!r} exists already")
            sim.callbacks[name] = cb

    # ------------------------------------------------------------------ the loop
    def loop(self) -> dict:
        from almansi.io.vtk import PvdCollection
        case, sim, rundir = self.case, self.sim, self.rundir
        events, outputs = output_events(case)
        stop = case.channel.stop_time
        fi = case.output.fields_interval
        status, message = "completed", ""
        self.pvd = (PvdCollection.read if self.resumed else PvdCollection)(rundir.path / "run.pvd")
        self.progress.start(sim)
        self.probes = (rundir.timeseries(out.probe_columns(len(case.output.probes)),
                                         name=out.PROBES, append=self.resumed)
                       if case.output.probes else None)
        try:
            with _DeferredInterrupt() as interrupt, \
                    rundir.timeseries(sim.columns(), append=self.resumed) as self.ts:
                self._install(interrupt)
                try:
                    if not self.resumed and fi > 0:
                        out.write_fields(rundir, sim.stepper, sim.state, self.pvd, 0)
                        self.book = dataclasses.replace(self.book, n_fields=1)
                    for t_ev in events[self.book.events_done:]:
                        sim.advance_to(t_ev)
                        if sim.stop_message:
                            break
                        if stop is not None and abs(t_ev - stop) < 1e-12:
                            sim.restart_history()
                            log.info("walls stopped at t = %.6g", sim.state.t)
                        if t_ev in outputs:
                            sim.fire(Moment.OUTPUT)
                        else:
                            self.book = dataclasses.replace(
                                self.book, events_done=self.book.events_done + 1)
                        if sim.stop_message:
                            break
                        interrupt.check()
                    if sim.stop_message:
                        message = sim.stop_message
                        log.info("stopping: %s", message)
                except SolverFailure as exc:
                    status, message = "failed", str(exc)
                    out.save_state(rundir.path / "last_good_state.npz", sim.state, sim.dt)
                    if fi > 0:
                        out.write_fields(rundir, sim.stepper, sim.state, self.pvd,
                                         self.book.n_fields)
                    message += (f" (last good state at t = {sim.state.t:.6g} in "
                                f"last_good_state.npz)")
                    self.checkpoint("solver failure")
                except KeyboardInterrupt:
                    status = "interrupted"
                    if sim.mid_step:   # a second Ctrl-C inside a step: the state is torn
                        message = f"interrupted in a step; the last {self.ck_path.name} was kept"
                    else:
                        self.checkpoint("interrupt")
                        message = f"interrupted; {self.ck_path.name} continues the run"
                else:
                    self.checkpoint("end")
        finally:
            if self.probes is not None:
                self.probes.close()
        self.progress.close(sim)
        return self._finish(status, message)

    def _finish(self, status: str, message: str) -> dict:
        case, sim, rundir = self.case, self.sim, self.rundir
        final = sim.row(self.wall0)
        particles = [{key: final[f"p{k}_{key}"] for key in
                      ("x", "x_unwrapped", "y", "u", "v", "a", "b", "phi", "D", "area",
                       "area_error")}
                     | {"max_abs_area_error": self.book.max_area_err}
                     for k in range(len(case.particles))]
        summary = dict(almansi_version=__version__, status=status, message=message,
                       final_time=sim.state.t, steps=sim.state.step,
                       rejected_steps=sim.rejected, remeshes=sim.remeshes,
                       wall_seconds=_time.perf_counter() - self.wall0,
                       newton_iterations=sim.newton_iterations,
                       factorizations=sim.newton.total_factorizations,
                       mesh=dict(triangles=int(sim.problem.mesh.n_triangles),
                                 unknowns=int(sim.problem.n)),
                       particles=particles)
        if not case.particles:
            summary["couette_error_l2"] = final["couette_error_l2"]
        if case.channel.wall_motion == "oscillatory":
            summary["oscillatory"] = oscillatory_summary(rundir.path, case.channel)
        if case.run.accuracy is not None:        # [run] accuracy: what it reached
            summary["accuracy"] = acc = run_accuracy(case, read_timeseries(rundir.path),
                                                     message)
            log.info("accuracy: requested %g, estimated %s%s", acc["requested"],
                     "-" if acc["estimated"] is None else f"{acc['estimated']:.2g}",
                     "" if acc["reached"] else " (not reached)")
        summary["rheology"] = rheology_averages(read_timeseries(rundir.path),
                                                case.output.rheology_from)
        rundir.write_summary(summary)
        log.info("status %s at t = %.6g: %d steps, %d rejected, %d remeshes, %.1f s%s",
                 status, sim.state.t, sim.state.step, sim.rejected, sim.remeshes,
                 summary["wall_seconds"], f"; {message}" if message else "")
        if status == "interrupted":
            raise KeyboardInterrupt
        if case.output.plots:
            from almansi.io.plots import plot_run, plot_snapshot
            plot_run(rundir.path, case)
            plot_snapshot(rundir.path / "plots" / "snapshot.png", sim.stepper, sim.state)
        if status == "failed":
            raise SolverFailure(message)
        return summary
