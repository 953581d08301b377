"""The refined start-up (``mesh.startup_refine``, ``mesh.startup_time``): the run starts
on surfaces with that many times the surface nodes and remeshes onto the case's count at
the first step that reaches the start-up time; a run resumed from a checkpoint taken
before that is the uninterrupted run; a steady-state stop waits for the start-up to end.

Why (docs/stability.md): the error the start-up leaves in the solid's stress is carried
round by the tank-treading material for ever, and it is set by the surface resolution
of the start-up.  That effect is measured at paper resolution by tools/studies/memory_error.py;
here, on the tiny case, only the mechanics.
"""
import json

import numpy as np

from almansi.config import load_case
from almansi.io.rundir import RunDirectory
from almansi.simulation import Simulation, resume, run
from tiny import tiny_case

CASE = tiny_case(1.0, mesh="startup_refine = 2.0\nstartup_time = 0.5",
                 output="interval = 0.25\nfields_interval = 0.0\nplots = false")


def test_the_start_up_runs_on_twice_the_surface_nodes_then_on_the_case_s(tmp_path):
    (tmp_path / "case.toml").write_text(CASE)
    sim = Simulation(load_case(tmp_path / "case.toml"))
    assert len(sim.problem.mesh.surfaces[0]) == 48 and sim.startup_pending
    assert np.allclose(sim.base_spacing, np.pi / 48)
    sim.advance_to(0.25)
    assert len(sim.problem.mesh.surfaces[0]) == 48 and sim.remeshes == 0
    D_before = sim.row(0.0)["p0_D"]
    sim.advance_to(1.0)
    assert not sim.startup_pending and np.allclose(sim.base_spacing, np.pi / 24)
    assert 24 <= len(sim.problem.mesh.surfaces[0]) <= 26      # a tip may keep one more
    t_switch, why = sim.remesh_log[0]
    assert 0.5 <= t_switch < 0.5 + 0.1 and "start-up refinement ends (48 -> 24" in why
    row = sim.row(0.0)
    assert abs(row["p0_area_error"]) < 1e-3
    assert 0.5 * D_before < row["p0_D"] < 0.3              # still deforming smoothly


def test_a_run_resumed_before_the_start_up_ends_is_the_uninterrupted_run(tmp_path):
    (tmp_path / "case.toml").write_text(CASE)
    full, part = tmp_path / "full", tmp_path / "part"
    a = run(load_case(tmp_path / "case.toml"), RunDirectory.create(full), quiet=True)
    run(load_case(tmp_path / "case.toml", overrides=["time.t_end=0.25"]),
        RunDirectory.create(part), quiet=True)
    b = resume(part, quiet=True, t_end=1.0)
    for key in ("steps", "rejected_steps", "remeshes", "newton_iterations"):
        assert a[key] == b[key], key
    assert a["remeshes"] >= 1
    pa, pb = a["particles"][0], b["particles"][0]
    assert pa["D"] == pb["D"] and pa["area"] == pb["area"]
    assert "start-up refinement ends" in (part / "run.log").read_text()
    assert json.loads((part / "summary.json").read_text())["status"] == "completed"


def test_the_steady_stop_waits_for_the_start_up_to_end(tmp_path):
    # steady_tol = 1: every window counts as steady, so the run stops as soon as the
    # watch has a whole window; it must be one after the switch at t = 0.5 (outputs at
    # 0.5, 0.75, 1.0), not the start-up's (0.25, 0.5, 0.75)
    case = tiny_case(2.0, mesh="startup_refine = 2.0\nstartup_time = 0.5",
                     output="interval = 0.25\nfields_interval = 0.0\nplots = false",
                     time="steady_tol = 1.0\nsteady_window = 0.5")
    (tmp_path / "case.toml").write_text(case)
    summary = run(load_case(tmp_path / "case.toml"), RunDirectory.create(tmp_path / "r"),
                  quiet=True)
    assert summary["remeshes"] >= 1
    assert summary["final_time"] == 1.0
    assert "steady state at t = 1:" in summary["message"]



def test_the_start_up_tolerance_tightens_the_steps_before_its_time_only(tmp_path, monkeypatch):
    from almansi.simulation import engine
    (tmp_path / "case.toml").write_text(tiny_case(1.0))
    case = load_case(tmp_path / "case.toml")
    plain = Simulation(case)
    assert plain.tolerance_at(0.0) == plain.tolerance_at(5.0) == case.time.tol == 1e-3
    plain.advance_to(0.5)
    n_plain = plain.state.step                   # 66 steps
    plain.advance_to(1.0)
    D_plain = plain.row(0.0)["p0_D"]
    monkeypatch.setattr(engine, "STARTUP_TOL_FACTOR", 0.1)
    monkeypatch.setattr(engine, "STARTUP_TOL_TIME", 0.5)
    tight = Simulation(case)
    assert tight.tolerance_at(0.49) == 1e-4 and tight.tolerance_at(0.5) == 1e-3
    tight.advance_to(0.25)
    assert np.isclose(tight.error_control.tol, 1e-4) and np.isclose(tight.newton.tol, 1e-6)
    tight.advance_to(0.5)
    # 10x tighter: the steps of a run at time.tol = 1e-4 (163), about 10^(1/3) x as many
    assert 2.0 * n_plain < tight.state.step < 3.0 * n_plain
    tight.advance_to(1.0)
    assert np.isclose(tight.error_control.tol, 1e-3) and np.isclose(tight.newton.tol, 1e-5)
    assert abs(tight.row(0.0)["p0_D"] - D_plain) < 1e-3        # 0.2157 both
