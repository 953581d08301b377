"""Remeshing and projection of the state onto a new mesh."""
import time

import numpy as np
import pytest

import builders
from almansi.config import case_from_dict
from almansi.physics.problem import FlowProblem
from almansi.geometry.locate import TriangleLocator
from almansi.geometry.mesh import signed_areas
from almansi.geometry.meshgen import ParticleShape, case_mesh
from almansi.geometry.remesh import needs_remesh
from almansi.geometry.shape import fit_ellipse, polygon_area_centroid
from almansi.physics.projection import project_state
from almansi.simulation import build_problem
from almansi.stepping.stepper import State

L, H, CENTER, DIAM = 4.0, 2.0, np.array([2.0, 1.0]), 0.8


def make_problem(mesh):
    return FlowProblem(mesh, 0.0, solid=builders.solid((0.2,)))


def base_mesh(far_size=0.3, grading=0.3, n=40):
    return builders.channel_mesh(L, H, [ParticleShape.circle(CENTER, DIAM, n)],
                        far_size=far_size, grading=grading)


def ellipse_map(vertices, D=0.2, r0=0.5 * DIAM, r1=0.95):
    """Area-preserving stretch to an ellipse of deformation D inside r0 (about CENTER),
    blended smoothly to the identity at r1; the walls and sides do not move."""
    d = vertices - CENTER                                             # (n, 2)
    r = np.linalg.norm(d, axis=1)
    s = np.clip((r1 - r) / (r1 - r0), 0.0, 1.0)
    w = s * s * (3 - 2 * s)                                           # smoothstep
    sx = np.sqrt((1 + D) / (1 - D))
    A = np.array([sx, 1 / sx])
    return CENTER + d * (1 + w[:, None] * (A - 1))


def deformed_state(problem, U=None):
    mesh = problem.mesh
    X = ellipse_map(mesh.vertices)
    assert np.all(signed_areas(X, mesh.triangles) > 0)
    return State(t=0.0, step=0, U=np.zeros(problem.n) if U is None else U, X=X)


# ------------------------------------------------------------------ filling and reading
def fill(problem, X, fu, fp, ftau):
    """Unknowns from analytic fields on the mesh at vertices X.

    fu(x (m,2)) -> (m,2); fp(x, region) -> (m,); ftau(x) -> (m,3)."""
    mesh = problem.mesh.with_vertices(X)
    U = np.zeros(problem.n)
    nv = mesh.n_vel
    _, rep = np.unique(mesh.vel_dof, return_index=True)
    u = fu(mesh.nodes[rep])
    U[:nv], U[nv:2 * nv] = u[:, 0], u[:, 1]
    for r in np.unique(mesh.p_region):
        sel = np.flatnonzero(mesh.p_region == r)
        U[2 * nv + sel] = fp(mesh.vertices[mesh.p_vertex[sel]], r)
    st = problem.stress
    U[st.offset:st.offset + st.n] = ftau(mesh.nodes[st.node]).ravel()
    return U


def velocity_at_nodes(problem, U):
    m = problem.mesh
    return np.stack([U[m.vel_dof], U[m.n_vel + m.vel_dof]], axis=1)     # (n_n, 2)


def pressure(problem, U):
    return U[2 * problem.mesh.n_vel:2 * problem.mesh.n_vel + problem.mesh.n_p]


def stress(problem, U):
    st = problem.stress
    return U[st.offset:st.offset + st.n].reshape(-1, 3)


def remesh_and_project(problem, state, far_size, grading):
    new_mesh = builders.remesh(problem.mesh, state.X, far_size=far_size, grading=grading)
    new_problem = make_problem(new_mesh)
    return new_problem, project_state(problem, state, new_problem)


def pressure_dof(mesh, vertex, region):
    return np.flatnonzero((mesh.p_vertex == vertex) & (mesh.p_region == region))[0]


# ------------------------------------------------------------------ (a) exactness
def quad_u(x):
    X, Y = x[:, 0], x[:, 1]
    return np.stack([0.5 + 0.3 * Y - 0.4 * Y ** 2,                      # periodic (no x)
                     0.1 + 0.2 * X - 0.3 * Y + 0.05 * X ** 2 - 0.1 * X * Y + 0.2 * Y ** 2],
                    axis=1)


def lin_p(x, region):
    if region == 0:
        return 1.0 + 0.3 * x[:, 0] - 0.2 * x[:, 1]
    return 5.0 + 0.7 * x[:, 0] + 0.1 * x[:, 1]


def quad_tau(x):
    X, Y = x[:, 0], x[:, 1]
    return np.stack([1 + X - 2 * Y + 0.5 * X * X,
                     -0.2 + 0.3 * X * Y + Y * Y,
                     0.7 - X + 0.1 * Y - 0.4 * X * X + 0.2 * X * Y], axis=1)


def test_projection_reproduces_polynomials():
    old = make_problem(base_mesh(0.3, 0.3))
    state = deformed_state(old)
    state = State(t=0.0, step=0, U=fill(old, state.X, quad_u, lin_p, quad_tau), X=state.X)
    new, Un = remesh_and_project(old, state, 0.2, 0.2)
    nm = new.mesh
    assert nm.n_triangles != old.mesh.n_triangles
    # the x-dependent parts are not periodic: check away from the periodic sides
    inner = (nm.nodes[:, 0] > nm.x0 + 0.7) & (nm.nodes[:, 0] < nm.x0 + nm.L - 0.7)
    u = velocity_at_nodes(new, Un)
    exact = quad_u(nm.nodes)
    assert np.max(np.abs(u[:, 0] - exact[:, 0])) < 1e-12
    assert np.max(np.abs(u[inner, 1] - exact[inner, 1])) < 1e-12
    p = pressure(new, Un)
    xp = nm.vertices[nm.p_vertex]
    for r in (0, 1):
        sel = (nm.p_region == r) & (xp[:, 0] > nm.x0 + 0.7) & (xp[:, 0] < nm.x0 + nm.L - 0.7)
        assert np.count_nonzero(sel) > 10
        assert np.max(np.abs(p[sel] - lin_p(xp[sel], r))) < 1e-12
    tau = stress(new, Un)
    assert np.max(np.abs(tau - quad_tau(nm.nodes[new.stress.node]))) < 1e-12


# ------------------------------------------------------------------ (b) kept surface nodes
def test_surface_nodes_keep_values_on_each_side():
    old = make_problem(base_mesh(0.3, 0.3))
    rng = np.random.default_rng(1)
    state = deformed_state(old, rng.standard_normal(old.n))
    new, Un = remesh_and_project(old, state, 0.22, 0.25)
    om, nm = old.mesh, new.mesh
    so, sn = om.surfaces[0], nm.surfaces[0]
    assert np.array_equal(nm.vertices[sn], state.X[so])
    no = np.concatenate([so, om.surface_mid[0]])
    nn = np.concatenate([sn, nm.surface_mid[0]])
    assert np.array_equal(velocity_at_nodes(new, Un)[nn], velocity_at_nodes(old, state.U)[no])
    p_old, p_new = pressure(old, state.U), pressure(new, Un)
    for vo, vn in zip(so, sn):
        for r in (0, 1):
            assert p_new[pressure_dof(nm, vn, r)] == p_old[pressure_dof(om, vo, r)]
        # the two sides really are different values
        assert p_new[pressure_dof(nm, vn, 0)] != p_new[pressure_dof(nm, vn, 1)]
    to = np.full(om.nodes.shape[0], -1)
    to[old.stress.node] = np.arange(old.stress.node.size)
    tn = np.full(nm.nodes.shape[0], -1)
    tn[new.stress.node] = np.arange(new.stress.node.size)
    assert np.all(to[no] >= 0) and np.all(tn[nn] >= 0)
    assert np.array_equal(stress(new, Un)[tn[nn]], stress(old, state.U)[to[no]])


# ------------------------------------------------------------------ (c) nothing moving
def test_remesh_at_rest_keeps_the_shape():
    case = case_from_dict({"particles": [{"center": [8.0, 4.0]}],
                           "mesh": {"far_size": 1.0, "surface_nodes": 64},
                           "start": {"shape": "circle"}})
    problem = build_problem(case)
    mesh = problem.mesh
    U = fill(problem, mesh.vertices,
             lambda x: np.stack([np.sin(x[:, 1]), np.cos(np.pi * x[:, 0] / 8) * x[:, 1]], 1),
             lambda x, r: np.cos(x[:, 0]) + r, lambda x: np.stack([x[:, 0], x[:, 1], x[:, 0] * x[:, 1]], 1))
    state = State(t=0.0, step=0, U=U, X=mesh.vertices.copy())
    m = case.mesh
    new_mesh = builders.remesh(mesh, state.X, case=case)
    s0, s1 = mesh.vertices[mesh.surfaces[0]], new_mesh.vertices[new_mesh.surfaces[0]]
    assert np.array_equal(s0, s1)
    assert abs(fit_ellipse(s1).D - fit_ellipse(s0).D) < 1e-6
    assert abs(polygon_area_centroid(s1)[0] - polygon_area_centroid(s0)[0]) < 1e-6
    assert fit_ellipse(s1).D == fit_ellipse(s0).D
    # same inputs give the same mesh, and the projection is then the identity
    assert np.array_equal(new_mesh.vertices, case_mesh(case).vertices)
    new_problem = FlowProblem(new_mesh, case.flow.Re, wall_velocity=problem.wall_velocity,
                              solid=problem.solid)
    Un = project_state(problem, state, new_problem)
    assert Un.shape == U.shape
    assert np.max(np.abs(Un - U)) < 1e-12


# ------------------------------------------------------------------ (d) repeated cycles
def smooth_u(x):
    X, Y = x[:, 0], x[:, 1]
    k = 2 * np.pi / L
    return np.stack([np.sin(np.pi * Y / H) * np.cos(k * X), 0.3 * np.sin(k * X) * Y * (H - Y)], 1)


def smooth_p(x, region):
    if region == 0:
        return np.cos(2 * np.pi * x[:, 0] / L) * x[:, 1]
    return 2.0 + np.sin(3 * x[:, 0]) + x[:, 1] ** 2


def smooth_tau(x):
    X, Y = x[:, 0] - CENTER[0], x[:, 1] - CENTER[1]
    return np.stack([np.exp(X) * np.cos(2 * Y), np.sin(3 * X * Y), np.cos(2 * X) + Y ** 3], 1)


def field_errors(problem, U):
    m = problem.mesh
    eu = np.max(np.abs(velocity_at_nodes(problem, U) - smooth_u(m.nodes)))
    p, xp = pressure(problem, U), m.vertices[m.p_vertex]
    ep = max(np.max(np.abs(p[m.p_region == r] - smooth_p(xp[m.p_region == r], r)))
             for r in (0, 1))
    et = np.max(np.abs(stress(problem, U) - smooth_tau(m.nodes[problem.stress.node])))
    return eu, ep, et


@pytest.mark.slow
def test_repeated_remesh_cycles_do_not_drift():
    """100 remeshes in a row, each with other element sizes (so the meshes differ, as
    after motion; remeshing with unchanged inputs would give the same mesh)."""
    problem = make_problem(base_mesh(0.3, 0.3, n=48))
    X = ellipse_map(problem.mesh.vertices)
    state = State(t=0.0, step=0, U=fill(problem, X, smooth_u, smooth_p, smooth_tau), X=X)
    surf0 = X[problem.mesh.surfaces[0]]
    D0, A0 = fit_ellipse(surf0).D, polygon_area_centroid(surf0)[0]
    assert abs(D0 - 0.2) < 1e-9
    p_max = [np.max(np.abs(pressure(problem, state.U)[problem.mesh.p_region == r]))
             for r in (0, 1)]
    rng = np.random.default_rng(4)
    errors = []
    for i in range(100):
        far, g = rng.uniform(0.2, 0.3), rng.uniform(0.25, 0.4)
        problem, U = remesh_and_project(problem, state, far, g)
        state = State(t=0.0, step=0, U=U, X=problem.mesh.vertices.copy())
        errors.append(field_errors(problem, U))
        for r in (0, 1):          # P1 interpolation creates no new pressure extrema
            assert np.max(np.abs(pressure(problem, U)[problem.mesh.p_region == r])) \
                <= p_max[r] + 1e-12
    surf = state.X[problem.mesh.surfaces[0]]
    assert np.array_equal(surf, surf0)
    dD = abs(fit_ellipse(surf).D - D0) / D0
    dA = abs(polygon_area_centroid(surf)[0] - A0) / A0
    # relative to the field amplitudes (about 1, 2 and 2.5)
    scale = np.array([1.0, 2.0, 2.5])
    e1, e10, e100 = (np.array(errors[i]) / scale for i in (0, 9, 99))
    print(f"\n100 cycles: relative drift D {dD:.2e}, area {dA:.2e}; relative max nodal "
          f"error (u, p, tau) after 1 cycle {e1}, 10 cycles {e10}, 100 cycles {e100}")
    assert dD < 1e-3 and dA < 1e-3
    assert np.all(np.isfinite(e100))
    assert e100[0] < 0.05 and e100[2] < 0.01 and e100[1] < 1.0


# ------------------------------------------------------------------ (e) point location
@pytest.fixture(scope="module")
def loc_mesh():
    return base_mesh(0.3, 0.3)


def reconstruct(mesh, tri, bary):
    return np.einsum("mk,mkd->md", bary, mesh.vertices[mesh.triangles[tri]])


def test_locate_random_points_and_mask(loc_mesh):
    m = loc_mesh
    loc = TriangleLocator(m.vertices, m.triangles)
    rng = np.random.default_rng(2)
    pts = rng.uniform([0, 0], [L, H], (5000, 2))
    tri, bary = loc.locate(pts)
    assert np.all(tri >= 0) and np.all(bary >= 0)
    assert np.allclose(bary.sum(1), 1.0)
    assert np.max(np.abs(reconstruct(m, tri, bary) - pts)) < 1e-12
    inside = np.linalg.norm(pts - CENTER, axis=1) < 0.5 * DIAM * 0.95
    outside = np.linalg.norm(pts - CENTER, axis=1) > 0.5 * DIAM * 1.05
    tri_p, bary_p = loc.locate(pts[inside], m.region == 1)
    assert np.all(m.region[tri_p] == 1)
    assert np.max(np.abs(reconstruct(m, tri_p, bary_p) - pts[inside])) < 1e-12
    tri_f, _ = loc.locate(pts[outside], m.region == 0)
    assert np.all(m.region[tri_f] == 0)
    assert np.array_equal(tri_f, tri[outside])       # the containing triangle is unique here


def test_locate_vertices_edges_and_outside(loc_mesh):
    m = loc_mesh
    loc = TriangleLocator(m.vertices, m.triangles)
    n_v = m.vertices.shape[0]
    tri, bary = loc.locate(m.vertices)
    assert np.all(np.any(m.triangles[tri] == np.arange(n_v)[:, None], axis=1))
    assert np.max(np.abs(reconstruct(m, tri, bary) - m.vertices)) < 1e-12
    assert np.allclose(bary.max(1), 1.0, atol=1e-12)
    tri, bary = loc.locate(m.nodes[n_v:])
    assert np.max(np.abs(reconstruct(m, tri, bary) - m.nodes[n_v:])) < 1e-12
    assert np.allclose(np.sort(bary, 1), [0, 0.5, 0.5], atol=1e-12)
    # surface vertices seen from each side
    s = m.surfaces[0]
    for r in (0, 1):
        tri, bary = loc.locate(m.vertices[s], m.region == r)
        assert np.all(m.region[tri] == r)
        assert np.all(np.any(m.triangles[tri] == s[:, None], axis=1))
    # just outside the particle, asking for particle triangles: nearest one, clamped
    out = CENTER + (m.vertices[s] - CENTER) * (1 + 1e-3)
    tri, bary = loc.locate(out, m.region == 1)
    assert np.all(m.region[tri] == 1) and np.all(bary >= 0)
    assert np.allclose(bary.sum(1), 1.0)
    assert np.max(np.linalg.norm(reconstruct(m, tri, bary) - out, axis=1)) < 2e-3 * DIAM
    assert loc.n_far > 0
    # outside the whole domain
    far = np.array([[-0.5, 1.0], [L + 0.3, 0.2]])
    tri, bary = loc.locate(far)
    got = reconstruct(m, tri, bary)
    assert np.all(bary >= 0) and got[0, 0] < 0.5 and got[1, 0] > L - 0.5
    # nothing allowed
    tri, _ = loc.locate(far, np.zeros(m.n_triangles, dtype=bool))
    assert np.all(tri == -1)


def test_locate_speed():
    m = builders.channel_mesh(16, 8, [ParticleShape.circle((8, 4), 1.0, 150)],
                     far_size=0.25, grading=0.2)
    assert m.n_triangles > 10000
    pts = np.random.default_rng(3).uniform([0, 0], [16, 8], (50000, 2))
    TriangleLocator(m.vertices, m.triangles).locate(pts[:10])        # compile
    t0 = time.perf_counter()
    loc = TriangleLocator(m.vertices, m.triangles)
    tri, bary = loc.locate(pts)
    elapsed = time.perf_counter() - t0
    assert np.max(np.abs(reconstruct(m, tri, bary) - pts)) < 1e-11
    assert elapsed < 1.0


# ------------------------------------------------------------------ (f) quality trigger
def test_needs_remesh_flags_bad_triangles(loc_mesh):
    m = loc_mesh
    flag, reason = needs_remesh(m, **builders.remesh_criteria())
    assert not flag and reason == ""
    surf = set(m.surfaces[0].tolist())
    v = m.vertices
    for t in np.flatnonzero(m.region == 0):
        a, b, c = m.triangles[t]
        x, y = v[a]
        if a not in surf and 0.1 < x < L - 0.1 and 0.1 < y < H - 0.1:
            break
    target = 0.5 * (v[b] + v[c])
    squashed = v.copy()
    squashed[a] = v[a] + 0.97 * (target - v[a])
    flag, reason = needs_remesh(m.with_vertices(squashed), **builders.remesh_criteria())
    assert flag and reason
    inverted = v.copy()
    inverted[a] = v[a] + 1.3 * (target - v[a])
    flag, reason = needs_remesh(m.with_vertices(inverted), **builders.remesh_criteria())
    assert flag and "inverted" in reason


def test_needs_remesh_flags_a_large_area_change(loc_mesh):
    """A uniform squeeze keeps every angle-based measure of a graded mesh acceptable
    but shrinks every triangle by the same factor."""
    from almansi.geometry.mesh import signed_areas
    m = loc_mesh
    a0 = signed_areas(m)
    squeezed = m.with_vertices(m.vertices * [0.5, 0.5])
    only_area = dict(min_angle=0.0, min_radius_ratio=0.0, areas0=a0)
    flag, reason = needs_remesh(squeezed, **only_area, max_area_change=3.0)
    assert flag and "4-fold" in reason
    assert not needs_remesh(squeezed, **only_area, max_area_change=5.0)[0]
    assert not needs_remesh(squeezed, **only_area, max_area_change=0.0)[0]


# ------------------------------------------------------------------ a failed remesh
def test_a_remesh_the_mesher_cannot_make_is_retried_then_stops_cleanly(monkeypatch):
    """When `triangle` cannot keep a surface's edges (MeshError; seen at Re = 100 when a
    sharpening tip crowded its nodes), the remesh is made again with every surface
    redistributed; when that fails too the run stops with a SolverFailure, its state
    the last good one, instead of crashing."""
    from almansi.errors import MeshError, SolverFailure
    from almansi.simulation import Simulation, remeshing

    case = case_from_dict({"particles": [{"center": [8.0, 4.0]}],
                           "mesh": {"far_size": 1.0, "surface_nodes": 32},
                           "start": {"shape": "circle"}})
    sim = Simulation(case)
    real = remeshing._new_mesh
    calls = []

    def first_fails(s, resample_all):
        calls.append(resample_all)
        if len(calls) == 1:
            raise MeshError("surface 0 is not a loop of mesh edges (4 edges missing)")
        return real(s, resample_all)
    monkeypatch.setattr(remeshing, "_new_mesh", first_fails)
    sim.remesh_now("forced")
    assert calls == [False, True] and sim.remeshes == 1
    assert "every surface redistributed after a failed remesh" in sim.last_remesh_reason

    def always_fails(s, resample_all):
        raise MeshError("surface 0 is not a loop of mesh edges (4 edges missing)")
    monkeypatch.setattr(remeshing, "_new_mesh", always_fails)
    before = sim.state
    with pytest.raises(SolverFailure, match="the remesh at t = 0 failed: surface 0"):
        sim.remesh_now("forced")
    assert sim.state is before and sim.remeshes == 1
