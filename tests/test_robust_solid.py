"""What a robust solid must do with the default settings where the stress tests found it
breaking (docs/stability.md), at reduced resolution so that each case runs in well under
a minute.

The cases are those of tools/studies/constrained_default.py (:data:`REDUCED`: the single
particle of the stress tests at 48 surface nodes, one key changed), which also measures
them with both traces of the solid stress (docs/data/robust_reduced.json):

* Ca = 1.0 (H/d = 8, Re = 0.125) to t = 4: must complete.  The transported trace of
  the stress (the default before the constrained trace) stops at t = 2.99 when the solid
  stress becomes inadmissible at one node near a tip (3.27 at 64 nodes, 4.2 at 150 with
  the precise settings).
* Re = 100 (Ca = 0.2, from the developed shear flow) to t = 5: must complete.  The
  transported trace stops at t = 3.53 in its start-up overshoot, the stress inadmissible
  at one node (3.64 at 64 nodes).
* the particle-wall film (the particle 0.015 d above the wall of an H = 2 channel) to
  t = 0.1, through the impulsive start in the film: must complete, or stop at
  ``mesh.min_gap`` with its state saved, never on an inadmissible stress.  The stop the
  gap test found (t = 1.73 at 64 nodes, after 2683 steps and 26 minutes) is out of a
  test's reach: the gap's own refinement sets the mesh and the step at any surface
  resolution (0.5 time units took 200 s at 48 nodes), so this test passes today.
* the rest shape after the walls stop at t = 15, read at t = 18 (it settles by t = 17):
  D below :func:`rest_threshold`, the issue's 1e-4 at paper resolution scaled at first
  order in the surface spacing (3.1e-4 at 48 nodes; why first order: its docstring).
  The default leaves 7.1e-4 (8.0e-4 with the transported trace), the solid's memory
  error (2.3e-4 at 150 nodes with the transported trace).

Each case runs once (module fixture): one test checks that the run ends cleanly (no
NaN or inf in its outputs; completed, or stopped with a SolverFailure, its message and
its last good state), which holds today, and one checks what a robust solver must do;
those that fail today are strict xfails with the measured reason, so that a fix turns
them into passes that must be un-xfailed.
"""
import math

import pytest

from tools.studies.constrained_default import (FILM_GAP, REDUCED, STOP_TIME, how_it_ended,
                                               measure, reduced_table, rest_threshold)

MEASURED = "measured 2026-12-17 at 48 surface nodes, docs/data/robust_reduced.json"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The row of each reduced case, run once with the default settings."""
    rows = {}

    def get(name):
        if name not in rows:
            out = tmp_path_factory.mktemp(name) / "run"
            rows[name] = measure(name, reduced_table(name), None, out)
        return rows[name]
    return get


# ---------------------------------------------------------------------- the cases
def test_the_cases_are_the_stress_tests_with_one_key_changed():
    ca, re, film, rest = (reduced_table(n) for n in ("ca1", "re100", "film", "rest"))
    for d in (ca, re, film, rest):
        assert "solver" not in d                      # the default trace of the stress
        assert d["mesh"]["surface_nodes"] == 48
        assert d["time"] == {"t_end": d["time"]["t_end"], "dt": 0.01}
    assert ca["flow"] == {"Re": 0.125, "Ca": 1.0} and ca["channel"] == {"H": 8.0, "L": 16.0}
    assert re["flow"] == {"Re": 100.0, "Ca": 0.2}
    assert re["channel"]["initial_flow"] == "shear"
    (p,) = film["particles"]
    assert film["channel"] == {"H": 2.0, "L": 8.0}
    assert p["center"][1] - p["diameter"] / 2 == pytest.approx(FILM_GAP * p["diameter"])
    assert rest["channel"]["stop_time"] == STOP_TIME == 15.0
    assert [REDUCED[n][1] for n in ("ca1", "re100", "film", "rest")] == [4.0, 5.0, 0.1, 18.0]


def test_the_rest_threshold_is_1e_4_at_paper_resolution_and_first_order_below():
    assert rest_threshold(150) == pytest.approx(1e-4)
    assert rest_threshold(48) == pytest.approx(3.125e-4)
    assert rest_threshold(75) == pytest.approx(2 * rest_threshold(150))


@pytest.mark.parametrize("message, kind", [
    ("step size below time.dt_min = 1e-06 at t = 2.88491: the solid stress of particle 0 "
     "is not admissible at 1 node(s) at t = 2.88491", "inadmissible stress"),
    ("particle 0 and the wall y = 0 are 0.00998 diameters apart at t = 1.2, below "
     "mesh.min_gap = 0.01, the thinnest gap the mesh resolves", "min_gap"),
    ("step size below time.dt_min = 1e-06 at t = 21.0199: the mesh inverts at t = 21.0199",
     "mesh inverts"),
    ("Newton did not converge", "other failure"),
])
def test_how_a_failed_run_ended_is_read_from_its_message(message, kind):
    assert how_it_ended("failed", message) == kind
    assert how_it_ended("completed", "") == "completed"
    assert how_it_ended("crashed", message) == "crashed"
    assert how_it_ended("crashed", "WallCap: wall cap of 900 s at t = 3") == "wall cap"


# ---------------------------------------------------------------------- the runs
@pytest.mark.slow
@pytest.mark.parametrize("name", list(REDUCED))
def test_each_case_ends_cleanly(runs, name):
    r = runs(name)
    if name == "rest":
        # the walls at rest leave the effective viscosity 0/0 in timeseries.csv; the
        # particle's figures must be finite
        assert r["status"] == "completed" and math.isfinite(r["rest_D"]), r["message"]
        assert not [f for f in r["nonfinite"] if "eta_eff" not in f
                    and "intrinsic_viscosity" not in f], r["nonfinite"]
    else:
        assert r["clean"], (r["status"], r["message"], r["nonfinite"])
    assert r["end"] != "crashed", r["message"]


@pytest.mark.slow
def test_ca_1_completes(runs):
    r = runs("ca1")
    assert r["end"] == "completed" and r["final_time"] == pytest.approx(4.0), r["message"]
    assert r["robust"]


@pytest.mark.slow
def test_re_100_completes(runs):
    r = runs("re100")
    assert r["end"] == "completed" and r["final_time"] == pytest.approx(5.0), r["message"]
    assert r["robust"]


@pytest.mark.slow
def test_the_wall_film_never_stops_on_an_inadmissible_stress(runs):
    r = runs("film")
    assert r["end"] in ("completed", "min_gap"), r["message"]
    assert r["thinnest_gap"] < 0.02                    # it is a film all along
    assert r["robust"]


@pytest.mark.slow
@pytest.mark.xfail(reason="the solid's memory error: the rest D is 7.1e-4 against "
                          "3.1e-4 (2.3e-4 against 1e-4 at 150 nodes with the transported "
                          "trace; " + MEASURED + ")",
                   strict=True, raises=AssertionError)
def test_the_rest_shape_is_round(runs):
    r = runs("rest")
    assert r["rest_D"] < rest_threshold(48), r["rest_D"]
    assert r["robust"]
