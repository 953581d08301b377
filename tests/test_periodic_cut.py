"""The winding periodic cut: found between the particles of a dense suspension, meshed
with the same nodes on both sides, exact for Couette flow, run, projected, checkpointed;
the straight cut wherever one is clear."""
import numpy as np
import pytest

import builders
from almansi.config import case_from_dict
from almansi.errors import CaseError
from almansi.geometry import cut as C
from almansi.geometry.mesh import signed_areas
from almansi.geometry.meshgen import MeshError, ParticleShape, case_mesh, initial_cut
from almansi.geometry.quality import min_angles
from almansi.physics.exact import steady
from almansi.physics.problem import FlowProblem


def suspension(count, H, seed, nodes=32, **extra):
    return case_from_dict({"channel": {"H": H},
                           "suspension": {"count": count, "area_fraction": 0.3, "seed": seed},
                           "mesh": {"surface_nodes": nodes}} | extra, source="s.toml")


def circles(case, nodes):
    return [ParticleShape.circle(p.center, p.diameter, nodes).points for p in case.particles]


def covered(polys, L):
    """Whether the particles' x-extents cover the whole period (no straight cut)."""
    from almansi.geometry.gaps import choose_cut
    try:
        choose_cut(polys, L, 0.0, keep_if=np.inf)
    except ValueError:
        return True
    return False


def test_the_cut_of_thirty_particles_at_area_fraction_0_3():
    case = suspension(30, 8.0, 1)
    L, H = case.channel.L, case.channel.H
    polys = circles(case, 32)
    assert covered(polys, L)
    clearance = np.pi / 32
    x0, cut = C.place_cut(polys, L, H, x0=0.0, keep_if=0.05, clearance=clearance)
    assert cut is not None and x0 == cut[0, 0]
    # a graph over y from wall to wall with bounded slope
    assert cut[0, 1] == 0.0 and cut[-1, 1] == H and np.all(np.diff(cut[:, 1]) > 0)
    assert C.max_slope(cut) <= C.MAX_SLOPE + 1e-12
    # no particle crossed, the clearance kept (finely sampled, both sides of the cell)
    field = C.SignedDistance(polys, L)
    for shift in (0.0, L):
        pts = C.sample_polyline(cut + [shift, 0.0], clearance / 50)
        assert field(pts).min() >= clearance * (1 - 1e-9)
    # every particle wraps into the cell whole, and its vertices keep the clearance in x
    wrapped, _ = C.wrap_polygons(polys, L, x0, cut)
    for P in wrapped:
        assert C.inside_cell(P, L, cut=cut)
        r = P[:, 0] - C.cut_x(cut, P[:, 1])
        assert r.min() >= clearance * (1 - 1e-9) and L - r.max() >= clearance * (1 - 1e-9)


def test_a_clear_straight_cut_is_kept_and_a_blocked_one_moves_straight():
    P = ParticleShape.circle((2.0, 1.0), 0.8, 24).points
    assert C.place_cut([P], 4.0, 2.0, x0=0.0, keep_if=0.4, clearance=0.1) == (0.0, None)
    x0, cut = C.place_cut([P - [2.0, 0.0]], 4.0, 2.0, x0=0.0, keep_if=0.4, clearance=0.1)
    assert cut is None and x0 == pytest.approx(2.0)


def test_no_room_for_any_cut_is_a_clear_error():
    # a zigzag row of particles across the whole period, 0.018 apart: their x-extents
    # overlap (no straight cut), and no path through the gaps
    centers = [(0.5 + i, 1.25 + 0.5 * (i % 2)) for i in range(6)]
    polys = [ParticleShape.circle(c, 1.1, 32).points for c in centers]
    with pytest.raises(MeshError, match="no periodic cut"):
        C.place_cut(polys, 6.0, 3.0, clearance=0.1)
    case = case_from_dict({"channel": {"H": 3.0, "L": 6.0},
                           "particles": [{"center": list(c), "diameter": 1.1} for c in centers],
                           "mesh": {"surface_nodes": 32}}, source="row.toml")
    with pytest.raises(CaseError, match="row.toml: no periodic cut"):
        initial_cut(case)


def forced_cut(L, H):
    """A winding polyline for a particle-free (or sparse) channel."""
    return np.array([[0.3, 0.0], [0.3, 0.4], [0.9, 1.0], [0.9, 1.3], [0.5, 1.7], [0.5, H]])


def assert_valid_periodic_mesh(mesh):
    assert np.all(signed_areas(mesh) > 0)
    assert min_angles(mesh).min() > 20.0
    n = mesh.nodes.shape[0]
    copies = np.flatnonzero(mesh.node_master != np.arange(n))
    masters = mesh.node_master[copies]
    # every right-side node is its left partner shifted by exactly the period
    assert copies.size > 0
    assert np.abs(mesh.nodes[copies] - mesh.nodes[masters] - [mesh.L, 0.0]).max() < 1e-12
    tol = 1e-9 * max(mesh.L, mesh.H)
    left = np.abs(mesh.nodes[:, 0] - mesh.cut_x(mesh.nodes[:, 1])) < tol
    right = np.abs(mesh.nodes[:, 0] - mesh.cut_x(mesh.nodes[:, 1]) - mesh.L) < tol
    assert np.array_equal(np.flatnonzero(right), np.sort(copies))
    assert np.array_equal(np.sort(masters), np.flatnonzero(left))
    # the mesh covers the cell: its area is L H
    assert signed_areas(mesh).sum() == pytest.approx(mesh.L * mesh.H, rel=1e-12)


@pytest.mark.parametrize("particle", [False, True])
def test_couette_flow_is_exact_with_a_winding_cut_as_with_a_straight_one(particle):
    L, H = 4.0, 2.0
    shapes = [ParticleShape.circle((2.4, 1.0), 0.8, 24)] if particle else []
    wall = lambda x, y, t: np.stack([y - H / 2, 0 * y], 1)
    errors = {}
    for name, cut in (("straight", None), ("winding", forced_cut(L, H))):
        mesh = builders.channel_mesh(L, H, shapes, far_size=0.3, grading=0.3, cut=cut)
        if cut is not None:
            assert_valid_periodic_mesh(mesh)
        prob = FlowProblem(mesh, 0.0, wall_velocity=wall)
        U, _ = prob.solve_steady(builders.newton(tol=1e-13))
        vel = prob.dofs.velocity(U)[mesh.vel_dof]
        errors[name] = max(np.abs(vel[:, 0] - steady(mesh.nodes[:, 1], H)).max(),
                           np.abs(vel[:, 1]).max(), np.abs(prob.dofs.pressure(U)).max())
    assert errors["straight"] < 1e-10 and errors["winding"] < 1e-10


def test_a_particle_across_a_winding_cut_is_refused():
    with pytest.raises(MeshError, match="winding periodic cut"):
        builders.channel_mesh(4.0, 2.0, [ParticleShape.circle((0.9, 1.0), 0.6, 24)],
                              cut=forced_cut(4.0, 2.0))


def test_wrapping_and_sides_follow_the_cut():
    L, H = 4.0, 2.0
    cut = forced_cut(L, H)
    mesh = builders.channel_mesh(L, H, [], far_size=0.4, grading=0.3, cut=cut)
    rng = np.random.default_rng(3)
    p = np.column_stack([rng.uniform(-10, 10, 200), rng.uniform(0, H, 200)])
    w = mesh.wrap(p)
    c = mesh.cut_x(w[:, 1])
    assert np.all((w[:, 0] >= c) & (w[:, 0] < c + L))
    assert np.allclose(np.mod(w[:, 0] - p[:, 0] + 0.5 * L, L), 0.5 * L, atol=1e-12)
    side = mesh.on_sides(mesh.vertices)
    assert np.array_equal(np.flatnonzero(side), np.flatnonzero(
        mesh.on_sides(mesh.vertices + [0.0, 0.0])))
    assert side.sum() == 2 * np.count_nonzero(
        np.abs(mesh.vertices[:, 0] - mesh.cut_x(mesh.vertices[:, 1])) < 1e-9)


def test_projection_onto_a_mesh_with_another_cut_keeps_a_smooth_field():
    """A periodic quadratic-in-y, smooth-in-x velocity moved from a straight-cut mesh to a
    winding-cut one: the P2 interpolation error of a smooth field, nothing at the cut."""
    from almansi.geometry.remesh import RemeshPlan
    from almansi.physics.projection import Projector
    L, H = 4.0, 2.0
    shapes = [ParticleShape.circle((2.4, 1.0), 0.8, 24)]
    old = builders.channel_mesh(L, H, shapes, far_size=0.3, grading=0.3)
    cut = forced_cut(L, H)
    new = builders.channel_mesh(L, H, shapes, far_size=0.3, grading=0.3, cut=cut)
    po, pn = FlowProblem(old, 0.0), FlowProblem(new, 0.0)

    def field(mesh, n):
        _, rep = np.unique(mesh.vel_dof, return_index=True)
        x, y = mesh.nodes[rep, 0], mesh.nodes[rep, 1]
        U = np.zeros(n)
        nv = mesh.n_vel
        U[:nv] = y * (H - y) * np.cos(2 * np.pi * x / L)
        U[nv:2 * nv] = np.sin(2 * np.pi * x / L)
        return U
    plan = RemeshPlan(x0=new.x0, polygons=tuple(s.points for s in shapes),
                      shifts=np.zeros(1, np.int64), kept=(True,), cut=cut)
    proj = Projector(po, old.vertices, pn, plan)
    U = proj.unknowns(field(old, po.n))
    exact = field(new, pn.n)
    nv = new.n_vel
    err = np.abs(U[:2 * nv] - exact[:2 * nv])
    assert err.max() < 2e-3
    # the side nodes of the new mesh: no worse than the interior
    _, rep = np.unique(new.vel_dof, return_index=True)
    on = new.on_sides(new.nodes[rep])
    assert on.any() and err[:nv][on].max() <= 2 * err[:nv].max()


def test_a_dense_suspension_runs_on_a_winding_cut_and_checkpoints_it(tmp_path):
    """Five particles at area fraction 0.3 in H = 4 (L = 3.27): their x-extents cover the
    period; a few steps at Re = 0 on the winding cut keep every particle's area, and a
    checkpoint restores the cut and continues."""
    from almansi.simulation import Simulation
    from almansi.simulation.checkpoint import load, save, snapshot
    case = suspension(5, 4.0, 5, nodes=24, flow={"Re": 0.0, "Ca": 0.2},
                      time={"t_end": 1.0, "dt": 0.01}, output={"plots": False})
    assert covered(circles(case, 24), case.channel.L)
    sim = Simulation(case)
    mesh = sim.problem.mesh
    assert mesh.cut is not None
    assert_valid_periodic_mesh(mesh)
    for _ in range(3):
        sim.advance_to(sim.state.t + sim.dt)
    m = sim.stepper.mesh_at(sim.state)
    assert sim.problem.mesh is mesh                          # no remesh: the same topology
    side = mesh.on_sides(mesh.vertices)
    assert np.array_equal(m.on_sides(m.vertices), side)
    assert np.abs(m.vertices[side] - mesh.vertices[side]).max() < 1e-12   # the sides stay
    area = lambda g: np.array([np.sum(signed_areas(g)[g.region == k + 1])
                               for k in range(g.n_particles)])
    # as on a straight cut (one particle, 24 nodes, the same three steps: 4.9e-5)
    assert np.abs(area(m) / area(mesh) - 1).max() < 2e-4
    save(tmp_path / "c.npz", snapshot(sim))
    back = Simulation.restore(case, load(tmp_path / "c.npz"))
    assert np.array_equal(back.problem.mesh.cut, mesh.cut)
    assert np.array_equal(back.problem.mesh.node_master, mesh.node_master)
    sim.advance_to(sim.state.t + sim.dt)
    back.advance_to(back.state.t + back.dt)
    assert np.array_equal(sim.state.U, back.state.U)


def test_a_remesh_keeps_a_clear_winding_cut_and_replaces_a_blocked_one():
    from almansi.geometry.remesh import plan_remesh
    case = suspension(5, 4.0, 5, nodes=24)
    mesh = case_mesh(case)
    base = [np.pi * p.diameter / 24 for p in case.particles]
    # kept while it keeps the asked clearance (a remesh asks for half a diameter, and so
    # places a fresh winding cut in the current gaps)
    plan = plan_remesh(mesh, base_spacing=base, gap_elements=4.0, cut_clearance=0.05,
                       max_turn=0.0, resample=False)
    assert plan.cut is mesh.cut and plan.reason == ""
    # every particle moved by a third of a diameter along x (their gaps kept): the old cut
    # now crosses them, and a new one is placed, every particle inside its cell
    X = mesh.vertices.copy()
    surf = np.concatenate(mesh.surfaces)
    X[surf] += [0.33, 0.0]
    moved = mesh.with_vertices(X)
    assert C.clearance_of([X[s] for s in mesh.surfaces], mesh.L, mesh.H, cut=mesh.cut) < 0
    plan = plan_remesh(moved, base_spacing=base, gap_elements=4.0, cut_clearance=0.5,
                       max_turn=0.0, resample=False)
    assert plan.cut is not None and plan.cut is not mesh.cut and "winding" in plan.reason
    for Q in plan.polygons:
        assert C.inside_cell(Q, mesh.L, plan.x0, plan.cut)
    new = builders.remesh(moved, X, plan=plan)
    assert_valid_periodic_mesh(new)
    for k, Q in enumerate(plan.polygons):
        assert np.array_equal(new.vertices[new.surfaces[k]], Q)
