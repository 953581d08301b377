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
from .remesh import needs_remesh, project_state, remesh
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

    def _stepper(self) -> Stepper:
        c = self.case
        return Stepper(self.problem, self.newton, c.time.scheme, geometry=c.solver.geometry,
                       surface_relax=c.mesh.surface_relax)

    # ------------------------------------------------------------------ remeshing
    def maybe_remesh(self) -> bool:
        """Regenerate the mesh and project the state when the moved mesh has degraded."""
        m = self.case.mesh
        if not self.stepper.moving or (m.remesh_min_angle <= 0 and m.remesh_radius_ratio <= 0):
            return False
        bad, _ = needs_remesh(self.stepper.mesh_at(self.state), m.remesh_min_angle,
                              m.remesh_radius_ratio)
        if not bad:
            return False
        self.remesh_now()
        return True

    def remesh_now(self) -> None:
        """Remesh from the current surfaces, project, and restart the time scheme."""
        m = self.case.mesh
        new_mesh = remesh(self.problem, self.state, m.far_size, m.grading, m.wall_size)
        new_problem = build_problem(self.case, new_mesh)
        U = project_state(self.problem, self.state, new_problem)
        new_problem.impose(U, self.state.t)
        self.problem = new_problem
        self.newton.invalidate()
        self.stepper = self._stepper()
        self.state = State(t=self.state.t, step=self.state.step, U=U,
                           X=new_mesh.vertices.copy())
        self.history = deque([self.state], maxlen=3)
        self._err_slots = self._error_slots()
        self._surface = np.concatenate(new_mesh.surfaces)
        self.remeshes += 1

    # ------------------------------------------------------------------ error control
    def _error_slots(self):
        prob = self.problem
        n_flow = 2 * prob.dofs.n_vel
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
            self.state = new
            self.history.append(new)
            self.newton_iterations += info.newton_iterations
            self.last_info = info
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
        for k, d in enumerate(particle_diagnostics(mesh, vel, self.areas0)):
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
                  ("x", "y", "u", "v", "a", "b", "phi", "D", "area", "area_error")}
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
