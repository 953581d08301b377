"""Gap measurement, gap-refined meshes, surface redistribution and the periodic cut."""
import numpy as np
import pytest

import builders
from almansi.config import case_from_dict
from almansi.geometry.gaps import (CURVATURE_FLOOR, SurfaceDistance, choose_cut, cut_clearance, gap_size,
                          surface_targets, thinnest_gaps, turning_angles, wrap_into)
from almansi.geometry.meshgen import MeshError, ParticleShape, case_mesh
from almansi.physics.probes import locate
from almansi.geometry.quality import mesh_quality
from almansi.geometry.resample import resample_polygon, spacing_needs_resample
from almansi.geometry.shape import polygon_area_centroid


def circle(c, r, n):
    return ParticleShape.circle(c, 2 * r, n).points


def test_distance_to_a_circle_polygon():
    P = circle((1.0, 2.0), 0.5, 400)
    rng = np.random.default_rng(0)
    q = rng.uniform([0, 1], [2, 3], size=(200, 2))
    d = SurfaceDistance([P], 10.0).to_polygon(q, 0)
    exact = np.abs(np.linalg.norm(q - [1.0, 2.0], axis=1) - 0.5)
    # a 400-gon lies inside its circle by at most r (1 - cos(pi/400)) = 1.5e-5
    assert np.max(np.abs(d - exact)) < 2e-5


def test_thinnest_gaps_between_particles_walls_and_images():
    L, H = 8.0, 4.0
    a = circle((1.0, 2.0), 0.5, 256)
    b = circle((2.1, 2.2), 0.5, 256)            # centre distance sqrt(1.21 + 0.04)
    c = circle((7.3, 1.0), 0.5, 256)            # near a's image across x = 0 and the wall
    gaps = {(g.a, g.b): g.width for g in thinnest_gaps([a, b, c], L, H)}
    assert gaps[(0, 1)] == pytest.approx(np.hypot(1.1, 0.2) - 1.0, abs=1e-4)
    assert gaps[(0, 2)] == pytest.approx(np.hypot(1.7, 1.0) - 1.0, abs=1e-4)   # via image
    assert gaps[(2, -1)] == pytest.approx(0.5, abs=1e-4)
    assert gaps[(1, -2)] == pytest.approx(H - 2.7, abs=1e-4)


def test_gap_size_bounds_the_size_in_the_gap_only():
    L, H, g = 8.0, 4.0, 0.05
    polys = [circle((3.0, 2.0), 0.5, 256), circle((4.0 + g, 2.0), 0.5, 256)]
    h = gap_size(polys, L, H, 4)
    mid = h(np.array([[3.5 + g / 2, 2.0]]))[0]
    assert mid == pytest.approx(g / 4, rel=1e-3)
    far = h(np.array([[7.0, 2.0]]))[0]
    assert far > 0.3
    targets = surface_targets(polys, L, H, 4, [0.05, 0.05])
    near = np.argmin(np.abs(polys[0][:, 0] - 3.5) + np.abs(polys[0][:, 1] - 2.0))
    assert targets[0][near] == pytest.approx(g / 4, rel=1e-2)
    assert targets[0].max() == pytest.approx(0.05)


@pytest.mark.parametrize("gap", [0.1, 0.02, 0.01])
def test_initial_mesh_puts_four_elements_across_a_narrow_gap(gap):
    case = case_from_dict({"channel": {"H": 4.0, "L": 8.0},
                           "particles": [{"center": [3.0, 2.0]}, {"center": [4.0 + gap, 2.0]}],
                           "mesh": {"surface_nodes": 48, "far_size": 0.5}})
    mesh = case_mesh(case)
    q = mesh_quality(mesh)
    assert q.n_inverted == 0 and q.min_angle > 25
    # the thinnest line across the gap crosses at least 4 triangles
    xs = np.linspace(3.5 + 1e-6, 3.5 + gap - 1e-6, 4001)
    tri, _ = locate(mesh, np.stack([xs, np.full_like(xs, 2.0)], axis=1))
    assert np.all(tri >= 0)
    assert len(set(tri.tolist())) >= 4
    # the surfaces were refined into the gap: the edge nearest the gap is ~ gap / 4
    P = mesh.vertices[mesh.surfaces[0]]
    seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
    i = np.argmin(np.linalg.norm(P - [3.5, 2.0], axis=1))
    assert seg[i] < 0.5 * gap
    assert len(mesh.surfaces[0]) >= 48


def test_without_gap_refinement_the_narrow_gap_is_not_resolved():
    case = case_from_dict({"channel": {"H": 4.0, "L": 8.0},
                           "particles": [{"center": [3.0, 2.0]}, {"center": [4.02, 2.0]}],
                           "mesh": {"surface_nodes": 48, "far_size": 0.5, "gap_elements": 0}})
    mesh = case_mesh(case)
    assert [len(s) for s in mesh.surfaces] == [48, 48]


def test_resample_keeps_area_and_follows_the_target():
    P = circle((0.0, 0.0), 0.5, 64)
    A = polygon_area_centroid(P)[0]
    h = np.full(64, np.pi / 100)
    Q = resample_polygon(P, h)
    assert Q.shape[0] == 100
    assert polygon_area_centroid(Q)[0] == pytest.approx(A, rel=1e-12)
    # the new nodes lie on one circle: the 100-gon of the 64-gon's area
    r = np.linalg.norm(Q, axis=1)
    assert np.ptp(r) < 1e-6
    assert 0.5 * 100 * np.mean(r) ** 2 * np.sin(2 * np.pi / 100) == pytest.approx(A, rel=1e-5)
    # locally refined target: nodes gather where h is small
    h2 = np.where(P[:, 0] > 0.45, 0.005, 0.05)
    Q2 = resample_polygon(P, h2)
    seg = np.linalg.norm(np.roll(Q2, -1, 0) - Q2, axis=1)
    mid = 0.5 * (Q2 + np.roll(Q2, -1, 0))
    assert seg[mid[:, 0] > 0.49].max() < 0.012
    assert seg[mid[:, 0] < 0].min() > 0.03
    assert polygon_area_centroid(Q2)[0] == pytest.approx(A, rel=1e-12)


def test_resample_spacing_stays_within_the_targets_at_abrupt_changes():
    """A target that drops four-fold and back within a few nodes (the curvature or gap
    refinement of one tip) makes the spline of h undershoot to 0.4 x its smallest value;
    the nodes still keep at least the smallest spacing asked for."""
    P = circle((0.0, 0.0), 1.0, 64)
    h = np.full(64, 0.1)
    h[20:22] = 0.025
    h[24:26] = 0.025
    Q = resample_polygon(P, h)
    seg = np.linalg.norm(np.roll(Q, -1, 0) - Q, axis=1)
    assert seg.min() > 0.9 * 0.025
    assert seg.max() < 1.1 * 0.1


def test_spacing_needs_resample_flags_drift_both_ways():
    P = circle((0.0, 0.0), 0.5, 64)
    assert not spacing_needs_resample(P, np.full(64, np.pi / 64))[0]
    assert spacing_needs_resample(P, np.full(64, np.pi / 200))[0]       # too coarse
    assert spacing_needs_resample(P, np.full(64, np.pi / 16))[0]        # far too fine


def test_curvature_refines_the_sharp_tips_of_an_elongated_surface():
    """With mesh.surface_max_turn the target spacing falls where the polygon turns by
    more than that angle per node (the tips of a 4:1 ellipse with 64 nodes at equal arc
    length turn by 51 degrees), to max_turn / kappa, never below CURVATURE_FLOOR x the base;
    a circle and the flanks keep the base; off (0) nothing changes; resampling at the
    target cuts the turn at the tips by more than half."""
    th = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    fine = np.c_[np.cos(th), 0.25 * np.sin(th)] + [8.0, 4.0]
    base = [float(np.sum(np.linalg.norm(np.roll(fine, -1, 0) - fine, axis=1))) / 64]
    P = resample_polygon(fine, np.full(len(fine), base[0]))
    off = surface_targets([P], 16.0, 8.0, 4.0, base)[0]
    assert np.allclose(off, base[0])
    on = surface_targets([P], 16.0, 8.0, 4.0, base, max_turn=10.0)[0]
    turn = np.abs(turning_angles(P))
    assert np.degrees(turn.max()) > 40.0                     # the tips are unresolved
    sharp = np.degrees(turn) > 10.0
    flanks = np.abs(P[:, 0] - 8.0) < 0.5
    assert np.all(on[sharp] < base[0])
    assert on[np.argmax(turn)] < base[0] / 3
    assert np.all(on >= CURVATURE_FLOOR * base[0] - 1e-15)
    assert np.allclose(on[flanks], base[0])
    Q = resample_polygon(P, on)
    assert Q.shape[0] > P.shape[0]
    assert np.degrees(np.abs(turning_angles(Q)).max()) < np.degrees(turn.max()) / 2
    C = circle((8.0, 4.0), 0.5, 64)                          # 5.6 degrees per node
    assert np.allclose(surface_targets([C], 16.0, 8.0, 4.0, base, max_turn=10.0)[0], base[0])
    # a zigzag of the nodes (+-20 degrees, alternating) is not curvature
    Z = C + 0.02 * np.where(np.arange(64) % 2 == 0, 1.0, -1.0)[:, None] * (C - [8.0, 4.0])
    assert np.abs(np.degrees(turning_angles(Z))).max() > 15.0
    assert np.allclose(surface_targets([Z], 16.0, 8.0, 4.0, base, max_turn=10.0)[0], base[0])


def test_choose_cut_keeps_a_clear_cut_and_moves_a_blocked_one():
    L = 8.0
    polys = [circle((3.0, 2.0), 0.5, 64), circle((5.5, 1.0), 0.5, 64)]
    assert choose_cut(polys, L, 0.0, keep_if=0.5) == 0.0
    blocked = [circle((0.2, 2.0), 0.5, 64), circle((4.0, 1.0), 0.5, 64)]
    x0 = choose_cut(blocked, L, 0.0, keep_if=0.5)
    assert cut_clearance(blocked, x0, L) > 1.0
    # the widest free interval is (4.5, 7.7): its middle
    assert x0 == pytest.approx(0.5 * (4.5 + 7.7), abs=0.01)
    wrapped, shifts = wrap_into(blocked, x0, L)
    for P in wrapped:
        assert P[:, 0].min() > x0 and P[:, 0].max() < x0 + L
    assert shifts.tolist() == [-1, -1]          # both shifted by +L into [6.1, 14.1]
    with pytest.raises(ValueError, match="periodic cut"):
        choose_cut([circle((x, 1.0 + (i % 2) * 1.2), 0.5, 32)
                    for i, x in enumerate((0.45, 1.35, 2.25, 3.15))], 3.6, 0.0, 1.0)


def test_choose_cut_in_a_period_shorter_than_twice_a_particle():
    """A particle longer than half the period (a dilute suspension's one particle in its
    short box): its x-extent is followed along its edges, so the cut lands in the free
    interval and not across the particle."""
    L = 1.96
    s = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    P = np.stack([0.9 + 0.6 * np.cos(s), 1.0 + 0.3 * np.sin(s)], axis=1)   # x in [0.3, 1.5]
    x0 = choose_cut([P], L, 0.7, keep_if=0.05)
    assert cut_clearance([P], x0, L) == pytest.approx(0.38, abs=1e-9)      # (1.5, 2.26): middle
    for shifted in (P, P + [3 * L, 0.0], np.roll(P, 20, axis=0) - [L, 0.0]):
        assert choose_cut([shifted], L, 0.7, keep_if=0.05) == pytest.approx(x0)


def test_a_particle_across_x0_starts_whole_in_a_shifted_channel():
    case = case_from_dict({"channel": {"H": 4.0, "L": 8.0},
                           "particles": [{"center": [0.1, 2.0]}],
                           "mesh": {"surface_nodes": 32, "far_size": 0.6}})
    mesh = case_mesh(case)
    assert mesh.x0 != 0.0
    P = mesh.vertices[mesh.surfaces[0]]
    assert mesh.x0 < P[:, 0].min() and P[:, 0].max() < mesh.x0 + mesh.L
    c = polygon_area_centroid(P)[1]
    assert np.mod(c[0], 8.0) == pytest.approx(0.1, abs=1e-9)
    with pytest.raises(MeshError, match="periodic cut"):
        builders.channel_mesh(8.0, 4.0, [ParticleShape(P)], x0=P[:, 0].mean())


def test_far_surfaces_are_skipped_without_changing_a_size():
    """The mesh size function and the gap bound skip the surface images whose bounding
    box is too far to matter: the sizes are those of measuring every image, to the bit."""
    from almansi.geometry.meshgen import _size_function

    rng = np.random.default_rng(3)
    L, H = 6.0, 3.0
    centers = [(0.4, 1.0), (1.7, 2.1), (3.0, 0.8), (4.4, 1.9), (5.6, 1.1)]
    shapes = [ParticleShape(circle(c, 0.45, 40)) for c in centers]
    polys = [s.points for s in shapes]
    pts = np.column_stack([rng.uniform(-0.5, L + 0.5, 4000), rng.uniform(0.01, H - 0.01, 4000)])
    h_gap = gap_size(polys, L, H, 3.0)
    full = h_gap(pts)
    bound = np.full(pts.shape[0], 0.2)
    skipped = h_gap(pts, bound=bound)
    below = full < bound
    assert 0.02 < below.mean() < 0.9
    assert np.array_equal(skipped[below], full[below])
    assert np.all(skipped[~below] >= bound[~below])
    # the size function against the same sum over every image, written out
    h_far, grading = 0.5, 0.25
    hfun = _size_function(shapes, h_far, grading, L, H, 3.0)
    dist = SurfaceDistance(polys, L)
    ref = np.full(pts.shape[0], h_far)
    for k, P in enumerate(polys):
        seg = np.linalg.norm(np.roll(P, -1, 0) - P, axis=1)
        local = 0.5 * (seg + np.roll(seg, 1))
        for s in SurfaceDistance.SHIFTS:
            d, i = dist.nearest(pts, k, s)
            ref = np.minimum(ref, local[i] + grading * d)
    ref = np.minimum(ref, np.maximum(full, 1e-6 * h_far))
    assert np.array_equal(hfun(pts), ref)
