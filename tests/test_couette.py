"""Couette flow: exact to round-off, with and without a same-fluid particle region."""
import numpy as np
import pytest

import builders
from almansi.physics.exact import startup, steady
from almansi.physics.problem import FlowProblem
from almansi.geometry.meshgen import ParticleShape

L, H = 4.0, 2.0
WALL = lambda x, y, t: np.stack([y - H / 2, 0 * y], 1)


@pytest.mark.parametrize("Re", [0.0, 5.0])
@pytest.mark.parametrize("particle", [False, True])
def test_couette_exact(Re, particle):
    shapes = [ParticleShape.circle((2.0, 1.0), 0.8, 24)] if particle else []
    mesh = builders.channel_mesh(L, H, shapes, far_size=0.3, grading=0.3)
    prob = FlowProblem(mesh, Re, wall_velocity=WALL)
    U, _ = prob.solve_steady(builders.newton(tol=1e-13))
    vel = prob.dofs.velocity(U)[mesh.vel_dof]
    y = mesh.nodes[:, 1]
    assert np.abs(vel[:, 0] - steady(y, H)).max() < 1e-12
    assert np.abs(vel[:, 1]).max() < 1e-12
    p = prob.dofs.pressure(U)
    assert np.abs(p).max() < 1e-10
    if particle:
        # both sides of the surface carry their own pressure: the jump is zero
        inside = p[mesh.p_region == 1]
        assert inside.size > len(mesh.surfaces[0])
        assert np.abs(inside).max() < 1e-10


def test_pressure_is_discontinuous_space_at_particle_surface():
    mesh = builders.channel_mesh(L, H, [ParticleShape.circle((2.0, 1.0), 0.8, 24)],
                        far_size=0.4, grading=0.3)
    surf = mesh.surfaces[0]
    # every surface vertex carries exactly two pressure DOFs, one per side
    counts = np.bincount(mesh.p_vertex, minlength=mesh.vertices.shape[0])
    assert np.all(counts[surf] == 2)
    off = np.setdiff1d(np.arange(mesh.vertices.shape[0]), surf)
    periodic_copies = mesh.node_master[off] != off
    assert np.all(counts[off[~periodic_copies]] == 1)


def test_startup_series_matches_its_pde():
    # u_t = u_yy / Re and the initial state at rest
    y = np.linspace(0, H, 41)[1:-1]
    Re, t, dt, dy = 2.0, 0.3, 1e-5, 1e-4
    ut = (startup(y, t + dt, H, Re) - startup(y, t - dt, H, Re)) / (2 * dt)
    uyy = (startup(y + dy, t, H, Re) - 2 * startup(y, t, H, Re) + startup(y - dy, t, H, Re)) / dy ** 2
    assert np.allclose(ut, uyy / Re, atol=2e-4)
    assert np.abs(startup(y, 1e-7, H, Re)).max() < 2e-2


def test_initial_shear_flow_is_steady_and_unstresses_a_particle():
    """With channel.initial_flow = "shear" the developed Couette flow is already the
    solution (error at round-off), and a particle starting in it deforms at once
    instead of waiting for the flow to reach it."""
    from almansi.config import case_from_dict
    from almansi.simulation import Simulation
    case = case_from_dict({"flow": {"Re": 50.0}, "channel": {"H": 2.0, "L": 2.0,
                           "initial_flow": "shear", "particle_free": True}, "mesh": {"far_size": 0.5},
                           "time": {"t_end": 1.0, "dt": 0.1}})
    sim = Simulation(case)
    sim.advance_to(1.0)
    assert sim.row(0.0)["couette_error_l2"] < 1e-10
    particle = {"flow": {"Re": 5.0, "Ca": 0.2}, "channel": {"H": 4.0, "L": 4.0},
                "particles": [{"center": [2.0, 2.0]}], "mesh": {"surface_nodes": 32,
                "far_size": 0.6}, "time": {"t_end": 0.2, "dt": 0.01},
                "start": {"shape": "circle"}}
    D = {}
    for start in ("rest", "shear"):
        particle["channel"]["initial_flow"] = start
        sim = Simulation(case_from_dict(particle))
        if start == "shear":
            y = sim.problem.mesh.nodes[:, 1]
            u = sim.stepper.nodal_velocity(sim.state.U)
            assert np.max(np.abs(u[:, 0] - (y - 2.0))) < 1e-14 and not u[:, 1].any()
        sim.advance_to(0.2)
        D[start] = sim.row(0.0)["p0_D"]
    # at Re = 5 the flow from rest reaches the particle only after ~ Re (H/2)^2 / pi^2
    assert D["shear"] > 2 * D["rest"]
