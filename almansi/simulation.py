"""The simulation: clock, adaptive time loop, output schedule and stop criteria.

A run starts from rest (walls started impulsively at t = 0, stopped impulsively at
``channel.stop_time`` if given) and integrates to ``time.t_end``.  Each step is an
implicit ALE step (:mod:`almansi.stepper`).  With ``time.adaptive`` the step size
follows a local error estimate: for BDF2 the difference between the solution and the
quadratic extrapolation of the three previous levels, times 2/7 (the ratio of the BDF2
error constant to that of the extrapolation), measured on velocity, stress and surface
positions relative to ``time.tol``.  A step that fails (Newton, mesh inversion, error)
is rejected and retried smaller; below ``time.dt_min`` the run stops with
:class:`SolverFailure`.  Steps are shortened to land exactly on every output time.

Outputs (the run directory contract): ``case.resolved.toml``, ``timeseries.csv`` (one
row per output time), ``shapes/`` (surface nodes per output time), ``fields/*.vtu`` with
the ``run.pvd`` collection for ParaView (every ``output.fields_interval``), ``plots/``
and ``summary.json``.
"""
from __future__ import annotations

import math
import sys
import time as _time
from collections import deque

import numpy as np

from . import __version__
from .atomic import atomic_write_bytes
from .case import Case
from .constitutive import law
from .couette import startup
from .diagnostics import particle_columns, particle_diagnostics, surface_profiles
from .flow import FlowProblem, Solid
from .linsolve import make_solver
from .meshgen import case_mesh
from .newton import NewtonSolver
from .norms import velocity_errors
from .probes import probe
from .shape import polygon_area_centroid
from .gaps import cut_clearance, polygon_overlap, surface_targets, thinnest_gaps
from .remesh import Projector, needs_remesh, plan_remesh, remesh
from .stepper import State, Stepper, StepRejected


class SolverFailure(RuntimeError):
    """The numerical method could not continue (the last good state is kept)."""


BASE_COLUMNS = ["time", "step", "dt", "newton_iterations", "factorizations",
                "rejected_steps", "remeshes", "kinetic_energy", "wall_seconds"]


def wall_speed_at(case: Case, t: float) -> float:
    c = case.channel
    return 0.0 if (c.stop_time is not None and t > c.stop_time) else c.wall_speed


def build_problem(case: Case, mesh=None) -> FlowProblem:
    """The monolithic problem of a case on ``mesh`` (default: the case's initial mesh)."""
    c = case.channel
    mesh = case_mesh(case) if mesh is None else mesh
    wall = lambda x, y, t: np.stack([wall_speed_at(case, t) * (y - 0.5 * c.H),
                                     np.zeros_like(y)], axis=1)
    solid = None
    if case.particles:
        lw = law(case.flow.law)
        solid = Solid(ca=tuple(case.particle_ca(i) for i in range(len(case.particles))),
                      lower=lw.lower, upper=lw.upper, supg=case.solver.supg)
    return FlowProblem(mesh, case.flow.Re, wall_velocity=wall, solid=solid)


def output_times(case: Case) -> np.ndarray:
    """Output times in order: every ``output.interval``, and ``t_end``."""
    n = int(math.floor(case.time.t_end / case.output.interval + 1e-9))
    t = list(case.output.interval * np.arange(1, n + 1))
    if not t or t[-1] < case.time.t_end * (1 - 1e-12):
        t.append(case.time.t_end)
    return np.array(t)


class Simulation:
    """One case being integrated in time."""

    def __init__(self, case: Case):
        self.case = case
        #: surface node spacing of each particle away from gaps
        self.base_spacing = tuple(math.pi * p.diameter / case.mesh.surface_nodes
                                  for p in case.particles)
        self.diameters = np.array([p.diameter for p in case.particles])
        self.problem = build_problem(case)
        self.newton = NewtonSolver(make_solver(case.solver.linear), tol=case.solver.newton_tol,
                                   max_iter=case.solver.newton_max_iter)
        self.stepper = self._stepper()
        self.remeshes = 0
        self.state = self.stepper.initial_state()
        mesh = self.problem.mesh
        self.areas0 = [polygon_area_centroid(mesh.vertices[s])[0] for s in mesh.surfaces]
        self.dt = case.time.dt
        self.history = deque([self.state], maxlen=3)
        self.rejected = 0
        self.newton_iterations = 0
        self.last_info = None
        self._err_slots = self._error_slots()
        self._surface = (np.concatenate(mesh.surfaces) if mesh.surfaces else np.zeros(0, int))
        self._scale_x = min((p.diameter for p in case.particles), default=1.0)
        #: periods between each particle's unwrapped x and its x on the mesh
        self.wraps = np.array([int(round((p.center[0] - polygon_area_centroid(
            mesh.vertices[s])[1][0]) / mesh.L)) for p, s in zip(case.particles, mesh.surfaces)],
            dtype=np.int64)
        self.remesh_log: list[tuple[float, str]] = []

    def _stepper(self) -> Stepper:
        c = self.case
        return Stepper(self.problem, self.newton, c.time.scheme, geometry=c.solver.geometry,
                       surface_relax=c.mesh.surface_relax, base_spacing=self.base_spacing,
                       gap_elements=c.mesh.gap_elements)

    # ------------------------------------------------------------------ remeshing
    #: a particle this close to the periodic cut (in diameters) triggers a remesh ...
    CUT_TRIGGER = 0.1
    #: ... which keeps the cut only if the clearance is at least this (in diameters)
    CUT_KEEP = 0.5
    #: a surface edge this many times longer than its target triggers a remesh
    SPACING_TRIGGER = 2.0

    def remesh_reason(self) -> str:
        """Why the current mesh must be regenerated ('' when it need not be): poor
        element quality, a particle near the periodic cut, or a narrow gap that the
        surface nodes no longer resolve."""
        m = self.case.mesh
        if not self.stepper.moving:
            return ""
        mesh = self.stepper.mesh_at(self.state)
        if m.remesh_min_angle > 0 or m.remesh_radius_ratio > 0:
            bad, why = needs_remesh(mesh, m.remesh_min_angle, m.remesh_radius_ratio)
            if bad:
                return why
        polys = [mesh.vertices[s] for s in mesh.surfaces]
        c = cut_clearance(polys, mesh.x0, mesh.L)
        if c < self.CUT_TRIGGER * self.diameters.min():
            return f"a particle is {c:.3g} from the periodic cut x = {mesh.x0:.4g}"
        if m.gap_elements > 0:
            targets = surface_targets(polys, mesh.L, mesh.H, m.gap_elements, self.base_spacing)
            for k, (P, h) in enumerate(zip(polys, targets)):
                seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
                worst = float(np.max(seg / (0.5 * (h + np.roll(h, -1)))))
                if worst > self.SPACING_TRIGGER:
                    return (f"surface {k} spacing is {worst:.2f} x its target "
                            f"(narrow gap or stretched surface)")
        return ""

    def maybe_remesh(self) -> bool:
        """Regenerate the mesh and project the state when :meth:`remesh_reason` says so."""
        why = self.remesh_reason()
        if not why:
            return False
        self.remesh_now(why)
        return True

    def remesh_now(self, reason: str = "forced") -> None:
        """Remesh from the current surfaces (moving the periodic cut and redistributing
        surface nodes where needed) and project every kept time level onto the new mesh,
        so the time scheme continues without a restart."""
        m = self.case.mesh
        mesh = self.stepper.mesh_at(self.state)
        plan = plan_remesh(mesh, self.base_spacing, m.gap_elements,
                           cut_clearance=self.CUT_KEEP * self.diameters.min())
        new_mesh = remesh(self.problem, self.state, m.far_size, m.grading, m.wall_size,
                          plan=plan, gap_elements=m.gap_elements)
        new_problem = build_problem(self.case, new_mesh)
        proj = Projector(self.problem, self.state.X, new_problem, plan)
        memo: dict[int, np.ndarray] = {}

        def level(a, how):
            if a is None:
                return None
            if id(a) not in memo:
                memo[id(a)] = how(a)
            return memo[id(a)]

        def moved(st: State) -> State:
            return State(t=st.t, step=st.step, U=level(st.U, proj.unknowns),
                         X=level(st.X, proj.vertices), U_prev=level(st.U_prev, proj.unknowns),
                         X_prev=level(st.X_prev, proj.vertices), dt_prev=st.dt_prev)

        # The scheme keeps its levels (U_prev, X_prev) and continues.  The error estimate
        # and the predictor restart from the levels computed on the new mesh: the
        # projected levels differ from the new mesh's own discrete solution by the
        # difference of the two discretization errors, and the new mesh moves with its
        # own mesh velocity from here on (the nodal series bend at the remesh); an
        # extrapolation across either would read as a large local error.
        state = moved(self.state)
        new_problem.impose(state.U, state.t)
        self.problem = new_problem
        self.newton.invalidate()
        self.stepper = self._stepper()
        self.state = state
        self.history = deque([], maxlen=3)
        self._err_slots = self._error_slots()
        self._surface = np.concatenate(new_mesh.surfaces)
        self.wraps = self.wraps + plan.shifts
        self.remeshes += 1
        self.remesh_log.append((self.state.t, reason + (f"; {plan.reason}" if plan.reason else "")))

    # ------------------------------------------------------------------ gaps
    def gap_check(self, state: State) -> tuple[str, str]:
        """('overlap' | 'too_thin' | '', message) for the particle surfaces of a state."""
        if not self.case.particles:
            return "", ""
        mesh = self.problem.mesh
        polys = [state.X[s] for s in mesh.surfaces]
        m = self.case.mesh
        for g in thinnest_gaps(polys, mesh.L, mesh.H):
            d = self.diameters[g.a] if g.b < 0 else min(self.diameters[g.a], self.diameters[g.b])
            other = (f"particle {g.b}" if g.b >= 0 else
                     ("the wall y = 0" if g.b == -1 else f"the wall y = {mesh.H:g}"))
            if g.b >= 0 and g.width < 2 * max(self.base_spacing) and \
                    (polygon_overlap(polys[g.a], polys[g.b], mesh.L)
                     or polygon_overlap(polys[g.b], polys[g.a], mesh.L)):
                return "overlap", f"particles {g.a} and {g.b} overlap at t = {state.t:.6g}"
            if g.width < m.min_gap * d:
                return "too_thin", (f"particle {g.a} and {other} are {g.width / d:.3g} "
                                    f"diameters apart at t = {state.t:.6g}, below mesh.min_gap"
                                    f" = {m.min_gap:g}, the thinnest gap the mesh resolves")
        return "", ""

    # ------------------------------------------------------------------ error control
    def _error_slots(self):
        prob = self.problem
        n_flow = 2 * prob.dofs.n_vel
        # At Re = 0 there is no inertia: the velocity has no time derivative, and the
        # solid (no viscosity, no inertia) is in elastic equilibrium with the fluid
        # traction at every instant, so the part of tau that equilibrium fixes is
        # algebraic as well: a step of any size moves it onto the equilibrium of the new
        # time, and its step-to-step change does not shrink with dt.  Only the shape is
        # a true differential state there, so only the surface positions are
        # error-controlled.
        if self.case.flow.Re == 0:
            return []
        slots = [np.arange(n_flow)]
        if prob.solid is not None:
            slots.append(np.arange(prob.stress.offset, prob.stress.offset + prob.stress.n))
        return slots

    def _extrapolation_weights(self, t: float):
        """Lagrange weights of the last three levels for extrapolating to ``t``."""
        s0, s1, s2 = self.history[-1], self.history[-2], self.history[-3]
        t0, t1, t2 = s0.t, s1.t, s2.t
        return ((t - t1) * (t - t2) / ((t0 - t1) * (t0 - t2)),
                (t - t0) * (t - t2) / ((t1 - t0) * (t1 - t2)),
                (t - t0) * (t - t1) / ((t2 - t0) * (t2 - t1)))

    def _guess(self, dt: float):
        """Quadratic extrapolation of the unknowns and the vertices to the new time
        (None, None with fewer than three levels)."""
        if len(self.history) < 3:
            return None, None
        w0, w1, w2 = self._extrapolation_weights(self.state.t + dt)
        h = self.history
        return (w0 * h[-1].U + w1 * h[-2].U + w2 * h[-3].U,
                w0 * h[-1].X + w1 * h[-2].X + w2 * h[-3].X)

    def _error(self, new) -> float | None:
        """Scaled local error estimate of the step that produced ``new`` (<= 1 is good)."""
        if len(self.history) < 3 or self.case.time.scheme != "bdf2":
            return None
        s0, s1, s2 = self.history[-1], self.history[-2], self.history[-3]
        w0, w1, w2 = self._extrapolation_weights(new.t)
        tol = self.case.time.tol
        err = 0.0
        for sl in self._err_slots:
            pred = w0 * s0.U[sl] + w1 * s1.U[sl] + w2 * s2.U[sl]
            scale = tol * max(1.0, float(np.max(np.abs(new.U[sl]))))
            err = max(err, (2 / 7) * float(np.max(np.abs(new.U[sl] - pred))) / scale)
        if self._surface.size:
            sv = self._surface
            pred = w0 * s0.X[sv] + w1 * s1.X[sv] + w2 * s2.X[sv]
            err = max(err, (2 / 7) * float(np.max(np.abs(new.X[sv] - pred)))
                      / (tol * self._scale_x))
        return err

    # ------------------------------------------------------------------ stepping
    def advance_to(self, t_target: float) -> None:
        """Take steps until ``t_target`` is reached exactly."""
        tc = self.case.time
        while self.state.t < t_target - 1e-12 * max(1.0, t_target):
            left = t_target - self.state.t
            n_left = math.ceil(left / self.dt - 1e-9)
            dt = left / n_left
            try:
                new, info = self.stepper.step(self.state, dt, *self._guess(dt))
            except StepRejected as exc:
                self._reject(0.5 * dt, exc)
                continue
            err = self._error(new) if tc.adaptive else None
            if err is not None and err > 1.0:
                self._reject(dt * max(0.2, 0.9 * err ** (-1 / 3)),
                             f"local error estimate {err:.2f} x tol")
                continue
            kind, why = self.gap_check(new)
            if kind == "overlap":
                self._reject(0.5 * dt, why)
                continue
            self.state = new
            self.history.append(new)
            self.newton_iterations += info.newton_iterations
            self.last_info = info
            if kind == "too_thin":
                raise SolverFailure(why)
            self.maybe_remesh()
            if err is not None:
                grow = 0.9 * max(err, 1e-10) ** (-1 / 3)
                # a step shortened to land on an output time does not shrink the next one
                base = max(dt, self.dt) if n_left == 1 else dt
                self.dt = float(np.clip(base * min(2.0, max(0.5, grow)), tc.dt_min, tc.dt_max))

    def _reject(self, dt_new: float, why) -> None:
        self.rejected += 1
        self.dt = dt_new
        if self.dt < self.case.time.dt_min:
            raise SolverFailure(f"step size below time.dt_min = {self.case.time.dt_min:g} at "
                                f"t = {self.state.t:.6g}: {why}")

    def restart_history(self) -> None:
        """Forget old levels (after an impulsive change such as stopping the walls)."""
        self.history = deque([self.state], maxlen=3)
        self.dt = self.case.time.dt

    # ------------------------------------------------------------------ diagnostics
    def row(self, wall0: float) -> dict:
        st, case = self.state, self.case
        mesh = self.stepper.mesh_at(st)
        vel = self.stepper.nodal_velocity(st.U)
        zero = lambda x, y: np.zeros(np.shape(x) + (2,))
        zero_g = lambda x, y: np.zeros(np.shape(x) + (2, 2))
        ke = 0.5 * velocity_errors(mesh, vel, zero, zero_g)[0] ** 2
        info = self.last_info
        row = dict(time=st.t, step=st.step, dt=info.dt if info else 0.0,
                   newton_iterations=info.newton_iterations if info else 0,
                   factorizations=self.newton.total_factorizations,
                   rejected_steps=self.rejected, remeshes=self.remeshes, kinetic_energy=ke,
                   wall_seconds=_time.perf_counter() - wall0)
        if not case.particles:
            c = case.channel
            exact = lambda x, y: np.stack([startup(y, st.t, c.H, case.flow.Re, c.wall_speed),
                                           np.zeros_like(y)], axis=-1)
            row["couette_error_l2"] = velocity_errors(mesh, vel, exact, zero_g)[0]
        for k, d in enumerate(particle_diagnostics(mesh, vel, self.areas0, self.wraps)):
            row.update({f"p{k}_{key}": v for key, v in d.items()})
        return row

    def columns(self) -> list[str]:
        if not self.case.particles:
            return BASE_COLUMNS + ["couette_error_l2"]
        return BASE_COLUMNS + particle_columns(len(self.case.particles))


SHAPE_COLUMNS = ("particle", "x", "y", "theta", "p_fluid", "p_solid", "tau_xx", "tau_xy",
                 "tau_yy")


def _write_shapes(rundir, index: int, sim: Simulation) -> None:
    """Surface nodes of every particle with the surface pressure on both sides and the
    solid stress (solid side), in loop order: ``shapes/shape_NNNNN.csv``."""
    mesh = sim.stepper.mesh_at(sim.state)
    if not mesh.surfaces:
        return
    d = rundir.path / "shapes"
    d.mkdir(exist_ok=True)
    rows = []
    for k, s in enumerate(mesh.surfaces):
        prof = surface_profiles(mesh, sim.stepper, sim.state.U, k, sort=False)
        cols = np.column_stack([mesh.vertices[s]] + [prof[c] for c in SHAPE_COLUMNS[3:]])
        rows += [f"{k}," + ",".join(f"{v:.17g}" for v in r) for r in cols]
    (d / f"shape_{index:05d}.csv").write_text(
        f"# t = {sim.state.t:.17g}\n" + ",".join(SHAPE_COLUMNS) + "\n" + "\n".join(rows) + "\n")


def _probe_columns(case: Case) -> list[str]:
    return ["time"] + [f"q{k}_{c}" for k in range(len(case.output.probes))
                       for c in ("vx", "vy", "p", "txx", "txy", "tyy")]


def _probe_row(sim: Simulation) -> dict:
    vals = probe(sim.stepper, sim.state, np.array(sim.case.output.probes, float))
    row = {"time": sim.state.t}
    for k in range(len(sim.case.output.probes)):
        row.update({f"q{k}_{c}": vals[c][k] for c in ("vx", "vy", "p", "txx", "txy", "tyy")})
    return row


def _write_fields(rundir, sim: Simulation, pvd, index: int) -> None:
    from .vtk import fields_for_output, write_vtu
    d = rundir.path / "fields"
    d.mkdir(exist_ok=True)
    mesh, pdata, cdata = fields_for_output(sim.stepper, sim.state)
    name = f"fields_{index:05d}.vtu"
    write_vtu(d / name, mesh, pdata, cdata, time=sim.state.t)
    pvd.add(sim.state.t, d / name)


def save_state(path, sim: Simulation) -> None:
    """Write the current state (unknowns, vertices, previous level) atomically as .npz."""
    import io
    st = sim.state
    buf = io.BytesIO()
    np.savez(buf, t=st.t, step=st.step, U=st.U, X=st.X,
             U_prev=st.U if st.U_prev is None else st.U_prev,
             X_prev=st.X if st.X_prev is None else st.X_prev,
             dt_prev=np.nan if st.dt_prev is None else st.dt_prev, dt=sim.dt)
    atomic_write_bytes(path, buf.getvalue())


def run(case: Case, rundir, quiet: bool = False) -> dict:
    """Run a case into ``rundir`` (a :class:`~almansi.rundir.RunDirectory`); return the summary."""
    wall0 = _time.perf_counter()
    rundir.write_resolved(case)
    sim = Simulation(case)
    outputs = output_times(case).tolist()
    stop = case.channel.stop_time
    events = sorted(set(outputs) | {stop}) if stop is not None and stop < case.time.t_end \
        else outputs
    outputs = set(outputs)
    max_area_err = 0.0
    status, message = "completed", ""
    from .vtk import PvdCollection
    pvd = PvdCollection(rundir.path / "run.pvd")
    n_fields = 0
    if case.output.fields_interval > 0:
        _write_fields(rundir, sim, pvd, 0)
        n_fields = 1
    probes = rundir.timeseries(_probe_columns(case), name="probes.csv") if case.output.probes else None
    with rundir.timeseries(sim.columns()) as ts:
        index = 0
        try:
            for t_ev in events:
                sim.advance_to(t_ev)
                if stop is not None and abs(t_ev - stop) < 1e-12:
                    sim.restart_history()
                if t_ev not in outputs:
                    continue
                row = sim.row(wall0)
                ts.append(row)
                _write_shapes(rundir, index, sim)
                if probes is not None:
                    probes.append(_probe_row(sim))
                index += 1
                # fields at the first output time at or after each multiple of the interval
                fi = case.output.fields_interval
                if fi > 0 and sim.state.t >= n_fields * fi * (1 - 1e-9):
                    _write_fields(rundir, sim, pvd, n_fields)
                    n_fields = int(np.floor(sim.state.t / fi * (1 + 1e-9))) + 1
                for k in range(len(case.particles)):
                    max_area_err = max(max_area_err, abs(row[f"p{k}_area_error"]))
                if not quiet:
                    shape = "  ".join(f"D{k} {row[f'p{k}_D']:.5f} phi{k} {row[f'p{k}_phi']:6.2f}"
                                      for k in range(len(case.particles)))
                    print(f"t = {sim.state.t:9.4f}  step {sim.state.step:6d}  dt {row['dt']:.2e}  "
                          f"newton {row['newton_iterations']:2d}  {shape}",
                          file=sys.stderr, flush=True)
        except SolverFailure as exc:
            status, message = "failed", str(exc)
            save_state(rundir.path / "last_good_state.npz", sim)
            if case.output.fields_interval > 0:
                _write_fields(rundir, sim, pvd, n_fields)
            message += f" (last good state at t = {sim.state.t:.6g} in last_good_state.npz)"
    if probes is not None:
        probes.close()
    final = sim.row(wall0)
    particles = [{key: final[f"p{k}_{key}"] for key in
                  ("x", "x_unwrapped", "y", "u", "v", "a", "b", "phi", "D", "area",
                   "area_error")}
                 | {"max_abs_area_error": max_area_err}
                 for k in range(len(case.particles))]
    summary = dict(almansi_version=__version__, status=status, message=message,
                   final_time=sim.state.t, steps=sim.state.step,
                   rejected_steps=sim.rejected, remeshes=sim.remeshes,
                   wall_seconds=_time.perf_counter() - wall0,
                   newton_iterations=sim.newton_iterations,
                   factorizations=sim.newton.total_factorizations,
                   mesh=dict(triangles=int(sim.problem.mesh.n_triangles),
                             unknowns=int(sim.problem.n)),
                   particles=particles)
    if not case.particles:
        summary["couette_error_l2"] = final["couette_error_l2"]
    rundir.write_summary(summary)
    if case.output.plots:
        from .plots import plot_run, plot_snapshot
        plot_run(rundir.path)
        plot_snapshot(rundir.path / "plots" / "snapshot.png", sim.stepper, sim.state)
    if status == "failed":
        raise SolverFailure(message)
    return summary
