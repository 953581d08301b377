"""One point of a sweep: its run, started from t = 0 (from rest, or with continuation
from a neighbour's final state, ``start.from_run``) or continued from the checkpoint an
earlier attempt left, and what it reports to the sweep.

This is what a dask worker runs (:func:`run_point`); :func:`earlier_run` tells a
completed run of the point's case, an unfinished one (its process was killed, ran out
of memory or was interrupted: it is resumed) and anything else (the point starts from
t = 0) apart.  Where a point started from (``[start]``) does not make it another case
for either: a completed point counts, and an unfinished one is resumed, however it
started.
"""
from __future__ import annotations

import dataclasses
import json
import pathlib
import time

from almansi.config import Case, CaseError, load_case
from almansi.errors import SolverFailure
from almansi.config.schema import StartConfig
from almansi.io.rundir import CHECKPOINT, RESOLVED_CASE, SUMMARY
from almansi.simulation.transfer import read_source


def run_point(case: Case, out, retry_on: tuple = ()) -> dict:
    """Run one point (in a worker, or in this process) and report how it ended.

    When ``out`` holds an unfinished run of the same case (:func:`earlier_run`), the run
    continues from its ``checkpoint.npz`` with :func:`almansi.simulation.resume`
    (bit for bit what an uninterrupted run writes); if that checkpoint cannot be used, or
    there is none, the run starts again from t = 0.

    A case with ``start.from_run`` (continuation) whose source cannot be used any more
    (its checkpoint is gone) starts from rest instead, and its message says so.

    Parameters
    ----------
    case : Case
    out : str or os.PathLike
        Its run directory (reused if it exists).
    retry_on : tuple of exception types, optional
        Exceptions that are raised instead of reported (dask retries the point on them).

    Returns
    -------
    dict
        ``status`` ("completed", "failed": numerical failure, "invalid": the run directory
        or case was refused, "error": anything else), ``summary`` (path of summary.json,
        or None), ``message``, ``wall_seconds`` (of this attempt), ``resumed``
        (whether the run continued from a checkpoint) and ``start`` (the run directory
        whose state it started from, ``start.from_run``, or None: from rest).
    """
    from almansi.io.rundir import RunDirectory
    from almansi.simulation.loop import resume, run

    out = pathlib.Path(out)
    t0 = time.perf_counter()
    status, message, resumed = "completed", "", False
    try:
        if case.start.from_run is not None and earlier_run(out, case) != "unfinished":
            try:
                read_source(case)
            except CaseError as exc:   # the neighbour's state is gone: a cold start
                message = f"not continued ({exc}); started from rest. "
                case = cold(case)
        if earlier_run(out, case) == "unfinished":
            resumed = True
            try:
                resume(out, quiet=True)
            except CaseError as exc:  # an unusable checkpoint: start again from t = 0
                resumed, message = False, f"not resumed ({exc}); started again. "
                run(case, RunDirectory.create(out, force=True), quiet=True)
        else:
            run(case, RunDirectory.create(out, force=True), quiet=True)
    except retry_on:
        raise
    except CaseError as exc:
        status, message = "invalid", message + str(exc)
    except Exception as exc:  # reported, so that the other points go on
        if isinstance(exc, SolverFailure):
            status, message = "failed", message + str(exc)
        else:
            status, message = "error", message + f"{type(exc).__name__}: {exc}"
    summary = out / SUMMARY
    return dict(status=status, summary=str(summary) if summary.is_file() else None,
                message=" ".join(message.split()), resumed=resumed,
                start=case.start.from_run, wall_seconds=time.perf_counter() - t0)


def earlier_run(path, case: Case) -> str | None:
    """What an earlier attempt left in a point's run directory.

    Parameters
    ----------
    path : str or os.PathLike
        The point's run directory.
    case : Case
        The point's case.

    Returns
    -------
    str or None
        "completed": a run of ``case`` (its ``case.resolved.toml`` equals ``case`` but
        for ``[start]``) whose
        ``summary.json`` says "completed"; "unfinished": a run of ``case`` with a
        ``checkpoint.npz`` and no summary (its process died) or one with another status
        (interrupted, failed); None otherwise (nothing, another case, or no checkpoint).
    """
    path = pathlib.Path(path)
    try:
        if cold(load_case(path / RESOLVED_CASE)) != cold(case):
            return None
    except (OSError, ValueError, CaseError):
        return None
    try:
        status = json.loads((path / SUMMARY).read_text(encoding="utf-8")).get("status")
    except (OSError, ValueError, AttributeError):
        status = None              # no summary: the run did not get to its end
    if status == "completed":
        return "completed"
    return "unfinished" if (path / CHECKPOINT).is_file() else None


def cold(case: Case) -> Case:
    """``case`` started from rest (without its ``[start]``)."""
    return dataclasses.replace(case, start=StartConfig())
