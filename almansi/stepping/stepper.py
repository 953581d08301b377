"""Implicit ALE time steps of the monolithic problem.

One step from t^n to t^{n+1} = t^n + dt solves, with the scheme's coefficients
(a0, a1, a2), the residual of :class:`~almansi.physics.problem.FlowProblem` on the mesh at
t^{n+1} whose vertices satisfy

    a0 x^{n+1} + a1 x^n + a2 x^{n-1} = v_m^{n+1}(v^{n+1}, x^{n+1})

(:mod:`almansi.geometry.ale`).  Two treatments of the geometry:

``predicted`` (default)
    the flow is solved on vertices extrapolated from the previous levels (second order,
    so the geometry error is O(dt^3) per step), with the mesh velocity the scheme gives
    for those positions; then the vertices are set from the converged velocity by the
    relation above.  Newton sees a fixed geometry and converges at its own rate.
``implicit``
    the vertices are updated inside the Newton iteration from the latest iterate (a
    fixed point folded into modified Newton), so the whole step is implicit; slower,
    since the Jacobian does not know the shape sensitivity.

In both, the surface at t^{n+1} moves with the normal velocity of the material at
t^{n+1}, which conserves the particle's area.
A step whose Newton iteration fails or whose mesh inverts raises :class:`StepRejected`
and leaves the state untouched, so the caller can retry it smaller.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from almansi.geometry.ale import MeshMotion, node_velocity
from almansi.geometry.curved import folded_elements, surface_midpoints
from almansi.physics.problem import FlowProblem
from almansi.geometry.mesh import signed_areas
from almansi.solve.newton import NewtonSolver
from almansi.solve.regularize import stokes_shift
from almansi.config.registry import GEOMETRY_MODES
from almansi.stepping.schemes import scheme
from almansi.errors import NewtonFailure, StepRejected


#: Steps between two refactorizations of the mesh-motion operator: its k = 1/area
#: Laplacian changes slowly with the geometry.
MOTION_REFACTOR_EVERY = 10


@dataclass(frozen=True, eq=False)
class State:
    t: float
    step: int
    U: np.ndarray                      # (N,) unknowns at t
    X: np.ndarray                      # (n_v, 2) vertices at t
    U_prev: np.ndarray | None = None   # at the previous time level
    X_prev: np.ndarray | None = None
    dt_prev: float | None = None


@dataclass
class StepInfo:
    dt: float
    newton_iterations: int
    factorizations: int


class Stepper:
    """Takes implicit steps of ``problem``; moves the mesh when it has particles.

    Parameters
    ----------
    problem : the problem on the current mesh.
    newton : the nonlinear solver; its linear solver (a
        :class:`~almansi.solve.interface.LinearSolver`) is given the problem's ordering
        hints.
    scheme_name : time scheme (``time.scheme``).
    geometry : ``"predicted"`` or ``"implicit"`` (``solver.geometry``, module docstring).
    surface_relax, surface_normals, base_spacing, gap_elements, max_turn : the mesh
        motion's, see :class:`~almansi.geometry.ale.MeshMotion`.

    Every parameter is required: the values are the case's (:mod:`almansi.config.schema`).
    """

    def __init__(self, problem: FlowProblem, newton: NewtonSolver, *, scheme_name: str,
                 geometry: str, surface_relax: float, surface_normals: str, base_spacing,
                 gap_elements: float, max_turn: float):
        if geometry not in GEOMETRY_MODES:
            raise ValueError(f"unknown geometry mode '{geometry}' (valid: {', '.join(GEOMETRY_MODES)})")
        self.geometry = geometry
        self.refactor_every = MOTION_REFACTOR_EVERY
        self.problem = problem
        self.newton = newton
        newton.linear.set_coordinates(**problem.ordering_hints())
        # Re = 0: a pseudo-mass on the solid's velocity rows, in the factored matrix only
        self.jacobian_shift = stokes_shift(problem)
        self.scheme_name = scheme_name
        self.coeffs = scheme(scheme_name)
        self.moving = problem.mesh.n_particles > 0
        self.motion = (MeshMotion(problem.mesh, relax_time=surface_relax,
                                  normals=surface_normals, base_spacing=base_spacing,
                                  gap_elements=gap_elements, max_turn=max_turn)
                       if self.moving else None)
        m = problem.mesh
        self._vel_slots = (m.vel_dof, m.n_vel + m.vel_dof)

    def initial_state(self) -> State:
        """At rest, with the walls already moving (started impulsively at t = 0), so that
        the first levels of the history are consistent with the boundary data."""
        U = np.zeros(self.problem.n)
        self.problem.impose(U, 0.0)
        return State(t=0.0, step=0, U=U, X=self.problem.mesh.vertices.copy())

    # ------------------------------------------------------------------ helpers
    def nodal_velocity(self, U: np.ndarray) -> np.ndarray:
        """Velocity at every P2 node, ``(n_n, 2)``."""
        return np.stack([U[self._vel_slots[0]], U[self._vel_slots[1]]], axis=1)

    def mesh_velocity_vector(self, w_vertices, mesh, levels=None, coeffs=None):
        """The mesh velocity in the velocity slots of an unknown vector.  Midpoints
        move with the mean of their vertices; on curved surfaces a surface midpoint is a
        function of the vertices, and its velocity is the scheme's derivative
        ``a0 x(X^{n+1}) + a1 x(X^n) + a2 x(X^{n-1})`` of its positions at the time
        ``levels`` (X^{n+1}, X^n, X^{n-1}) with ``coeffs`` (a0, a1, a2)."""
        wn = node_velocity(mesh, w_vertices)
        if mesh.curved and levels is not None:
            mids = np.concatenate(mesh.surface_mid)
            wn[mids] = sum(a * np.vstack([surface_midpoints(X[s]) for s in mesh.surfaces])
                           for a, X in zip(coeffs, levels))
        Wm = np.zeros(self.problem.n)
        Wm[self._vel_slots[0]] = wn[:, 0]
        Wm[self._vel_slots[1]] = wn[:, 1]
        return Wm

    # ------------------------------------------------------------------ the step
    def step(self, state: State, dt: float, guess: np.ndarray | None = None,
             X_guess: np.ndarray | None = None) -> tuple[State, StepInfo]:
        """Step ``state`` by ``dt``.

        ``guess`` is the first Newton iterate and ``X_guess`` the predicted vertex
        positions (default for both: linear extrapolation of the last two levels).
        """
        prob = self.problem
        a0, a1, a2 = self.coeffs(dt, state.dt_prev)
        U_prev = state.U if state.U_prev is None else state.U_prev
        hist = a1 * state.U + a2 * U_prev
        t_new = state.t + dt
        U = self._extrapolate(state, dt, state.U, state.U_prev) if guess is None else guess.copy()
        prob.impose(U, t_new)
        f0 = self.newton.total_factorizations
        topo = prob.mesh
        if not self.moving:
            assemble = lambda V, jac=True: prob.assemble(V, t_new, a0, hist, jacobian=jac)
        else:
            Xn = state.X
            Xp = Xn if state.X_prev is None else state.X_prev
            # the k = 1/area Laplacian changes slowly: refresh it every few steps
            if state.step % self.refactor_every == 0 or not self.motion.ready:
                self.motion.refactor(topo.with_vertices(Xn))

            def positions(V, X):
                """Vertices at t_new from the scheme and v_m(V) evaluated on geometry X."""
                w = self.motion.velocity(topo.with_vertices(X), self.nodal_velocity(V))
                return (w - a1 * Xn - a2 * Xp) / a0, w

            if self.geometry == "implicit":
                geo = {"X": positions(U, Xn)[0]}

                def assemble(V, jac=True):
                    X, w = positions(V, geo["X"])
                    geo["X"] = X
                    Wm = self.mesh_velocity_vector(w, topo, (X, Xn, Xp), (a0, a1, a2))
                    return prob.assemble(V, t_new, a0, hist, Wm, vertices=X, jacobian=jac)
            else:
                X_pred = (self._extrapolate(state, dt, state.X, state.X_prev)
                          if X_guess is None else X_guess)
                geo = {"X": X_pred}
                Wm = self.mesh_velocity_vector(a0 * X_pred + a1 * Xn + a2 * Xp, topo,
                                                (X_pred, Xn, Xp), (a0, a1, a2))
                assemble = lambda V, jac=True: prob.assemble(V, t_new, a0, hist, Wm,
                                                             vertices=X_pred, jacobian=jac)
        try:
            stats = self.newton.solve(assemble, U, id(prob.pattern), shift=self.jacobian_shift)
        except NewtonFailure as exc:
            raise StepRejected(f"Newton failed at t = {t_new:.6g} (dt = {dt:.3g}): {exc}") from exc
        X_new = state.X
        if self.moving:
            X_new, _ = positions(U, geo["X"])
            if np.any(signed_areas(X_new, topo.triangles) <= 0):
                raise StepRejected(f"the mesh inverts at t = {t_new:.6g} (dt = {dt:.3g})")
            if topo.curved and folded_elements(topo, X_new):
                raise StepRejected(f"a curved surface triangle folds at t = {t_new:.6g} "
                                   f"(dt = {dt:.3g})")
        new = State(t=t_new, step=state.step + 1, U=U, X=X_new, U_prev=state.U,
                    X_prev=state.X, dt_prev=dt)
        return new, StepInfo(dt, stats.iterations, self.newton.total_factorizations - f0)

    @staticmethod
    def _extrapolate(state: State, dt: float, now: np.ndarray, prev: np.ndarray | None):
        if prev is None:
            return now.copy()
        return now + (dt / state.dt_prev) * (now - prev)

    def mesh_at(self, state: State):
        """The mesh at a state's time."""
        return self.problem.mesh.with_vertices(state.X) if self.moving else self.problem.mesh
