"""What a case makes before it runs: the monolithic problem on a mesh, the linear solver,
the wall motion (its rate, strain and the step limit it sets) and the schedule of output
times.

Every value comes from the case (:mod:`almansi.config.schema`, the only home of defaults).
"""
from __future__ import annotations

import math

import numpy as np

from almansi.config import Case, motion
from almansi.geometry.meshgen import case_mesh
from almansi.physics.constitutive import law
from almansi.physics.exact import startup
from almansi.physics.oscillatory import channel_velocity
from almansi.physics.problem import FlowProblem, Solid
from almansi.simulation.initial import start_deformations
from almansi.solve.interface import make_solver


def wall_speed_at(case: Case, t: float) -> float:
    """The shear rate of the walls at time ``t``: the upper wall moves at ``H/2`` times
    it, the lower one at minus that (:mod:`almansi.config.motion`: steady
    ``channel.wall_speed``, 0 after ``channel.stop_time``, or gamma0 omega cos(omega t))."""
    return motion.shear_rate(case.channel, t)


def wall_strain_at(case: Case, t: float) -> float:
    """The strain of the channel at time ``t``, the integral of :func:`wall_speed_at`."""
    return motion.strain(case.channel, t)


def max_step(case: Case) -> float:
    """The largest step of a run: ``time.dt_max``, and with oscillatory walls at most
    ``1 / STEPS_PER_PERIOD`` of their period, so that the step control, which at Re = 0
    without particles has no error to see, still resolves the wall motion."""
    return min(case.time.dt_max, motion.period(case.channel) / motion.STEPS_PER_PERIOD)


def couette_profile(case: Case, t: float):
    """The exact velocity ``u(y)`` at time ``t`` of the case's channel without particles.

    From rest the Couette start-up at ``wall_speed`` (:mod:`almansi.physics.exact`), from
    ``initial_flow = "shear"`` the developed linear profile; once the walls have stopped,
    minus the start-up delayed to ``stop_time`` (the equation is linear).  Oscillatory
    walls: the channel flow of :mod:`almansi.physics.oscillatory`.

    Parameters
    ----------
    case : Case
    t : float

    Returns
    -------
    callable
        ``y (array) -> u (array)``.
    """
    c, Re = case.channel, case.flow.Re
    if c.wall_motion == "oscillatory":
        return lambda y: channel_velocity(y, t, c.H, Re, c.strain_amplitude, c.frequency)
    if c.initial_flow == "shear":            # already developed: stays linear
        moving = lambda y: c.wall_speed * (y - 0.5 * c.H)
    else:
        moving = lambda y: startup(y, t, c.H, Re, c.wall_speed)
    if c.wall_motion == "stop" and t > c.stop_time:
        return lambda y: moving(y) - startup(y, t - c.stop_time, c.H, Re, c.wall_speed)
    return moving


def linear_solver(case: Case):
    """The linear solver of a case's Newton iteration (``machine.linear_solver``, and for
    SuperLU ``machine.factor_precision``; PARDISO always factors in double)."""
    m = case.machine
    opts = {"precision": m.factor_precision} if m.linear_solver == "superlu" else {}
    return make_solver(m.linear_solver, **opts)


def build_problem(case: Case, mesh=None) -> FlowProblem:
    """The monolithic problem of a case on ``mesh`` (default: the case's initial mesh)."""
    c = case.channel
    mesh = case_mesh(case, start_deformations(case)) if mesh is None else mesh
    wall = lambda x, y, t: np.stack([wall_speed_at(case, t) * (y - 0.5 * c.H),
                                     np.zeros_like(y)], axis=1)
    solid = None
    if case.particles:
        lw = law(case.flow.law)
        solid = Solid(ca=tuple(case.particle_ca(i) for i in range(len(case.particles))),
                      lower=lw.lower, upper=lw.upper, supg=case.experimental.supg,
                      cip=case.solver.stress_jump_penalty,
                      surface_term=case.experimental.surface_term, trace=case.solver.stress_trace,
                      viscosity=case.flow.viscosity_ratio)
    return FlowProblem(mesh, case.flow.Re, wall_velocity=wall, solid=solid)


def output_times(case: Case) -> np.ndarray:
    """Output times in order: every ``output.interval``, and ``t_end``."""
    n = int(math.floor(case.time.t_end / case.output.interval + 1e-9))
    t = list(case.output.interval * np.arange(1, n + 1))
    if not t or t[-1] < case.time.t_end * (1 - 1e-12):
        t.append(case.time.t_end)
    return np.array(t)


def output_events(case: Case) -> tuple[list[float], set[float]]:
    """The times a run stops at, in order (output times and the wall stop), and the set of
    output times among them."""
    outputs = output_times(case).tolist()
    stop = case.channel.stop_time
    events = sorted(set(outputs) | {stop}) if stop is not None and stop < case.time.t_end \
        else outputs
    return events, set(outputs)
