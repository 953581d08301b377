"""Every exception almansi raises, in one module that imports nothing heavy.

Two families: input errors (:class:`CaseError` and its children: the message is a single
line naming the file and the key, the command exits with status 2) and numerical failures
(:class:`SolverFailure`: the run stops with its last good state saved, exit status 3).
The others are raised and caught inside the solver.
"""
from __future__ import annotations

import difflib


class CaseError(Exception):
    """An invalid or unreadable case; the message is a single line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).splitlines()))


class CheckpointError(CaseError):
    """A checkpoint that cannot be read or does not fit the case; one-line message."""


class RunDirError(CaseError):
    """A run directory that cannot be created, reused or written; one-line message."""


class UnknownName(KeyError):
    """A name that no entry of a registry carries; the message lists the valid names."""

    def __init__(self, kind: str, name: str, valid: list[str]):
        self.kind, self.name, self.valid = kind, name, valid
        close = difflib.get_close_matches(name, valid, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        super().__init__(f"unknown {kind} '{name}' (valid: {', '.join(valid)}){hint}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class SolverFailure(RuntimeError):
    """The numerical method could not continue (the last good state is kept)."""


class LinearSolverError(RuntimeError):
    """A linear solve failed: singular matrix, unavailable backend, bad input."""


class NewtonFailure(RuntimeError):
    """Newton did not converge in the allowed iterations."""


class StepRejected(RuntimeError):
    """The step could not be taken at this size (state unchanged)."""


class MeshError(ValueError):
    """A geometry that cannot be meshed as asked (a particle across a wall or the
    periodic cut, no room for any periodic cut, a surface whose edges the mesher could
    not keep); at a remesh it stops the run as a :class:`SolverFailure` (after one more
    try with every surface redistributed, :func:`almansi.simulation.remeshing.remesh_now`)."""
