"""The checks of a case that involve several of its keys (each key's own rule is in
:mod:`almansi.config.schema`): time-step bounds against each other, options that exclude
each other, probes inside the channel, and every particle clear of the walls, of the
periodic boundary and of the particles before it by ``mesh.min_gap`` diameters.
"""
from __future__ import annotations

import math

from almansi.config.motion import check_wall_motion
from almansi.config.schema import SURFACE_NODES_MAX, SURFACE_NODES_REASON, Case, ParticleConfig
from almansi.errors import CaseError


def check_case(case: Case) -> None:
    """The checks that involve several keys of a case.

    Parameters
    ----------
    case : Case
        A case whose keys each passed their own rule.

    Raises
    ------
    CaseError
        On the first problem, one line ``<source>: <key>: <what is wrong>``.
    """
    src = case.source
    if case.time.dt > case.time.t_end:
        raise CaseError(f"{src}: time.dt: must be <= time.t_end ({case.time.t_end!r}), "
                        f"got {case.time.dt!r}")
    if case.time.dt_min > case.time.dt_max:
        raise CaseError(f"{src}: time.dt_min: must be <= time.dt_max ({case.time.dt_max!r}), "
                        f"got {case.time.dt_min!r}")
    if case.mesh.curved_surfaces and case.experimental.surface_term:
        raise CaseError(f"{src}: experimental.surface_term: not available with "
                        "mesh.curved_surfaces = true (the surface term is written for "
                        "straight edges)")
    start = case.mesh.surface_nodes * case.mesh.startup_refine
    if start > SURFACE_NODES_MAX:
        raise CaseError(f"{src}: mesh.startup_refine: the start-up surface would have "
                        f"{start:g} nodes (surface_nodes x startup_refine), more than "
                        f"{SURFACE_NODES_MAX}: {SURFACE_NODES_REASON}")
    check_wall_motion(case)
    if case.start.shape == "tank_treading":
        if case.start.from_run is not None:
            raise CaseError(f"{src}: start.shape: 'tank_treading' and start.from_run both "
                            "say what the run starts from; give one")
        if case.channel.wall_motion == "oscillatory":
            raise CaseError(f"{src}: start.shape: 'tank_treading' is the steady state of "
                            "steady shear, not of channel.wall_motion = 'oscillatory'")
    H, L = case.channel.H, case.channel.L
    for i, (x, y) in enumerate(case.output.probes):
        if not (0.0 <= x <= L and 0.0 <= y <= H):
            raise CaseError(f"{src}: output.probes: point {i} ({x!r}, {y!r}) is outside the "
                            f"channel [0, {L!r}] x [0, {H!r}]")
    if not case.particles and not case.channel.particle_free:
        raise CaseError(f"{src}: particles: the case has no [[particles]]; add one, or set "
                        "channel.particle_free = true for a channel flow without particles")
    if case.particles and case.channel.particle_free:
        raise CaseError(f"{src}: channel.particle_free: true, but the case has "
                        f"{len(case.particles)} [[particles]]")
    for i, p in enumerate(case.particles):
        _check_particle(case, i, p)


def _check_particle(case: Case, i: int, p: ParticleConfig) -> None:
    """Particle ``i`` against the walls, the period and the particles before it."""
    src, H, L, min_gap = case.source, case.channel.H, case.channel.L, case.mesh.min_gap
    (x, y), d = p.center, p.diameter
    if not 0.0 <= x < L:
        raise CaseError(f"{src}: particles[{i}].center: x = {x!r} is outside [0, L) "
                        f"with channel.L = {L!r}")
    if y - d / 2 <= 0.0:
        raise CaseError(f"{src}: particles[{i}].center: particle crosses the wall y = 0 "
                        f"(center y = {y!r}, diameter {d!r})")
    if y + d / 2 >= H:
        raise CaseError(f"{src}: particles[{i}].center: particle crosses the wall y = H = "
                        f"{H!r} (center y = {y!r}, diameter {d!r})")
    g_min = min_gap * d * (1 - 1e-9)       # a gap of exactly min_gap is fine
    if min(y - d / 2, H - y - d / 2) < g_min:
        wall = "y = 0" if y - d / 2 < H - y - d / 2 else f"y = H = {H!r}"
        raise CaseError(f"{src}: particles[{i}].center: the gap to the wall {wall} is "
                        f"{min(y - d / 2, H - y - d / 2) / d:.3g} diameters, below "
                        f"mesh.min_gap = {min_gap:g}, the thinnest gap the mesh resolves")
    if d >= L:
        raise CaseError(f"{src}: particles[{i}].diameter: must be < channel.L = {L!r} "
                        f"(the particle would touch its periodic image), got {d!r}")
    for j in range(i):
        q = case.particles[j]
        dist, wrapped = periodic_distance(p.center, q.center, L)
        how = " across the periodic boundary" if wrapped else ""
        if dist < (d + q.diameter) / 2:
            raise CaseError(f"{src}: particles[{i}].center: overlaps particles[{j}]{how} "
                            f"(center distance {dist:.6g} < {(d + q.diameter) / 2:.6g})")
        gap = dist - (d + q.diameter) / 2
        if gap < min_gap * min(d, q.diameter) * (1 - 1e-9):
            raise CaseError(f"{src}: particles[{i}].center: the gap to particles[{j}]{how} "
                            f"is {gap / min(d, q.diameter):.3g} diameters, below "
                            f"mesh.min_gap = {min_gap:g}, the thinnest gap the mesh resolves")


def periodic_distance(a, b, L: float) -> tuple[float, bool]:
    """Distance between points ``a`` and ``b`` in a domain periodic in x with period ``L``.

    Parameters
    ----------
    a, b : (float, float)
        Points (x, y).
    L : float
        Period in x.

    Returns
    -------
    distance : float
        Distance to the nearest periodic image of ``b``.
    wrapped : bool
        True when that image is not ``b`` itself.
    """
    dx = a[0] - b[0]
    shift = L * round(dx / L)
    return math.hypot(dx - shift, a[1] - b[1]), shift != 0.0
