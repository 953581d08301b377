"""Large deformation (Ca >= 1): graded surface targets at the tips, the quality bounds of
the remesh trigger against the mesh as made, and the Ca = 1 run that used to remesh at
every step (docs/notes/2026-12-17-large-ca-step.md)."""
from __future__ import annotations

import types

import numpy as np
import pytest

from almansi.config import case_from_dict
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
                  solver={"stress_trace": "constrained"})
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
