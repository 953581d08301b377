"""Couette flow: exact to round-off, with and without a same-fluid particle region."""
import numpy as np
import pytest

from almansi.couette import startup, steady
from almansi.flow import FlowProblem
from almansi.linsolve import make_solver
from almansi.meshgen import ParticleShape, channel_mesh
from almansi.newton import NewtonSolver

L, H = 4.0, 2.0
WALL = lambda x, y, t: np.stack([y - H / 2, 0 * y], 1)


@pytest.mark.parametrize("Re", [0.0, 5.0])
@pytest.mark.parametrize("particle", [False, True])
def test_couette_exact(Re, particle):
    shapes = [ParticleShape.circle((2.0, 1.0), 0.8, 24)] if particle else []
    mesh = channel_mesh(L, H, shapes, far_size=0.3, grading=0.3)
    prob = FlowProblem(mesh, Re, wall_velocity=WALL)
    U, _ = prob.solve_steady(NewtonSolver(make_solver("superlu"), tol=1e-13))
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
    mesh = channel_mesh(L, H, [ParticleShape.circle((2.0, 1.0), 0.8, 24)],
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
