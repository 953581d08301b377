"""Parameter sweeps: one base case, lists of values for some of its keys, one run per point.

A sweep file (``sweep.toml``)::

    base = "case.toml"          # the base case, relative to the sweep file
    mode = "product"            # product (every combination, default) | zip (i-th with i-th)
    directory = "sweep"         # output root, relative to the sweep file (default "sweep")
    continuation = false        # true: start points from their neighbour's final state

    [parameters]                # dotted keys as for --set, each a list of values
    "flow.Ca" = [0.02, 0.05, 0.1]
    "particles.0.diameter" = [1.0, 1.2]

Each point runs in its own run directory under ``directory``, named by its parameters
(``flow.Ca=0.05`` or ``flow.Ca=0.05,flow.Re=0.5``).  The whole sweep is validated before
anything runs: every point's case is built from the base case with the override
machinery of :mod:`almansi.config`, so an unknown key or an impossible value is a
:class:`~almansi.errors.CaseError` naming the sweep file and the key.

A point whose run directory holds a ``summary.json`` with status "completed" of the same
case is skipped when the sweep is run again.  One that holds an unfinished run of the
same case (its ``case.resolved.toml`` equal to the point's case, a ``checkpoint.npz``, and
no summary, or one with another status: its process was killed, ran out of memory or
was interrupted) continues from the checkpoint with :func:`almansi.simulation.resume`,
to the same results as an uninterrupted run.  Any other point runs from t = 0, replacing
what an earlier attempt left; ``force`` runs every point from t = 0.  A point that fails
is reported and the others go on.  At the end ``sweep.csv`` (one row per point: the
parameters, status, the final D, phi and area error of each particle, the rheology of
the summary, wall seconds; :mod:`almansi.simulation.sweep_table`) and ``sweep.png`` (D,
phi and, where the points have them, the effective viscosity and N1 against the swept
parameter) are written into ``directory``.

Continuation (``continuation = true``; off by default, and every point then starts
from rest): the points must differ in one numeric key (any others have one value); they
are ordered along it, the smallest value starts from rest, and each point after it
starts (``start.from_run``, :mod:`almansi.simulation.transfer`: time from 0, the solid's
B kept, its stress rescaled by Ca_old / Ca_new) from the final state of the nearest
completed point below it: its neighbour, or, if that one failed, the one before it (or
from rest when none did).  One chain, upwards: a state carries the error its start-up
made in the solid's memory (docs/notes/2026-12-16-memory-error.md), and carried down
to a smaller Ca that error is a larger part of D; continued downwards the Fig. 9 points
below Ca = 0.2 took longer than from rest and did not all settle
(docs/notes/2026-12-18-sweep-continuation.md).  A point waits for the state it starts
from, so one point runs at a time.  Every link is checked when the sweep is read (the keys of
:func:`~almansi.simulation.transfer.check_compatible`: a sweep of the mesh resolution,
the channel or the particles cannot be continued).  Each point still stops at its own
steady state (``time.steady_tol``), which is what makes continuation pay: a point that
starts near its steady state reaches it in fewer steps.  A point completed earlier
counts, however it started (``force`` to run it again), and a continued point resumes
from its own checkpoint like any other.

The points run on dask.distributed: a :class:`distributed.LocalCluster` with one
single-threaded worker process per core, or an existing scheduler.  They are started in
the order the sweep lists them (``mode = "product"``: the last key varies fastest), so a
sweep whose points differ much in cost should list the slowest first: the workers then
finish close together instead of the slowest point running alone at the end.  The
workers must see the same file system (they write the run directories).  A point whose
worker dies is run again by the scheduler on a live worker (up to
:data:`WORKER_DEATHS` deaths on the local cluster), and one that runs out of memory is
retried :data:`RETRIES` times; either way the new attempt resumes from the point's
checkpoint, so what is lost is the time since the last one
(``output.checkpoint_interval``).  Without dask the points run one after another in
this process.  With continuation a point is handed to dask once the point it starts
from has finished.
"""
from __future__ import annotations

import copy
import dataclasses
import importlib
import itertools
import os
import pathlib
import re
import sys

from almansi.config import (CASE_FILE, Case, CaseError, apply_overrides, case_from_dict,
                            describe_value, input_file, load_case, read_toml, toml_value,
                            unknown_message)
from almansi.config.registry import SWEEP_MODES
from almansi.config.schema import StartConfig
from almansi.io.rundir import CHECKPOINT, SUMMARY, RunDirError
from almansi.simulation.sweep_dask import (RETRIES, RETRY_ON, WORKER_DEATHS,  # noqa: F401
                                          _client, _run_on_dask)
from almansi.simulation.sweep_point import earlier_run, run_point
from almansi.simulation.sweep_table import (PARTICLE_COLUMNS, RHEOLOGY_KEYS,  # noqa: F401
                                            SWEEP_CSV, write_csv)

#: File name looked for when a sweep path is a directory.
SWEEP_FILE = "sweep.toml"
SWEEP_PNG = "sweep.png"
MODES = SWEEP_MODES
_KEYS = ("base", "mode", "directory", "parameters", "continuation")
#: longest run directory name made from parameters (longer ones are shortened)
_MAX_NAME = 120


@dataclasses.dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: its parameter values, case and run directory."""

    index: int
    values: tuple[tuple[str, object], ...]
    name: str
    path: pathlib.Path
    case: Case

    @property
    def overrides(self) -> tuple[str, ...]:
        """The point's values as ``--set`` items."""
        return tuple(f"{k}={toml_value(v)}" for k, v in self.values)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A validated sweep file."""

    source: str
    base: pathlib.Path
    mode: str
    parameters: tuple[tuple[str, tuple], ...]
    directory: pathlib.Path
    points: tuple[SweepPoint, ...]
    #: with continuation, the point each point starts from (None: from rest), by index;
    #: empty without continuation
    sources: tuple[int | None, ...] = ()

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept keys, in file order."""
        return tuple(k for k, _ in self.parameters)

    @property
    def continuation(self) -> bool:
        return bool(self.sources)


# ----------------------------------------------------------------------------- reading

def load_sweep(path) -> Sweep:
    """Read and validate a sweep file, with the case of every point.

    Parameters
    ----------
    path : str or os.PathLike
        A ``sweep.toml`` file, or a directory holding one.

    Returns
    -------
    Sweep

    Raises
    ------
    CaseError
        On the first problem, with a one-line message naming the file and the key.
    """
    file = input_file(path, SWEEP_FILE, "sweep")
    src = str(file)
    data = read_toml(file, src)
    folder = pathlib.Path(os.path.abspath(file)).parent
    for key in data:
        if key not in _KEYS:
            raise CaseError(f"{src}: {key}: " + unknown_message("key", key, _KEYS))

    if "base" not in data:
        raise CaseError(f"{src}: base: missing (the base case file, relative to the sweep file)")
    base = _string(data["base"], src, "base")
    base_path = folder / base
    base_file = base_path / CASE_FILE if base_path.is_dir() else base_path
    if not base_file.is_file():
        raise CaseError(f"{src}: base: no such case file {str(base_file)!r}")
    load_case(base_file)  # the base case itself must be valid (errors name its file)
    base_data = read_toml(base_file)

    mode = _string(data.get("mode", "product"), src, "mode")
    if mode not in MODES:
        raise CaseError(f"{src}: mode: " + unknown_message("mode", mode, MODES))
    directory = folder / _string(data.get("directory", "sweep"), src, "directory")
    if directory.exists() and not directory.is_dir():
        raise CaseError(f"{src}: directory: {str(directory)!r} exists and is not a directory")

    if "parameters" not in data:
        raise CaseError(f"{src}: parameters: missing (a table of dotted keys, as for --set, "
                        "each a list of values)")
    if not isinstance(data["parameters"], dict):
        raise CaseError(f"{src}: parameters: must be a table [parameters], "
                        f"got {describe_value(data['parameters'])}")
    params = _flatten(data["parameters"])
    if not params:
        raise CaseError(f"{src}: parameters: no parameters to sweep")
    for key, values in params:
        where = f"{src}: parameters.{key}"
        if len(key.split(".")) < 2:
            raise CaseError(f"{where}: not a dotted key section.key (such as \"flow.Ca\")")
        if not isinstance(values, list):
            raise CaseError(f"{where}: expected an array of values, got {describe_value(values)}")
        if not values:
            raise CaseError(f"{where}: empty list (give at least one value)")
        for i, v in enumerate(values):
            if isinstance(v, dict) or (isinstance(v, list) and any(isinstance(x, dict) for x in v)):
                raise CaseError(f"{where}: value {i}: a table cannot be a parameter value")
    if mode == "zip":
        n0 = len(params[0][1])
        for key, values in params[1:]:
            if len(values) != n0:
                raise CaseError(f"{src}: parameters.{key}: zip mode needs lists of equal length "
                                f"({params[0][0]} has {n0} values, {key} has {len(values)})")
        combos = list(zip(*(v for _, v in params)))
    else:
        combos = list(itertools.product(*(v for _, v in params)))

    keys = [k for k, _ in params]
    points, names = [], {}
    for i, combo in enumerate(combos):
        values = tuple(zip(keys, combo))
        name = point_name(values, i)
        if name in names:
            raise CaseError(f"{src}: parameters: points {names[name]} and {i} have the same "
                            f"values ({name}); remove the repeated value")
        names[name] = i
        overrides = [f"{k}={toml_value(v)}" for k, v in values]
        d = apply_overrides(copy.deepcopy(base_data), overrides, source=src)
        case = case_from_dict(d, source=src, base_dir=base_file.parent,
                              overrides=overrides)
        points.append(SweepPoint(i, values, name, directory / name, case))
    continuation = data.get("continuation", False)
    if not isinstance(continuation, bool):
        raise CaseError(f"{src}: continuation: expected true or false, got "
                        f"{describe_value(continuation)}")
    sources = continuation_sources(points, src) if continuation else ()
    return Sweep(src, base_file, mode, tuple((k, tuple(v)) for k, v in params), directory,
                 tuple(points), sources)


def continuation_sources(points, src: str = "<sweep>") -> tuple[int | None, ...]:
    """The point each point of a continued sweep starts from (None: from rest).

    The points are ordered along the one key in which they differ; the smallest value
    starts from rest, and each other point from its neighbour below (module docstring).

    Raises
    ------
    CaseError
        If the points differ in more than one key, or in a key that is not a number, or
        a link joins two cases whose states do not carry over
        (:func:`almansi.simulation.transfer.check_compatible`).
    """
    n = len(points)
    keys = [k for k, _ in points[0].values] if points else []
    varying = [k for j, k in enumerate(keys)
               if len({toml_value(p.values[j][1]) for p in points}) > 1]
    if len(varying) > 1:
        raise CaseError(f"{src}: continuation: the points differ in {', '.join(varying)}; "
                        "continuation orders the points along one key (give the others "
                        "one value each, or run one sweep per value of them)")
    if not varying:
        return (None,) * n
    j = keys.index(varying[0])
    value = [p.values[j][1] for p in points]
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise CaseError(f"{src}: continuation: {varying[0]} is not a number in every point; "
                        "continuation orders the points along a numeric key")
    order = sorted(range(n), key=lambda i: value[i])
    sources: list[int | None] = [None] * n
    for below, i in zip(order, order[1:]):     # one chain, up from the smallest value
        sources[i] = below
    from almansi.simulation.transfer import check_compatible
    for i, s in enumerate(sources):
        if s is not None:
            check_compatible(points[s].case, points[i].case,
                             f"{src}: continuation: point {points[i].name} from "
                             f"{points[s].name}")
    return tuple(sources)


def _string(value, src: str, key: str) -> str:
    if not isinstance(value, str):
        raise CaseError(f"{src}: {key}: expected a string, got {describe_value(value)}")
    if not value:
        raise CaseError(f"{src}: {key}: must not be empty")
    return value


def _flatten(table: dict, prefix: str = "") -> list[tuple[str, object]]:
    """``{"flow": {"Ca": [...]}}`` and ``{"flow.Ca": [...]}`` alike -> ``[("flow.Ca", [...])]``."""
    out = []
    for k, v in table.items():
        if isinstance(v, dict):
            out += _flatten(v, f"{prefix}{k}.")
        else:
            out.append((prefix + k, v))
    return out


def _value_text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "_".join(_value_text(x) for x in v)
    return str(v)


def point_name(values, index: int = 0) -> str:
    """A file-system-safe run directory name for a point: ``flow.Ca=0.05,flow.Re=0.5``.

    Parameters
    ----------
    values : sequence of (str, object)
        Key and value of every swept parameter.
    index : int, optional
        The point's number, used only to shorten a name that would be too long.

    Returns
    -------
    str
    """
    name = ",".join(f"{k}={_value_text(v)}" for k, v in values)
    name = re.sub(r"[^A-Za-z0-9._=,+-]", "_", name)
    if len(name) > _MAX_NAME:
        name = f"{name[:_MAX_NAME - 12]}...point{index:04d}"
    return name


# ----------------------------------------------------------------------------- running

def completed_earlier(point: SweepPoint) -> bool:
    """Whether the point's run directory holds a completed run of the same case."""
    return earlier_run(point.path, point.case) == "completed"


def run_sweep(sweep: Sweep, scheduler: str | None = None, workers: int | None = None,
              force: bool = False, serial: bool = False, quiet: bool = False) -> list[dict]:
    """Run every point of a sweep that is not done yet; write sweep.csv and sweep.png.

    Parameters
    ----------
    sweep : Sweep
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://HOST:PORT``); default: start a
        :class:`distributed.LocalCluster`.
    workers : int, optional
        Worker processes of the local cluster (default: one per core).
    force : bool, optional
        Run the points that completed earlier too.
    serial : bool, optional
        Run the points one after another in this process, without dask.
    quiet : bool, optional
        No progress lines on stderr.

    Returns
    -------
    list of dict
        One per point, in order: ``name``, ``values``, ``status``, ``skipped``,
        ``message``, ``wall_seconds``, ``summary`` and, for a point that ran, ``start``
        (the run directory whose state it started from, or None: from rest).

    Raises
    ------
    CaseError
        If the output directory cannot be created, or a scheduler was named but dask is
        not installed or the scheduler cannot be reached.
    """
    say = (lambda msg: None) if quiet else (
        lambda msg: print(f"almansi: sweep: {msg}", file=sys.stderr, flush=True))
    client_factory = None
    if not serial:
        try:
            importlib.import_module("distributed")
        except ImportError:
            if scheduler:
                raise CaseError("--scheduler: dask.distributed is not installed "
                                "(pip install 'almansi[sweep]')") from None
            print("almansi: sweep: dask.distributed is not installed; running the points one "
                  "after another in this process (pip install 'almansi[sweep]')",
                  file=sys.stderr, flush=True)
            serial = True
        else:
            client_factory = lambda: _client(scheduler, workers)

    todo, results = [], {}
    for p in sweep.points:
        if not force and completed_earlier(p):
            results[p.index] = dict(status="completed", skipped=True, message="",
                                    summary=str(p.path / SUMMARY), wall_seconds=None,
                                    resumed=False)
            say(f"{p.name}: skipped (completed earlier)")
        else:
            todo.append(p)
    try:
        sweep.directory.mkdir(parents=True, exist_ok=True)
        if force:
            # without a checkpoint the first attempt starts from t = 0; an attempt after a
            # worker died resumes from the checkpoint the first one wrote
            for p in todo:
                (p.path / CHECKPOINT).unlink(missing_ok=True)
    except OSError as exc:
        raise RunDirError(f"{sweep.source}: directory: cannot create {str(sweep.directory)!r}: "
                          f"{exc.strerror or exc}") from None

    plan = _Plan(sweep, todo, results)

    def done(p, res):
        res = dict(res, skipped=False)
        results[p.index] = res
        extra = f": {res['message']}" if res["message"] else ""
        how = "resumed from its checkpoint, " if res.get("resumed") else ""
        if res.get("start"):
            how += f"continued from {pathlib.Path(res['start']).name}, "
        say(f"[{len(results)}/{len(sweep.points)}] {p.name}: {res['status']} "
            f"({how}{res['wall_seconds']:.1f} s){extra}")
        return plan.finish(p, res)

    if todo:
        if serial:
            ready = plan.release()
            while ready:
                p, case = ready.pop(0)
                ready += done(p, run_point(case, p.path))
        else:
            _run_on_dask(client_factory, plan, done, say)
    rows = [dict(results[p.index], name=p.name, values=p.values) for p in sweep.points]
    write_csv(sweep, rows)
    try:
        from almansi.io.plots import plot_sweep
        png = sweep.directory / SWEEP_PNG
        if plot_sweep(sweep.directory / SWEEP_CSV, png) is None:
            png.unlink(missing_ok=True)  # an older figure would not match sweep.csv
            say("no sweep.png: no numeric parameter or no completed point to draw")
    except ImportError as exc:  # pragma: no cover - matplotlib is a dependency
        say(f"no sweep.png: {exc}")
    return rows


class _Plan:
    """Which points may start, and from what: every point at once without continuation;
    with it, a point once the point it starts from (``Sweep.sources``) has finished or
    was completed earlier, with ``start.from_run`` the state of the nearest completed
    point along its chain (none: from rest)."""

    def __init__(self, sweep: Sweep, todo, results: dict):
        self.sweep = sweep
        self.waiting = [p.index for p in todo]       # in the listed order
        #: by index: the run directory whose state a point's successor starts from
        self.state = {i: sweep.points[i].path for i in results}

    def source(self, i: int):
        return self.sweep.sources[i] if self.sweep.continuation else None

    def release(self) -> list[tuple[SweepPoint, Case]]:
        """The waiting points that may start now, with their cases."""
        out, still = [], []
        for i in self.waiting:
            s = self.source(i)
            if s is not None and s not in self.state:
                still.append(i)
                continue
            p = self.sweep.points[i]
            path = None if s is None else self.state[s]
            case = p.case if path is None else dataclasses.replace(
                p.case, start=StartConfig(from_run=str(path)))
            out.append((p, case))
        self.waiting = still
        return out

    def finish(self, p: SweepPoint, res: dict) -> list[tuple[SweepPoint, Case]]:
        """Record how point ``p`` ended; the points that may start now."""
        s = self.source(p.index)
        self.state[p.index] = p.path if res["status"] == "completed" else \
            (None if s is None else self.state.get(s))
        return self.release()
