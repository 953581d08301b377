"""Quick numerical-stability stress tests (``pytest -m stress``); the full versions, at
64 surface nodes and long end times, are ``python -m tools.validate.stress``
(docs/stability.md).

One particle (d = 1) at the centre of H = 4, L = 8, Re = 0.125, Ca = 0.2, 32 surface
nodes, far size 0.5, grading 0.3 (about 1000 triangles), unless a test says otherwise:

* a large Ca (1.0) runs through its start-up with finite outputs and the area kept;
* a first step 10x the default, with adaptive steps, reaches the D of the default start;
* moving the interior vertices of the initial mesh by up to 10% of their shortest edge
  changes D and phi by less than 0.5%;
* two particles pushed together from a gap of 0.05 d never overlap, and the mesh keeps
  at least 4 triangles across their gap at every step;
* the verdict of the ca stress test (almansi.validation.criteria.ca_verdict): steady up
  to the largest steady Ca, any clean end beyond it.
"""
import json

import numpy as np
import pytest

from almansi.config import case_from_dict
from almansi.geometry.gaps import polygon_overlap, thinnest_gaps
from almansi.geometry.mesh import signed_areas
from almansi.geometry.meshgen import case_mesh, perturb_interior
from almansi.physics.probes import locate
from almansi.io.rundir import RunDirectory, read_timeseries
from almansi.simulation import Simulation, build_problem, run
from almansi.errors import SolverFailure
from almansi.validation.criteria import ca_verdict

pytestmark = pytest.mark.stress


def case_table(t_end: float, **sections) -> dict:
    d = {"flow": {"Re": 0.125, "Ca": 0.2}, "channel": {"H": 4.0, "L": 8.0},
         "particles": [{"center": [4.0, 2.0]}],
         "mesh": {"surface_nodes": 32, "far_size": 0.5, "grading": 0.3},
         "time": {"t_end": t_end, "dt": 0.01},
         "output": {"interval": 0.25, "fields_interval": 0.0, "plots": False}}
    for sec, vals in sections.items():
        d[sec] = vals if isinstance(vals, list) else {**d.get(sec, {}), **vals}
    return d


def integrate(sim: Simulation, t_end: float, interval: float = 0.25) -> dict:
    """Columns of the rows at every ``interval`` up to ``t_end``."""
    rows = []
    for k in range(1, int(round(t_end / interval)) + 1):
        sim.advance_to(k * interval)
        rows.append(sim.row(0.0))
    return {key: np.array([r[key] for r in rows]) for key in rows[0]}


def late_mean(series: dict, key: str, window: float) -> float:
    """Mean of a column over the last ``window`` time units."""
    t = series["time"]
    return float(np.mean(series[key][t >= t[-1] - window - 1e-9]))


def all_finite(series: dict) -> bool:
    return all(np.all(np.isfinite(v)) for v in series.values() if v.dtype.kind == "f")


# ---------------------------------------------------------------------- (a) large Ca
@pytest.mark.slow
def test_a_large_ca_runs_through_its_start_up(tmp_path):
    """Ca = 1 (5x the validated Ca = 0.2) on this coarse mesh: with the solid stress
    admissible by construction (the constrained trace) and the graded tip spacing it
    runs through its start-up (D overshoots to about 0.75 near t = 4 and swings back; it
    is not steady by t = 4), with finite outputs and the area kept.  Before them it
    stopped with a SolverFailure near t = 2.6.  From circles: the start-up is the
    subject."""
    case = case_from_dict(case_table(4.0, flow={"Ca": 1.0}, start={"shape": "circle"}))
    out = tmp_path / "run"
    run(case, RunDirectory.create(out), quiet=True)    # a SolverFailure fails the test
    summary = json.loads((out / "summary.json").read_text())
    ts = read_timeseries(out)
    assert summary["status"] == "completed"
    assert summary["final_time"] == pytest.approx(case.time.t_end)
    assert len(ts["time"]) >= 2 and all_finite(ts)
    assert all(np.isfinite(v) for v in summary["particles"][0].values())
    assert np.abs(ts["p0_area_error"]).max() < 1e-3       # measured 1.8e-4
    D = ts["p0_D"]
    assert np.all(np.diff(D[ts["time"] <= 3.5]) > 0)       # still elongating to t = 3.5


def test_perturb_interior_moves_only_interior_vertices_by_at_most_the_fraction():
    mesh = case_mesh(case_from_dict(case_table(1.0)))
    moved = perturb_interior(mesh, 0.1, seed=3)
    again = perturb_interior(mesh, 0.1, seed=3)
    assert np.array_equal(moved.vertices, again.vertices)          # the seed fixes it
    v, e = mesh.vertices, mesh.edges
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    shortest = np.full(len(v), np.inf)
    np.minimum.at(shortest, e.ravel(), np.repeat(length, 2))
    shift = np.linalg.norm(moved.vertices - v, axis=1)
    assert np.all(shift <= 0.1 * shortest + 1e-15)
    y, x = v[:, 1], v[:, 0]
    kept = (np.isclose(y, 0) | np.isclose(y, mesh.H) | np.isclose(x, mesh.x0)
            | np.isclose(x, mesh.x0 + mesh.L))
    kept[np.concatenate(mesh.surfaces)] = True
    assert np.all(shift[kept] == 0) and np.all(shift[~kept] > 0)
    assert np.all(signed_areas(moved) > 0)
    assert np.allclose(moved.nodes[len(v):], 0.5 * (moved.vertices[e[:, 0]]
                                                    + moved.vertices[e[:, 1]]))


# ---------------------------------------------------------------------- (b), (c)
#: On this mesh D keeps a slow oscillation of about 1.5% peak to peak, period about 6
#: (half a tank-treading period), whose amplitude depends on how the run started; the
#: steady D and phi compared below are their means over its last period.
T_END, WINDOW = 12.0, 6.0


@pytest.fixture(scope="module")
def reference():
    """The default start (first step 0.01, adaptive) on the mesh as made."""
    sim = Simulation(case_from_dict(case_table(T_END)))
    return integrate(sim, T_END)


def test_b_a_first_step_10x_the_default_reaches_the_reference_d(reference):
    """dt = 0.1 for the first step with adaptive control: the error estimate rejects and
    shrinks the start-up steps, and the steady D is that of the default start within
    0.5%."""
    sim = Simulation(case_from_dict(case_table(T_END, time={"dt": 0.1})))
    s = integrate(sim, T_END)
    assert all_finite(s)
    assert sim.rejected >= 1                       # the 10x start was rejected and cut
    D, D_ref = late_mean(s, "p0_D", WINDOW), late_mean(reference, "p0_D", WINDOW)
    assert abs(D / D_ref - 1) < 5e-3


def test_c_perturbed_interior_vertices_change_d_and_phi_by_less_than_half_a_percent(reference):
    """Interior vertices moved by up to 10% of their shortest edge (seed 0); surface,
    wall and periodic-side vertices kept."""
    case = case_from_dict(case_table(T_END))
    mesh = case_mesh(case)
    moved = perturb_interior(mesh, 0.1, seed=0)
    shift = np.linalg.norm(moved.vertices - mesh.vertices, axis=1)
    surface = np.concatenate(mesh.surfaces)
    assert np.count_nonzero(shift) > 0.5 * len(shift) and np.all(shift[surface] == 0)
    sim = Simulation(case, build_problem(case, moved))
    s = integrate(sim, T_END)
    assert all_finite(s)
    # the perturbed mesh is the one that ran the start-up (not remeshed away at once)
    assert not sim.remesh_log or sim.remesh_log[0][0] > 1.0
    for key in ("p0_D", "p0_phi"):
        change = late_mean(s, key, WINDOW) / late_mean(reference, key, WINDOW) - 1
        assert abs(change) < 5e-3, key


# ---------------------------------------------------------------------- (d) close approach
def triangles_across(mesh, p, q) -> int:
    """Distinct triangles crossed by the segment p -> q (wrapped into the channel); -1 if
    a point of it lies outside the fluid."""
    pts = p + np.linspace(0.0, 1.0, 401)[1:-1, None] * (q - p)
    pts[:, 0] = mesh.x0 + np.mod(pts[:, 0] - mesh.x0, mesh.L)
    tri, _ = locate(mesh, pts)
    if np.any(tri < 0) or np.any(mesh.region[tri] != 0):
        return -1
    return len(set(tri.tolist()))


def nearest_point(p, Q, L):
    """The point of polygon Q (or of its periodic images) nearest to p."""
    best = None
    for shift in (-L, 0.0, L):
        a = Q + [shift, 0.0]
        ab = np.roll(a, -1, axis=0) - a
        s = np.clip(np.einsum("md,md->m", p - a, ab) / np.einsum("md,md->m", ab, ab), 0, 1)
        foot = a + s[:, None] * ab
        c = foot[np.argmin(np.linalg.norm(foot - p, axis=1))]
        if best is None or np.linalg.norm(c - p) < np.linalg.norm(best - p):
            best = c
    return best


@pytest.mark.slow
def test_d_two_particles_pushed_together_never_overlap_and_keep_the_gap_resolved(tmp_path):
    """Side by side on the centre line, 0.05 d apart: the shear turns the pair into its
    compressional quadrant and squeezes the gap (to 0.037 d by t = 2 on this mesh)."""
    gap0 = 0.05
    c = 0.5 + 0.5 * gap0
    case = case_from_dict(case_table(2.0, particles=[{"center": [4.0 - c, 2.0]},
                                                     {"center": [4.0 + c, 2.0]}]))
    seen = {"step": -1, "gaps": [], "across": [], "overlap": 0}

    def watch(sim):
        if sim.state.step == seen["step"]:
            return                                  # a rejected step
        seen["step"] = sim.state.step
        mesh = sim.stepper.mesh_at(sim.state)
        P, Q = (mesh.vertices[s] for s in mesh.surfaces)
        g = next(g for g in thinnest_gaps([P, Q], mesh.L, mesh.H) if g.b == 1)
        seen["gaps"].append(g.width)
        seen["overlap"] += polygon_overlap(P, Q, mesh.L) or polygon_overlap(Q, P, mesh.L)
        p = np.asarray(g.point)
        seen["across"].append(triangles_across(mesh, p, nearest_point(p, Q, mesh.L)))

    out = tmp_path / "run"
    summary = run(case, RunDirectory.create(out), quiet=True, on_step=watch)
    assert summary["status"] == "completed"
    assert all_finite(read_timeseries(out))
    gaps = np.array(seen["gaps"])
    assert len(gaps) == summary["steps"]
    assert seen["overlap"] == 0
    assert gaps.min() < 0.04 and gaps.min() > case.mesh.min_gap      # squeezed, not touching
    assert min(seen["across"]) >= 4


# ---------------------------------------------------------------------- the ca verdict
@pytest.mark.parametrize("outcomes, passed, largest", [
    # steady up to 0.3; beyond it completed unsteady, then stopped cleanly: PASS
    ([("steady", True), ("steady", True), ("unsteady", True), ("failed", True)], True, 0.3),
    ([("steady", True)] * 4, True, 1.0),
    # nothing steady: FAIL, whatever else happens
    ([("unsteady", True), ("periodic", True), ("failed", True), ("failed", True)], False, None),
    # a Ca below the largest steady one is not steady: FAIL
    ([("steady", True), ("unsteady", True), ("steady", True), ("failed", True)], False, 0.5),
    # beyond the steady range, a run that is not clean (a NaN, a crash): FAIL
    ([("steady", True), ("steady", True), ("unsteady", True), ("crashed", False)], False, 0.3),
])
def test_the_ca_verdict_is_steady_up_to_the_largest_steady_ca_and_clean_beyond(
        outcomes, passed, largest):
    rows = [dict(Ca=ca, outcome=o, clean=c) for ca, (o, c) in zip((0.1, 0.3, 0.5, 1.0),
                                                                 outcomes)]
    assert ca_verdict(rows) == (passed, largest)
    beyond = [r for r in rows if largest is not None and r["Ca"] > largest]
    assert all(r["ok"] == r["clean"] for r in beyond)
