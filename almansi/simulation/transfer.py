"""A run that starts from another run's state (``start.from_run``): continuation.

The state of the solid is its left Cauchy-Green tensor B, which the stress unknowns
stand for through the law (:mod:`almansi.physics.constitutive`):

    almansi      B^-1 = I - Ca tau
    neo_hookean  B    = I + Ca tau

so ``Ca tau`` is the deformation and ``tau`` alone is not.  The same B is a valid state
of a stiffer or softer particle: a case with another capillary number starts from the
source's B when its stress is

    tau_new = tau_old Ca_old / Ca_new          (particle by particle)

which keeps B, and with it det B = 1 of the constrained trace, exactly (up to rounding).

What carries over from the source's ``checkpoint.npz``: its current mesh (built on the
current vertices, so the new run's mesh is made at its start), velocity, pressure and the
rescaled stress, each particle's initial area (the reference of the area error) and its
periodic wraps.  What does not: the time, which starts again at 0 with the first step
``time.dt`` of the case and a first-order first step, as from rest (``t_end``, output
times and wall motion are the new case's, counted from the start); the older time
levels, the step size, the counters and the solver state; the case's
``channel.initial_flow`` and particle centers (the state says where the particles are);
the wall velocity, which is the case's at t = 0 (an impulsive change if it differs).  A
refined start-up (``mesh.startup_refine``) does not happen: there is no start-up.

Refused with a :class:`~almansi.errors.CaseError` naming ``start.from_run``: a source that
is not a run directory with a usable checkpoint, and one whose state the case cannot use
(:func:`check_compatible`): another channel (H, L), particle count or diameters,
constitutive law or mesh resolution (the ``[mesh]`` keys of :data:`MESH_KEYS`), or a
source still in its refined start-up.  Another Re, Ca, wall speed, wall motion, time
control, tolerance or solver setting only changes the operator and is accepted.
"""
from __future__ import annotations

import dataclasses
import pathlib
from collections import deque

import numpy as np

from almansi.config import Case, CaseError, load_case
from almansi.errors import CheckpointError
from almansi.geometry.mesh import build_mesh
from almansi.io.rundir import CHECKPOINT, RESOLVED_CASE
from almansi.simulation import checkpoint as ck
from almansi.simulation.initial import node_particles
from almansi.simulation.setup import build_problem
from almansi.stepping.stepper import State

#: ``[mesh]`` keys that make the mesh a state lives on: a source and the case that starts
#: from it must agree in them (a state does not carry over to another resolution).
MESH_KEYS = ("surface_nodes", "far_size", "grading", "wall_size", "curved_surfaces")
KEY = "start.from_run"


@dataclasses.dataclass(frozen=True)
class StartInfo:
    """Where a continued run started from (written to its ``run.log``)."""

    source: pathlib.Path
    time: float                       # of the source's state
    step: int
    factors: tuple[float, ...]        # Ca_old / Ca_new of each particle


def source_path(case: Case) -> pathlib.Path | None:
    """``start.from_run`` resolved against the case file's folder (None: unset)."""
    run = case.start.from_run
    return None if run is None else (pathlib.Path(case.base_dir) / run).resolve()


def read_source(case: Case) -> tuple[Case, dict, pathlib.Path]:
    """The resolved case and checkpoint of the run a case starts from.

    Raises
    ------
    CaseError
        If ``start.from_run`` is not a run directory holding ``case.resolved.toml`` and a
        readable ``checkpoint.npz``, or the state cannot start this case
        (:func:`check_compatible`).
    """
    path = source_path(case)
    where = f"{case.source}: {KEY}: {path}"
    if path is None:
        raise CaseError(f"{case.source}: {KEY}: not set")
    if not path.is_dir():
        raise CaseError(f"{where}: no such run directory")
    for name in (RESOLVED_CASE, CHECKPOINT):
        if not (path / name).is_file():
            raise CaseError(f"{where}: not a run directory with a state to start from "
                            f"(no {name})")
    try:
        old = load_case(path / RESOLVED_CASE)
    except CaseError as exc:
        raise CaseError(f"{where}: its {RESOLVED_CASE} is not valid: {exc}") from None
    try:
        snap = ck.load(path / CHECKPOINT)
        ck.state_time(snap)
    except CheckpointError as exc:
        raise CaseError(f"{where}: {CHECKPOINT}: {exc}") from None
    check_compatible(old, case, where)
    if bool(snap.get("attr.startup_pending", False)):
        raise CaseError(f"{where}: its state is still in the refined start-up "
                        "(mesh.startup_refine); start from a run past mesh.startup_time")
    return old, snap, path


def check_compatible(old: Case, new: Case, where: str) -> None:
    """Refuse a state of case ``old`` as the start of case ``new``.

    Raises
    ------
    CaseError
        ``<where>: <what differs>`` when the channel (H, L), the number of particles or
        their diameters, the constitutive law or a key of :data:`MESH_KEYS` differ.
    """
    def differ(what, a, b, why):
        raise CaseError(f"{where}: the state has {what} = {a!r}, this case {b!r} ({why})")

    for key in ("H", "L"):
        a, b = getattr(old.channel, key), getattr(new.channel, key)
        if a != b:
            differ(f"channel.{key}", a, b, "a state carries over only to the same channel")
    if len(old.particles) != len(new.particles):
        differ("particles", len(old.particles), len(new.particles),
               "a state carries over only to the same particles")
    for i, (p, q) in enumerate(zip(old.particles, new.particles)):
        if p.diameter != q.diameter:
            differ(f"particles[{i}].diameter", p.diameter, q.diameter,
                   "a state carries over only to the same particles")
    if old.flow.law != new.flow.law:
        differ("flow.law", old.flow.law, new.flow.law,
               "its stress stands for B through its own law")
    for key in MESH_KEYS:
        a, b = getattr(old.mesh, key), getattr(new.mesh, key)
        if a != b:
            differ(f"mesh.{key}", a, b, "a state carries over only to the same mesh "
                   "resolution; run a cold start at the new one")


def stress_factors(old: Case, new: Case) -> tuple[float, ...]:
    """``Ca_old / Ca_new`` of each particle: the factor on its stress that keeps B."""
    return tuple(old.particle_ca(i) / new.particle_ca(i) for i in range(len(new.particles)))


def rescale_stress(problem, U: np.ndarray, factors) -> np.ndarray:
    """``U`` with the stress of particle k multiplied by ``factors[k]`` (a copy)."""
    U = np.array(U, dtype=np.float64, copy=True)
    if problem.solid is None:
        return U
    sd = problem.stress
    f = np.asarray(factors, float)[node_particles(problem)]               # (n_tau,)
    tau = U[sd.offset:sd.offset + sd.n].reshape(-1, 3)                     # view into U
    tau *= f[:, None]
    return U


def continued_simulation(case: Case):
    """The :class:`~almansi.simulation.engine.Simulation` of ``case`` at t = 0 in the
    state of the run ``start.from_run`` (module docstring), and where it came from.

    Returns
    -------
    (Simulation, StartInfo)

    Raises
    ------
    CaseError
        As :func:`read_source`, or when the stored state does not fit its mesh.
    """
    from almansi.simulation.engine import Simulation

    old, snap, path = read_source(case)
    where = f"{case.source}: {KEY}: {path}"
    try:
        parts = ck.read_snapshot(snap)
    except CheckpointError as exc:
        raise CaseError(f"{where}: {CHECKPOINT}: {exc}") from None
    src = parts.history[parts.index] if parts.index >= 0 else parts.state
    m = parts.mesh
    if len(parts.surfaces) != len(case.particles) or src.X.shape != m["vertices"].shape:
        raise CaseError(f"{where}: {CHECKPOINT}: the stored state does not fit its mesh")
    mesh = build_mesh(np.array(src.X, float), m["triangles"], m["region"], parts.surfaces,
                      m["L"], m["H"], m["x0"], curved=case.mesh.curved_surfaces,
                      cut=m.get("cut"))
    problem = build_problem(case, mesh)
    if src.U.shape != (problem.n,):
        raise CaseError(f"{where}: {CHECKPOINT}: the stored state does not fit its mesh")
    sim = Simulation(case, problem=problem, fresh=False)
    factors = stress_factors(old, case)
    U = rescale_stress(problem, src.U, factors)
    problem.impose(U, 0.0)                       # the case's wall velocity at t = 0
    state = State(t=0.0, step=0, U=U, X=mesh.vertices.copy())
    sim.adopt(problem, sim.stepper, state, deque([state], maxlen=3))
    stored = ck.unpack("attr", snap, like={"areas0": sim.areas0, "wraps": sim.wraps})
    if len(stored.get("areas0", ())) == len(case.particles):
        sim.areas0 = stored["areas0"]            # the area error stays that of the circle
    if np.shape(stored.get("wraps", ())) == sim.wraps.shape:
        sim.wraps = stored["wraps"]
    return sim, StartInfo(path, float(src.t), int(src.step), factors)
