"""The simulation: one case integrated in time, step by step.

:class:`Simulation` owns the clock (the current state and its time levels), the problem
on the current mesh, the adaptive step size, the step checks and the callbacks.  Each
step is an implicit ALE step (:mod:`almansi.stepping.stepper`).  With ``time.adaptive``
the step size follows a local error estimate (:mod:`almansi.stepping.error_control`): a
step whose error exceeds ``time.tol``, whose Newton iteration fails, that inverts the
mesh, or that a check rejects (:mod:`almansi.simulation.checks`) is retried smaller;
below ``time.dt_min`` the run stops with :class:`~almansi.errors.SolverFailure`.  Steps
are shortened to land exactly on the target time of :meth:`Simulation.advance_to`.

After every step the callbacks run (:mod:`almansi.simulation.callbacks`); the first one
is the remeshing policy (:mod:`almansi.simulation.remeshing`).  The run loop
(:mod:`almansi.simulation.loop`) adds the outputs, checkpoints, the steady stop and the
progress display as callbacks too.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import time as _time
from collections import deque

import numpy as np

from almansi.config import NEWTON_TOL_FRACTION, NEWTON_TOL_MAX, Case
from almansi.config.motion import nominal_shear_rate
from almansi.errors import CheckpointError, SolverFailure, StepRejected
from almansi.fem.norms import kinetic_energy, velocity_errors
from almansi.geometry.curved import surface_area
from almansi.geometry.mesh import build_mesh, signed_areas
from almansi.geometry.meshgen import case_mesh
from almansi.geometry.shape import polygon_area_centroid
from almansi.physics.diagnostics import particle_columns, particle_diagnostics
from almansi.physics.problem import FlowProblem
from almansi.physics.rheology import rheology_columns, state_stresses
from almansi.simulation import checkpoint
from almansi.simulation.callbacks import Callback, EveryStep, Moment
from almansi.simulation.checks import default_checks
from almansi.simulation import remeshing
from almansi.simulation.initial import start_deformations, start_shape, tank_treading_stress
from almansi.simulation.setup import (build_problem, couette_profile, linear_solver, max_step,
                                      wall_speed_at, wall_strain_at)
from almansi.solve.newton import NewtonSolver
from almansi.stepping.error_control import ErrorControl, error_slots, predict
from almansi.stepping.stepper import State, StepInfo, Stepper

#: The log of the running case; the run loop sends it to ``run.log``.
log = logging.getLogger("almansi.run")

BASE_COLUMNS = ["time", "step", "dt", "newton_iterations", "factorizations",
                "rejected_steps", "remeshes", "kinetic_energy", "wall_seconds"]
#: the last columns: the channel's strain and shear rate (almansi.config.motion)
MOTION_COLUMNS = ("strain", "shear_rate")

#: The start-up's time tolerance: ``time.tol`` x ``STARTUP_TOL_FACTOR`` (and the Newton
#: tolerance that follows from it) for the steps that start before ``STARTUP_TOL_TIME``.
#: The solid's memory of its undeformed circle is made in the start-up and carried round
#: for ever (docs/notes/2026-12-17-startup-cure.md).  Factor 1: off.
STARTUP_TOL_FACTOR = 1.0
STARTUP_TOL_TIME = 0.0
#: With ``mesh.startup_refine`` > 1, the refined surfaces begin at this time instead of
#: t = 0 (a remesh onto them), so that the impulsive start itself, before the particle
#: deforms, is taken on the case's mesh.  0: from the start.  A study option
#: (tools/studies/memory_error.py): a run resumed before it begins is not refined.
STARTUP_REFINE_FROM = 0.0
#: Whether a tank-treading start at Re > 0 takes its velocity and pressure from a Stokes
#: step (:meth:`Simulation._equilibrated`) instead of the linear shear.  On since
#: 2026-12-25 (docs/notes/2026-12-25-start-memory.md): the particle starts in equilibrium
#: with its stress instead of in an impulsive change of its velocity, whose elastic waves
#: cost the first steps (41 steps to t = 0.5 against 10 at Ca = 0.2, 60 surface nodes)
#: and leave a part of the solid's memory error that does not fall with the surface
#: nodes (at 150 nodes, Ca = 0.02: a lasting oscillation of 3.6e-4 of D against 1.9e-3;
#: the parts left add differently at each Ca, and at Ca = 0.2 it is 1.06e-3 against
#: 5.5e-4).  Off (a study option): the linear shear velocity of the start before.
EQUILIBRATE = True
#: The Stokes step that puts the velocity of a tank-treading start at Re > 0 in
#: equilibrium with the solid stress (:meth:`Simulation._equilibrated`): its velocity
#: and pressure are those at 1e-3 of a shear time (the stress and the mesh of the step
#: are not kept); much shorter steps leave Newton's residual in round-off.
EQUILIBRATE_DT = 1e-3
#: ... solved to this Newton tolerance at least (the velocity is a start, not a result),
#: in up to this many iterations: the velocity changes at once from the linear shear to
#: the equilibrium, the geometry of the step follows it and the Jacobian does not know
#: that, so the iteration contracts slowly (16 iterations at Ca = 0.8, 150 surface nodes)
EQUILIBRATE_NEWTON_TOL = 1e-6
EQUILIBRATE_MAX_ITER = 40


class Simulation:
    """One case being integrated in time (on ``problem``, default: the case's initial
    mesh).

    Attributes
    ----------
    checks : dict of str to callable
        ``check(sim, state) -> Verdict`` run on every candidate state, in order
        (:mod:`almansi.simulation.checks`).
    callbacks : dict of str to Callback
        Run after every step attempt and at output times, in order
        (:mod:`almansi.simulation.callbacks`); ``"remesh"`` comes first.
    """

    #: Attributes saved in a checkpoint besides the mesh, the time levels, the last step's
    #: statistics and the solver state (see :mod:`almansi.simulation.checkpoint`): numbers,
    #: lists or arrays.  A new attribute that the time loop changes belongs here.
    CHECKPOINT_ATTRS = ("dt", "rejected", "newton_iterations", "remeshes", "areas0", "wraps",
                        "startup_pending")

    def __init__(self, case: Case, problem: FlowProblem | None = None, fresh: bool = True):
        """``fresh``: set up the case's initial state (False: a state will be adopted, as
        by :meth:`restore` and a continued run)."""
        self.case = case
        #: the start-up runs on refined surfaces (mesh.startup_refine) and is not over
        self.startup_pending = case.mesh.startup_refine > 1.0 and problem is None \
            and bool(case.particles)
        #: a refined start-up that begins later (STARTUP_REFINE_FROM)
        self.startup_waiting = self.startup_pending and 0.0 < STARTUP_REFINE_FROM \
            < case.mesh.startup_time
        if self.startup_waiting:
            self.startup_pending = False
        self.diameters = np.array([p.diameter for p in case.particles])
        built = problem is None
        #: the particles' first shape ("circle" or "tank_treading") and why
        self.start_shape = start_shape(case, given=None if built else problem.mesh) \
            if fresh else ("circle", "adopted")
        if problem is None:
            problem = build_problem(case, case_mesh(
                self._startup_case() if self.startup_pending else case,
                start_deformations(case, self.start_shape[0])))
        self.problem = problem
        self.newton = NewtonSolver(linear_solver(case), tol=case.newton_tolerance(),
                                   max_iter=case.solver.newton_max_iter)
        self.stepper = self.make_stepper()
        self.remeshes = 0
        self.state = self.stepper.initial_state()
        treading = self.start_shape[0] == "tank_treading"
        if case.channel.initial_flow == "shear" or treading:
            self.state = self._sheared(self.state)
        if treading:
            self.state = dataclasses.replace(
                self.state, U=tank_treading_stress(case, self.problem, self.state.U))
            if case.flow.Re > 0 and EQUILIBRATE:
                self.state = self._equilibrated(self.state)
        mesh = self.problem.mesh
        self.areas0 = [surface_area(mesh, k) for k in range(mesh.n_particles)]
        self.dt = case.time.dt
        self.rejected = 0
        self.newton_iterations = 0
        self.last_info: StepInfo | None = None
        self.last_remesh_reason = ""
        self.mid_step = False          # True while a step is being taken or rejected
        self.stop_message = ""         # set by request_stop
        #: periods between each particle's unwrapped x and its x on the mesh
        self.wraps = np.array([int(round((p.center[0] - polygon_area_centroid(
            mesh.vertices[s])[1][0]) / mesh.L)) for p, s in zip(case.particles, mesh.surfaces)],
            dtype=np.int64)
        self.remesh_log: list[tuple[float, str]] = []
        self.checks = default_checks()
        self.callbacks: dict[str, Callback] = {"remesh": Callback(_remesh_if_needed,
                                                                 EveryStep())}
        self.adopt(self.problem, self.stepper, self.state, deque([self.state], maxlen=3))

    # ------------------------------------------------------------------ set-up
    @property
    def surface_nodes(self) -> int:
        """Surface nodes per particle (away from gaps) at this stage of the run."""
        m = self.case.mesh
        return int(round(m.surface_nodes * m.startup_refine)) if self.startup_pending \
            else m.surface_nodes

    @property
    def base_spacing(self) -> tuple:
        """Surface node spacing of each particle away from gaps, at this stage."""
        return tuple(math.pi * p.diameter / self.surface_nodes for p in self.case.particles)

    def _startup_case(self) -> Case:
        """The case with the start-up's surface node count (for the first mesh)."""
        return dataclasses.replace(self.case, mesh=dataclasses.replace(
            self.case.mesh, surface_nodes=self.surface_nodes))

    def _sheared(self, state: State) -> State:
        """``state`` with the linear shear flow u = wall_speed (y - H/2) everywhere."""
        U = state.U.copy()
        mesh = self.problem.mesh
        ux = self.case.channel.wall_speed * (mesh.nodes[:, 1] - 0.5 * mesh.H)
        U[mesh.vel_dof] = ux                          # ux, then uy (physics.problem)
        U[mesh.n_vel + mesh.vel_dof] = 0.0
        self.problem.impose(U, 0.0)
        return State(t=state.t, step=state.step, U=U, X=state.X)

    def _equilibrated(self, state: State) -> State:
        """``state`` with the velocity and pressure in equilibrium with its solid stress:
        those of a Stokes step (Re = 0) of :data:`EQUILIBRATE_DT` from it, the stress
        kept.  A stressed particle started in the linear shear flow would otherwise
        spend its first steps in an impulsive change of the velocity inside it."""
        stokes = build_problem(dataclasses.replace(
            self.case, flow=dataclasses.replace(self.case.flow, Re=0.0)), self.problem.mesh)
        newton = NewtonSolver(linear_solver(self.case), tol=max(self.newton.tol,
                              EQUILIBRATE_NEWTON_TOL),
                              max_iter=max(self.newton.max_iter, EQUILIBRATE_MAX_ITER))
        try:                                          # (the run's own Newton stays fresh)
            new, _ = self.make_stepper(stokes, newton).step(state, EQUILIBRATE_DT)
        except StepRejected as exc:
            log.info("start: the Stokes step of the tank-treading start failed (%s); the "
                     "velocity starts as the linear shear", exc)
            return state
        U = state.U.copy()
        n = self.problem.stress.offset if self.problem.solid is not None else U.size
        U[:n] = new.U[:n]                                  # velocity and pressure
        return dataclasses.replace(state, U=U)

    def tolerance_at(self, t: float) -> float:
        """The local error tolerance of a step that starts at ``t`` (the start-up's
        schedule: :data:`STARTUP_TOL_FACTOR`, :data:`STARTUP_TOL_TIME`)."""
        tol = self.case.time.tol
        return tol * STARTUP_TOL_FACTOR if t < STARTUP_TOL_TIME - 1e-12 else tol

    def _schedule_tolerances(self) -> None:
        """Set the error control's and Newton's tolerances for the step from now."""
        tol = self.tolerance_at(self.state.t)
        self.error_control.tol = tol
        if self.case.solver.newton_tol is None:
            self.newton.tol = min(NEWTON_TOL_MAX, NEWTON_TOL_FRACTION * tol)

    def make_stepper(self, problem: FlowProblem | None = None, newton=None) -> Stepper:
        """The ALE stepper of the case on ``problem`` (default: the current one) with
        ``newton`` (default: the run's)."""
        c = self.case
        return Stepper(self.problem if problem is None else problem,
                       self.newton if newton is None else newton,
                       scheme_name=c.time.scheme, geometry=c.solver.geometry,
                       surface_relax=c.mesh.surface_relax,
                       surface_normals=c.experimental.surface_normals,
                       base_spacing=self.base_spacing, gap_elements=c.mesh.gap_elements,
                       max_turn=c.surface_turn_limit())

    def adopt(self, problem: FlowProblem, stepper: Stepper, state: State, history: deque):
        """Make ``problem``, ``stepper``, ``state`` and ``history`` current (a new mesh):
        everything made first, then swapped in together."""
        self.problem, self.stepper, self.state, self.history = problem, stepper, state, history
        mesh = problem.mesh
        surface = np.concatenate(mesh.surfaces) if mesh.surfaces else np.zeros(0, int)
        self.error_control = ErrorControl(
            self.case.time.scheme, self.case.time.tol, error_slots(problem, self.case.flow.Re),
            surface, min((p.diameter for p in self.case.particles), default=1.0))
        #: triangle areas of the current mesh when it was made
        self.areas_made = signed_areas(mesh)

    def remesh_now(self, reason: str = "forced", resample_all: bool = False) -> None:
        """Regenerate the mesh now and project the state onto it
        (:func:`almansi.simulation.remeshing.remesh_now`)."""
        remeshing.remesh_now(self, reason, resample_all=resample_all)

    def add_callback(self, name: str, func, schedule=None) -> None:
        """Run ``func(sim)`` on ``schedule`` (default: after every accepted step), after the
        callbacks already there."""
        self.callbacks[name] = Callback(func, EveryStep() if schedule is None else schedule)

    def request_stop(self, message: str) -> None:
        """End the run at the next moment the loop can (from a callback)."""
        self.stop_message = message

    def fire(self, moment: Moment) -> None:
        """Run every callback that is due at ``moment``."""
        for cb in list(self.callbacks.values()):
            cb(self, moment)

    # ------------------------------------------------------------------ stepping
    def advance_to(self, t_target: float, on_step=None) -> None:
        """Take steps until ``t_target`` is reached exactly (or a callback asks to stop).

        After every accepted step the callbacks due at :attr:`Moment.STEP` run, then, after
        every step attempt, those due at :attr:`Moment.ATTEMPT` and ``on_step(sim)`` if
        given; all of them see a consistent simulation and may raise (e.g.
        :class:`KeyboardInterrupt`) to stop between steps.
        """
        while self.state.t < t_target - 1e-12 * max(1.0, t_target) and not self.stop_message:
            self.mid_step = True
            try:
                accepted = self._attempt(t_target)
            except SolverFailure:       # raised after the rejection was recorded
                self.mid_step = False
                raise
            self.mid_step = False
            if accepted:
                self.fire(Moment.STEP)
            self.fire(Moment.ATTEMPT)
            if on_step is not None:
                on_step(self)

    def _attempt(self, t_target: float) -> bool:
        """One step towards ``t_target``: accepted (True), or rejected with a smaller
        ``dt`` (False)."""
        tc = self.case.time
        self._schedule_tolerances()
        left = t_target - self.state.t
        n_left = math.ceil(left / self.dt - 1e-9)
        dt = left / n_left
        try:
            new, info = self.stepper.step(self.state, dt, *predict(self.history,
                                                                   self.state.t + dt))
        except StepRejected as exc:
            self._reject(dt, 0.5 * dt, exc)
            return False
        ec = self.error_control
        err = ec.error(self.history, new) if tc.adaptive else None
        if err is not None and err > 1.0:
            self._reject(dt, dt * ec.retry_factor(err), f"local error estimate {err:.2f} x tol")
            return False
        stop = ""
        for check in self.checks.values():
            verdict = check(self, new)
            if verdict.action == "reject":
                self._reject(dt, 0.5 * dt, verdict.message)
                return False
            if verdict.action == "stop" and not stop:
                stop = verdict.message
        self.state = new
        self.history.append(new)
        self.newton_iterations += info.newton_iterations
        self.last_info = info
        if stop:
            log.info("stopping: %s", stop)
            raise SolverFailure(stop)
        if err is not None:
            # a step shortened to land on an output time does not shrink the next one
            base = max(dt, self.dt) if n_left == 1 else dt
            self.dt = float(np.clip(base * ec.growth(err), tc.dt_min, max_step(self.case)))
        return True

    def _reject(self, dt: float, dt_new: float, why) -> None:
        self.rejected += 1
        self.dt = dt_new
        log.info("step rejected at t = %.6g (step %d, dt = %.3g): %s; retry with dt = %.3g",
                 self.state.t, self.state.step, dt, why, dt_new)
        if self.dt < self.case.time.dt_min:
            raise SolverFailure(f"step size below time.dt_min = {self.case.time.dt_min:g} at "
                                f"t = {self.state.t:.6g}: {why}")

    def restart_history(self) -> None:
        """Forget old levels (after an impulsive change such as stopping the walls)."""
        self.history = deque([self.state], maxlen=3)
        self.dt = self.case.time.dt

    # ------------------------------------------------------------------ diagnostics
    def row(self, wall0: float) -> dict:
        """One row of ``timeseries.csv`` at the current state (``wall0``: the wall-clock
        origin of ``wall_seconds``)."""
        st, case = self.state, self.case
        mesh = self.stepper.mesh_at(st)
        vel = self.stepper.nodal_velocity(st.U)
        ke = kinetic_energy(mesh, vel)
        info = self.last_info
        row = dict(time=st.t, step=st.step, dt=info.dt if info else 0.0,
                   newton_iterations=info.newton_iterations if info else 0,
                   factorizations=self.newton.total_factorizations,
                   rejected_steps=self.rejected, remeshes=self.remeshes, kinetic_energy=ke,
                   wall_seconds=_time.perf_counter() - wall0)
        if not case.particles:
            profile = couette_profile(case, st.t)
            exact = lambda x, y: np.stack([profile(y), np.zeros_like(y)], axis=-1)
            zero_g = lambda x, y: np.zeros(np.shape(x) + (2, 2))
            row["couette_error_l2"] = velocity_errors(mesh, vel, exact, zero_g)[0]
        for k, d in enumerate(particle_diagnostics(mesh, vel, self.areas0, self.wraps)):
            row.update({f"p{k}_{key}": v for key, v in d.items()})
        n_p = len(case.particles)
        row.update(state_stresses(self.problem, st.U, st.t, st.X, *self.step_terms(),
                                  areas=[row[f"p{k}_area"] for k in range(n_p)],
                                  shear_rate=nominal_shear_rate(case.channel)))
        row.update(strain=wall_strain_at(case, st.t), shear_rate=wall_speed_at(case, st.t))
        return row

    def columns(self) -> list[str]:
        """The columns of :meth:`row`, in order."""
        return self._state_columns() + list(MOTION_COLUMNS)

    def _state_columns(self) -> list[str]:
        """The columns of :meth:`row` before those of the wall motion."""
        n_p = len(self.case.particles)
        if not n_p:
            return BASE_COLUMNS + ["couette_error_l2"] + rheology_columns(0)
        return BASE_COLUMNS + particle_columns(n_p) + rheology_columns(n_p)

    def step_terms(self) -> tuple:
        """``(a0, hist, mesh_velocity)`` of the step that produced the current state, as
        :meth:`FlowProblem.assemble` takes them, for its reaction forces
        (:mod:`almansi.physics.rheology`); evaluated on the state's vertices.

        From the state before it in the history when that is there (the step's own
        scheme); right after a remesh the levels are projections and the step is taken
        as backward Euler from the state's previous level; at the start, no time
        derivative."""
        st, stepper = self.state, self.stepper
        if st.U_prev is None or self.case.flow.Re == 0:
            return 0.0, None, None
        h = self.history
        if len(h) >= 2 and h[-1] is st:
            prev = h[-2]
            a0, a1, a2 = stepper.coeffs(st.dt_prev, prev.dt_prev)
            U_pp = prev.U if prev.U_prev is None else prev.U_prev
            X_pp = prev.X if prev.X_prev is None else prev.X_prev
            hist = a1 * prev.U + a2 * U_pp
            levels = (st.X, prev.X, X_pp)
        else:
            a0, a1, a2 = stepper.coeffs(st.dt_prev, None)
            hist = a1 * st.U_prev
            levels = (st.X, st.X_prev, st.X_prev)
        if not stepper.moving:
            return a0, hist, None
        w = a0 * levels[0] + a1 * levels[1] + a2 * levels[2]
        return a0, hist, stepper.mesh_velocity_vector(w, self.problem.mesh, levels,
                                                       (a0, a1, a2))

    # ------------------------------------------------------------------ checkpoints
    def snapshot(self) -> dict:
        """Everything needed to continue exactly, as named arrays
        (:func:`almansi.simulation.checkpoint.snapshot`)."""
        return checkpoint.snapshot(self)

    @classmethod
    def restore(cls, case: Case, snap: dict) -> "Simulation":
        """The simulation of ``case`` that :meth:`snapshot` captured in ``snap``: it
        continues exactly as the original would have.

        Raises
        ------
        CheckpointError
            If ``snap`` is not a checkpoint of this layout or does not fit the case.
        """
        parts = checkpoint.read_snapshot(snap)
        surfaces = parts.surfaces
        if len(surfaces) != len(case.particles):
            raise CheckpointError(f"the checkpoint has {len(surfaces)} particle(s), the case "
                                  f"{len(case.particles)}")
        m = parts.mesh
        mesh = build_mesh(m["vertices"], m["triangles"], m["region"], surfaces,
                          m["L"], m["H"], m["x0"], curved=case.mesh.curved_surfaces,
                          cut=m.get("cut"))
        sim = cls(case, problem=build_problem(case, mesh), fresh=False)
        history = deque(parts.history, maxlen=parts.maxlen)
        state = history[parts.index] if parts.index >= 0 else parts.state
        for st in list(history) + [state]:
            if st.U.shape != (sim.problem.n,) or st.X.shape != mesh.vertices.shape:
                raise CheckpointError("the stored state does not fit the mesh of the case")
        fresh = {name: getattr(sim, name) for name in cls.CHECKPOINT_ATTRS}
        try:
            stored = checkpoint.unpack("attr", snap, like=fresh)
            for name in cls.CHECKPOINT_ATTRS:
                setattr(sim, name, stored.get(name))
            last_info = StepInfo(**parts.last_info) if parts.last_info else None
        except TypeError as exc:
            raise CheckpointError(f"invalid checkpoint: {exc}") from None
        sim.startup_pending = bool(sim.startup_pending)
        # the surface spacing the mesh motion relaxes to is the start-up's, if pending
        stepper = sim.make_stepper() if sim.startup_pending else sim.stepper
        sim.adopt(sim.problem, stepper, state, history)
        sim.last_info = last_info
        if parts.motion_vertices is not None and sim.stepper.motion is not None:
            sim.stepper.motion.refactor(mesh.with_vertices(parts.motion_vertices))
        if parts.matrix is not None:
            if parts.matrix.size != sim.problem.pattern.nnz:
                raise CheckpointError("the stored Jacobian does not fit the mesh of the case")
            sim.newton.adopt_matrix(sim.problem.pattern.matrix(parts.matrix),
                                    id(sim.problem.pattern))
        sim.newton.total_factorizations = parts.total_factorizations
        return sim


def _remesh_if_needed(sim: Simulation) -> None:
    """The remeshing callback, which first begins a delayed refined start-up
    (:data:`STARTUP_REFINE_FROM`)."""
    if sim.startup_waiting and sim.state.t >= STARTUP_REFINE_FROM - 1e-12:
        sim.startup_waiting, sim.startup_pending = False, True
        remeshing.remesh_now(sim, f"start-up refinement begins ({sim.case.mesh.surface_nodes}"
                                  f" -> {sim.surface_nodes} surface nodes)", resample_all=True)
        return
    remeshing.remesh_if_needed(sim)
