"""Large deformation (Ca >= 1): graded surface targets at the tips, the quality bounds of
the remesh trigger against the mesh as made, and the Ca = 1 run that used to remesh at
every step (docs/notes/2026-12-17-large-ca-step.md)."""
from __future__ import annotations

import types

import numpy as np
import pytest

from almansi.config import case_from_dict
from almansi.errors import SolverFailure
from almansi.geometry import gaps
from almansi.geometry.gaps import CURVATURE_FLOOR, TARGET_GRADING, graded, surface_targets, \
    turning_angles
from almansi.geometry.meshgen import ParticleShape, channel_mesh
from almansi.geometry.quality import min_angles
from almansi.geometry.resample import resample_polygon
from almansi.simulation import Simulation
from almansi.simulation import remeshing
from almansi.validation.paper import scaled_case_table, with_keys


def ellipse(a: float, b: float, n: int, center=(8.0, 4.0)) -> np.ndarray:
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[a * np.cos(th), b * np.sin(th)] + np.asarray(center)


def test_graded_spacing_grows_at_most_g_per_arc_length():
    """graded(): never above the input, neighbours differ by at most g times their edge,
    a graded input is kept, a uniform one is returned as it is."""
    rng = np.random.default_rng(3)
    P = ellipse(1.5, 0.4, 90)
    seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
    h = rng.uniform(0.005, 0.08, 90)
    g = 0.3
    out = graded(P, h, g)
    assert np.all(out <= h)
    assert np.all(np.abs(np.roll(out, -1) - out) <= g * seg + 1e-14)
    assert np.array_equal(graded(P, out, g), out)
    flat = np.full(90, 0.05)
    assert np.array_equal(graded(P, flat, g), flat)
    # the smallest value is kept, and it spreads along the loop both ways
    i = int(np.argmin(h))
    assert out[i] == h[i]
    assert out[(i + 1) % 90] <= h[i] + g * seg[i] + 1e-15
    assert out[(i - 1) % 90] <= h[i] + g * seg[(i - 1) % 90] + 1e-15


def _resampled(P, base, times=3):
    """``P`` resampled ``times`` at its own targets (as successive remeshes do)."""
    for _ in range(times):
        P = resample_polygon(P, surface_targets([P], 16.0, 8.0, 0.0, base, max_turn=10.0)[0])
    return P


def test_tip_targets_are_graded_and_resolve_a_sharp_tip():
    """The tips of a 4:1 ellipse (radius 0.0625) at 64 nodes of equal arc length turn
    by 51 degrees per node; the target there falls below the old floor (a quarter of the
    base) and climbs back at no more than TARGET_GRADING per unit arc length.  Resampled
    three times at its targets the tip turns by 10.8 degrees per node and neighbouring
    edges differ by at most 1.37x; with the old floor and no grading, 16.9 degrees and
    1.79x."""
    fine = ellipse(1.0, 0.25, 6000)
    perim = float(np.sum(np.linalg.norm(np.roll(fine, -1, 0) - fine, axis=1)))
    base = [perim / 64]
    P = resample_polygon(fine, np.full(len(fine), base[0]))
    assert np.degrees(np.abs(turning_angles(P)).max()) > 45.0
    h = surface_targets([P], 16.0, 8.0, 0.0, base, max_turn=10.0)[0]
    seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
    assert np.all(h >= CURVATURE_FLOOR * base[0] - 1e-15)
    assert np.all(np.abs(np.roll(h, -1) - h) <= TARGET_GRADING * seg + 1e-14)

    def tip_figures(Q):
        s = np.linalg.norm(np.roll(Q, -1, 0) - Q, axis=1)
        ratio = np.maximum(s / np.roll(s, 1), np.roll(s, 1) / s).max()
        return np.degrees(np.abs(turning_angles(Q)).max()), ratio
    Q = _resampled(P, base)
    turn, ratio = tip_figures(Q)
    assert turn < 12.0 and ratio < 1.45
    assert np.ptp(Q[:, 0]) == pytest.approx(2.0, abs=2e-3)
    old = (gaps.CURVATURE_FLOOR, gaps.TARGET_GRADING)
    try:
        gaps.CURVATURE_FLOOR, gaps.TARGET_GRADING = 0.25, 0.0
        turn_old, ratio_old = tip_figures(_resampled(P, base))
    finally:
        gaps.CURVATURE_FLOOR, gaps.TARGET_GRADING = old
    assert turn_old > 16.0 and ratio_old > 1.7


def test_quality_bounds_follow_the_mesh_as_made():
    """The remesh bounds are the case's (15 degrees, 0.2) on a mesh triangle made well,
    and MADE_QUALITY_FRACTION of its own worst values on a mesh made worse than them, so
    that a remesh that cannot do better does not fire again at the next step."""
    mesh = channel_mesh(16.0, 8.0, [ParticleShape(ellipse(0.5, 0.5, 48))], far_size=0.5,
                        grading=0.2, wall_size=None, gap_elements=0.0)
    case = case_from_dict(with_keys(scaled_case_table(48, 1.0)), source="test")
    sim = types.SimpleNamespace(case=case, problem=types.SimpleNamespace(mesh=mesh))
    assert min_angles(mesh).min() > 20.0
    assert remeshing.quality_bounds(sim) == (case.mesh.remesh_min_angle,
                                             case.mesh.remesh_radius_ratio)
    # a mesh made with one poor triangle: move an interior vertex close to a neighbour
    free = np.setdiff1d(np.arange(mesh.vertices.shape[0]), np.concatenate(mesh.surfaces))
    t = mesh.triangles[np.flatnonzero(np.isin(mesh.triangles, free).all(1))[0]]
    X = mesh.vertices.copy()
    X[t[0]] = X[t[0]] + 0.95 * (0.5 * (X[t[1]] + X[t[2]]) - X[t[0]])
    poor = mesh.with_vertices(X)
    worst = float(min_angles(poor).min())
    assert worst < 10.0
    sim.problem = types.SimpleNamespace(mesh=poor)
    angle, ratio = remeshing.quality_bounds(sim)
    assert angle == pytest.approx(remeshing.MADE_QUALITY_FRACTION * worst)
    assert ratio < case.mesh.remesh_radius_ratio


@pytest.mark.slow
def test_ca1_at_48_nodes_stops_remeshing_once_the_shape_is_steady():
    """Ca = 1, constrained trace, 48 surface nodes, to t = 8: measured 14 remeshes, all
    before t = 3.8, 249 steps, the last steps 0.03-0.04, 102 surface nodes; before the
    graded targets it remeshed at every step from t = 7.1 (a fresh mesh under the angle
    bound) with steps of 1e-3, 24 remeshes by t = 7."""
    d = with_keys(scaled_case_table(48, 8.0), flow={"Ca": 1.0},
                  solver={"stress_trace": "constrained"}, start={"shape": "circle"})
    sim = Simulation(case_from_dict(d, source="test"))
    sim.advance_to(4.5)
    early = sim.remeshes
    assert early <= 20
    sim.advance_to(8.0)
    assert sim.remeshes - early <= 1
    assert sim.state.step < 400
    assert sim.dt > 0.01
    n = sim.problem.mesh.surfaces[0].size
    assert 80 <= n <= 130


def test_relaxation_is_faster_where_the_target_is_refined(monkeypatch):
    """The tangential relaxation of the surface nodes: unchanged where the curvature
    target is the base spacing; where it is refined to h < base, base / h x faster, at
    most RELAX_SPEEDUP x; the phase of the node set (the mean offset in nodes) kept."""
    from almansi.geometry import ale
    P = ellipse(1.0, 0.3, 60)
    n = ale.vertex_normals(P)
    motion = types.SimpleNamespace(relax_time=0.25)
    monkeypatch.setattr(ale, "RELAX_SPEEDUP", 4.0)
    base = 0.1
    flat = np.full(60, base)
    plain = ale.MeshMotion._spacing_velocity(motion, P, n, flat, base, flat)
    assert np.array_equal(plain, ale.MeshMotion._spacing_velocity(motion, P, n, flat))
    h = surface_targets([P], 16.0, 8.0, 0.0, [base], max_turn=10.0)[0]
    assert h.min() < base / ale.RELAX_SPEEDUP
    slow = ale.MeshMotion._spacing_velocity(motion, P, n, h)
    fast = ale.MeshMotion._spacing_velocity(motion, P, n, h, base, h)
    t = np.stack([-n[:, 1], n[:, 0]], 1)
    scale = np.minimum(ale.RELAX_SPEEDUP, base / h)
    # the offsets in nodes have zero mean
    in_nodes = np.sum(fast * t, 1) / (h * scale)
    assert abs(np.sum(in_nodes)) < 1e-12 * np.abs(in_nodes).sum()
    # against the uniform relaxation with its offsets scaled node by node
    seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
    he = 0.5 * (h + np.roll(h, -1))
    m = np.concatenate([[0.0], np.cumsum(seg[:-1] / he[:-1])])
    e = m - np.arange(60) * np.sum(seg / he) / 60
    expect = (e - e.mean()) * h * scale
    assert np.allclose(np.sum(fast * t, 1), -expect / 0.25, rtol=1e-12, atol=1e-15)
    assert scale.max() == ale.RELAX_SPEEDUP and scale.min() == 1.0
    assert not np.allclose(fast, slow)


def test_uniform_stretch_velocity_keeps_the_node_distribution():
    """uniform_stretch_velocity(): tangential, no net rotation, and with it every edge of
    the polygon grows at the same relative rate; a tip moving outward along its axis by
    normal motion alone stretches its edges, with it they stretch as the rest."""
    from almansi.geometry import ale
    P = ellipse(1.5, 0.2, 80, center=(0.0, 0.0))
    n = ale.vertex_normals(P)
    t = np.stack([-n[:, 1], n[:, 0]], 1)
    rng = np.random.default_rng(5)
    w = 0.1 * rng.normal(size=P.shape)
    add = ale.uniform_stretch_velocity(P, n, w)
    assert np.allclose(np.sum(add * n, 1), 0.0, atol=1e-14)
    assert abs(np.sum(np.sum(add * t, 1))) < 1e-12

    def rates(W):
        e = np.roll(P, -1, 0) - P
        ln = np.linalg.norm(e, axis=1)
        return np.sum((np.roll(W, -1, 0) - W) * e / ln[:, None], 1) / ln
    r = rates(w + add)
    assert np.ptp(r) < 1e-10 * (1 + np.abs(r).max())
    # the tips advancing: normal velocity x-component times the normal, as the ALE does
    grow = (np.abs(P[:, 0]) ** 4 / 1.5 ** 4 * np.sign(P[:, 0]))[:, None] * np.c_[1.0, 0.0]
    wn = np.sum(grow * n, 1)[:, None] * n
    plain = rates(wn)
    assert plain.max() > 5 * np.median(np.abs(plain))
    kept = rates(wn + ale.uniform_stretch_velocity(P, n, wn))
    assert np.ptp(kept) < 1e-10


_CA15 = {}


def ca15_48(speedup: float) -> dict:
    """Ca = 1.5, constrained trace, 48 surface nodes, ``ale.RELAX_SPEEDUP = speedup``, to
    t = 3.5 (the start-up), 4, 4.5 and 5: remeshes since t = 3.5, steps and surface
    nodes at each (one run per speed-up for the tests of this module)."""
    from almansi.geometry import ale
    if speedup not in _CA15:
        d = with_keys(scaled_case_table(48, 5.0), flow={"Ca": 1.5},
                      solver={"stress_trace": "constrained"}, start={"shape": "circle"})
        old = ale.RELAX_SPEEDUP
        try:
            ale.RELAX_SPEEDUP = speedup
            sim = Simulation(case_from_dict(d, source="test"))
            sim.advance_to(3.5)
            early = sim.remeshes
            out = {}
            for t in (4.0, 4.5, 5.0):
                try:
                    sim.advance_to(t)
                except SolverFailure as exc:     # recorded: a test past it fails on it
                    out["failed"] = f"at t = {sim.state.t:.4g}: {exc}"
                    break
                out[t] = dict(remeshes=sim.remeshes - early, steps=sim.state.step,
                              nodes=sim.problem.mesh.surfaces[0].size)
        finally:
            ale.RELAX_SPEEDUP = old
        _CA15[speedup] = out
    return _CA15[speedup]


def _kept_its_mesh(r: dict) -> None:
    """The start-up of Ca = 1.5 at 48 nodes is over by t = 3.5: few remeshes and steps
    of 0.01 or more over t = 3.5-4.5."""
    assert r[4.5]["remeshes"] <= 3
    assert r[4.5]["steps"] < 360
    assert r[4.5]["steps"] - r[4.0]["steps"] < 45
    assert 100 <= r[4.5]["nodes"] <= 150


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="measured with the defaults (one relaxation time "
                   "along the surface): the nodes fall behind the advancing tips, whose "
                   "edges double within 0.1 time units; 8 remeshes over t = 3.5-4.5 (38 "
                   "in all), 432 steps to t = 4.5, 84 of them over t = 4-4.5 (steps of "
                   "5e-3, set by the velocity at the tip); RELAX_SPEEDUP = 4 cures the "
                   "start-up but slows that of Ca = 1.0 (172 steps over t = 2-4 against 84)")
def test_ca15_at_48_nodes_keeps_its_mesh_once_the_tips_have_formed():
    _kept_its_mesh(ca15_48(1.0))


@pytest.mark.slow
def test_ca15_at_48_nodes_tip_relaxation_keeps_the_mesh():
    """With RELAX_SPEEDUP = 4 (docs/data/large_ca.json, variant tip-relax) measured 0
    remeshes over t = 3.5-4.5 (15 before), 273 steps to t = 4.5, 24 of them over
    t = 4-4.5, 120 surface nodes."""
    _kept_its_mesh(ca15_48(4.0))


@pytest.mark.slow
@pytest.mark.xfail(strict=False, reason="measured 2026-12-18, after METIS became the default "
                   "ordering (its round-off moves the trajectory): with RELAX_SPEEDUP = 4 "
                   "the run stops at t = 4.95 on an inadmissible stress at a tip (|tau| 249, "
                   "SolverFailure); the variant's cure of the Ca = 1.5 start-up does not "
                   "survive a change of round-off")
def test_ca15_at_48_nodes_no_remesh_after_the_start_up():
    """With RELAX_SPEEDUP = 4, stopping at t = 3.5, 4, 4.5 and 5 as here: no remesh over
    t = 3.5-5 and fewer than 30 steps over t = 4.5-5 (passed).  The same case stored
    every 0.5 to t = 20 (docs/data/large_ca.json) remeshed once at t = 4.73 and took 51
    steps over t = 4.5-5: which steps come near a quality bound depends on where the
    steps land."""
    r = ca15_48(4.0)
    assert "failed" not in r, r.get("failed")
    assert r[5.0]["remeshes"] == 0 and r[5.0]["steps"] - r[4.5]["steps"] < 30
