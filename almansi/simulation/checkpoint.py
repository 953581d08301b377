"""Checkpoints: everything a run needs to continue exactly where it stopped.

:func:`snapshot` turns a :class:`~almansi.simulation.engine.Simulation` into a flat dict of
numpy arrays, :func:`save` writes such a dict atomically as one ``.npz`` of plain arrays
(no pickled objects), :func:`load` reads it back, and
:meth:`Simulation.restore <almansi.simulation.engine.Simulation.restore>` builds from it
and the case a Simulation that continues exactly as the original would have.  The keys:

``mesh.*``
    the mesh of the current problem (it changes at every remesh): reference vertices,
    triangles, regions, surface loops (concatenated, with their lengths), ``L``, ``H``,
    ``x0`` and, when the periodic cut winds, ``cut`` (its polyline, :mod:`almansi.geometry.cut`;
    absent for the straight cut).  The problem is rebuilt with :func:`~almansi.simulation.setup.build_problem` on
    :func:`~almansi.geometry.mesh.build_mesh` of these arrays.
``history.<i>.<field>``, ``state.*``
    the time levels of ``sim.history`` (oldest first), field by field; a field that is
    None is left out.  ``state.index`` says which level is ``sim.state`` (-1: none, and
    then ``state.<field>`` holds it).
``attr.<name>``
    every attribute named in ``Simulation.CHECKPOINT_ATTRS`` (numbers, lists, arrays;
    None is left out).  A new attribute of the simulation is checkpointed by adding its
    name there; on restore it gets the type of the value a fresh Simulation has
    (list, tuple, int, float, bool or array).
``last_info.<field>``, ``newton.total_factorizations``
    statistics of the last step and of the Newton solver.
``newton.matrix``, ``motion.vertices``
    the reusable solver state: the values of the Jacobian whose factorization the
    modified Newton solver keeps for the next step, and the geometry on which the
    mesh-motion operator was last factored.  Both are refactored on restore, so the
    continued run sees the same operators as an uninterrupted one and takes the same
    steps bit for bit.  (Without them the first Newton iteration after a restart would use
    a fresh Jacobian: the iterates, and through the adaptive step size the steps, would
    differ at the level of the Newton tolerance.)

Callers may add their own keys under other prefixes with :func:`pack` and read them back
with :func:`unpack` (:func:`almansi.simulation.loop.run` keeps its output bookkeeping under
``run.``).
"""
from __future__ import annotations

import dataclasses
import io

import numpy as np

from almansi.io.atomic import atomic_write_bytes
from almansi.geometry.mesh import build_mesh
from almansi.stepping.stepper import State, StepInfo
from almansi.errors import CheckpointError

#: Version of the key layout; :func:`read_snapshot` refuses other versions.
FORMAT = 1


# ----------------------------------------------------------------------------- values

def _array(value, key: str) -> np.ndarray:
    a = np.asarray(value)
    if a.dtype == object:
        raise TypeError(f"checkpoint value {key!r} of type {type(value).__name__} is not "
                        "a number, string or array of them")
    return a


def _value(a: np.ndarray, like=None):
    """A stored array as the type of ``like`` (a fresh object's value), else a Python
    scalar for a 0-d array and a copy of the array otherwise."""
    if isinstance(like, list):
        return a.tolist()
    if isinstance(like, tuple):
        return tuple(a.tolist())
    if isinstance(like, (bool, np.bool_)):
        return bool(a)
    if isinstance(like, int):
        return int(a)
    if isinstance(like, float):
        return float(a)
    if isinstance(like, np.ndarray):
        return np.array(a, dtype=like.dtype, copy=True)
    return a.item() if a.ndim == 0 else np.array(a, copy=True)


def pack(prefix: str, values: dict) -> dict[str, np.ndarray]:
    """``{prefix.name: array}`` for the non-None items of ``values``."""
    return {f"{prefix}.{k}": _array(v, f"{prefix}.{k}") for k, v in values.items()
            if v is not None}


def unpack(prefix: str, snap: dict, like: dict | None = None) -> dict:
    """The items stored by :func:`pack` under ``prefix`` (types as in ``like``)."""
    like = {} if like is None else like
    head = prefix + "."
    return {k[len(head):]: _value(a, like.get(k[len(head):])) for k, a in snap.items()
            if k.startswith(head) and "." not in k[len(head):]}


def _pack_state(prefix: str, st: State) -> dict:
    return pack(prefix, {f.name: getattr(st, f.name) for f in dataclasses.fields(State)})


def _unpack_state(prefix: str, snap: dict) -> State:
    fields = unpack(prefix, snap)
    fields.pop("index", None)
    return State(**fields)


def state_time(snap: dict) -> float:
    """The time of the current state a snapshot holds (without restoring it).

    Raises
    ------
    CheckpointError
        If the snapshot has no current state."""
    try:
        index = int(snap["state.index"])
        return float(snap["state.t" if index < 0 else f"history.{index}.t"])
    except (KeyError, TypeError, ValueError):
        raise CheckpointError("incomplete checkpoint (no state time)") from None


# ----------------------------------------------------------------------------- snapshot

def snapshot(sim) -> dict[str, np.ndarray]:
    """Everything needed to continue ``sim`` exactly, as named numpy arrays.

    Parameters
    ----------
    sim : Simulation
        Between two steps (not in the middle of one).

    Returns
    -------
    dict of str to numpy.ndarray
        Arrays may be shared with ``sim``; they are not modified by either.
    """
    from almansi._version import __version__

    if sim.mid_step:
        raise CheckpointError("cannot checkpoint in the middle of a step")
    mesh = sim.problem.mesh
    snap = {"format": np.asarray(FORMAT), "almansi_version": np.asarray(__version__)}
    snap |= pack("mesh", dict(vertices=mesh.vertices, triangles=mesh.triangles,
                              region=mesh.region,
                              surfaces=(np.concatenate(mesh.surfaces) if mesh.surfaces
                                        else np.zeros(0, np.int64)),
                              surface_sizes=np.array([s.size for s in mesh.surfaces], np.int64),
                              L=mesh.L, H=mesh.H, x0=mesh.x0, cut=mesh.cut))
    history = list(sim.history)
    snap["history.n"] = np.asarray(len(history))
    snap["history.maxlen"] = np.asarray(-1 if sim.history.maxlen is None else sim.history.maxlen)
    for i, st in enumerate(history):
        snap |= _pack_state(f"history.{i}", st)
    index = next((i for i, st in enumerate(history) if st is sim.state), -1)
    snap["state.index"] = np.asarray(index)
    if index < 0:
        snap |= _pack_state("state", sim.state)
    snap |= pack("attr", {name: getattr(sim, name) for name in type(sim).CHECKPOINT_ATTRS})
    if sim.last_info is not None:
        snap |= pack("last_info", dataclasses.asdict(sim.last_info))
    newton = sim.newton
    snap["newton.total_factorizations"] = np.asarray(newton.total_factorizations)
    A = newton.stored_matrix(id(sim.problem.pattern))
    if A is not None and A.nnz == sim.problem.pattern.nnz:
        snap["newton.matrix"] = A.data
    motion = sim.stepper.motion
    if motion is not None and motion.ready:
        snap["motion.vertices"] = motion.factored_vertices
    return snap


@dataclasses.dataclass
class SnapshotParts:
    """The pieces of a snapshot that :meth:`Simulation.restore` rebuilds a simulation from."""

    mesh: dict                      # vertices, triangles, region, L, H, x0 (and cut, the
                                    # polyline of a winding periodic cut, when there is one)
    surfaces: list                  # surface loops of the mesh
    history: list                   # time levels, oldest first
    maxlen: int | None              # of the history deque
    index: int                      # which level is the current state (-1: ``state``)
    state: State | None             # the current state when it is not a level
    last_info: dict                 # fields of the last StepInfo ({} : none)
    motion_vertices: np.ndarray | None    # where the mesh-motion operator was factored
    matrix: np.ndarray | None       # CSR data of the Jacobian the Newton solver keeps
    total_factorizations: int


def read_snapshot(snap: dict) -> SnapshotParts:
    """Check the format of ``snap`` and read its pieces (the ``attr.*`` keys are read by
    the caller, which knows their types).

    Raises
    ------
    CheckpointError
        If ``snap`` is not a checkpoint of this layout, or a key is missing or invalid.
    """
    try:
        fmt = int(snap["format"])
    except (KeyError, TypeError, ValueError):
        raise CheckpointError("not an almansi checkpoint (no format key)") from None
    if fmt != FORMAT:
        raise CheckpointError(f"checkpoint format {fmt} is not supported (this almansi "
                              f"reads format {FORMAT})")
    try:
        m = unpack("mesh", snap)
        cuts = np.cumsum(m["surface_sizes"])[:-1]
        surfaces = np.split(m["surfaces"], cuts) if m["surface_sizes"].size else []
        maxlen = int(snap["history.maxlen"])
        index = int(snap["state.index"])
        return SnapshotParts(
            mesh=m, surfaces=surfaces,
            history=[_unpack_state(f"history.{i}", snap) for i in range(int(snap["history.n"]))],
            maxlen=None if maxlen < 0 else maxlen, index=index,
            state=_unpack_state("state", snap) if index < 0 else None,
            last_info=unpack("last_info", snap),
            motion_vertices=(np.array(snap["motion.vertices"]) if "motion.vertices" in snap
                             else None),
            matrix=(np.array(snap["newton.matrix"], dtype=np.float64) if "newton.matrix" in snap
                    else None),
            total_factorizations=int(snap["newton.total_factorizations"]))
    except KeyError as exc:
        raise CheckpointError(f"incomplete checkpoint: no {exc.args[0]!r}") from None
    except TypeError as exc:
        raise CheckpointError(f"invalid checkpoint: {exc}") from None


# ----------------------------------------------------------------------------- files

def save(path, snap: dict) -> int:
    """Write ``snap`` to ``path`` as ``.npz`` atomically (temporary file, then rename);
    return the number of bytes written."""
    buf = io.BytesIO()
    np.savez(buf, **snap)
    data = buf.getvalue()
    atomic_write_bytes(path, data)
    return len(data)


def load(path) -> dict[str, np.ndarray]:
    """Read a checkpoint written by :func:`save`.

    Raises
    ------
    CheckpointError
        If the file cannot be read as ``.npz``.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"cannot read checkpoint: {exc}") from None
