"""Continuation: a run that starts from another run's state (``start.from_run``), and
sweeps whose points start from their neighbour's final state (``continuation = true``).

The state carries over with the solid's B kept (the stress rescaled by Ca_old / Ca_new);
a continued point reaches the steady D of a cold start within the steady tolerance;
what cannot carry over is refused with a CaseError before anything is written.
"""
import dataclasses
import json
import pathlib

import numpy as np
import pytest

from almansi.config import CaseError, load_case, override_case
from almansi.config.schema import StartConfig
from almansi.io.rundir import RunDirectory
from almansi.simulation import checkpoint as ck
from almansi.simulation.callbacks import Callback, OutputTimes
from almansi.simulation.loop import run
from almansi.simulation.sweep import _Plan, load_sweep, run_sweep
from almansi.simulation.transfer import (check_compatible, continued_simulation,
                                         node_particles)
from test_sweep import scheduler  # noqa: F401  (the dask cluster fixture)
from tiny import tiny_case

OUTPUT = "interval = 0.01\nfields_interval = 0.0\nplots = false\ncheckpoint_interval = 0"
#: 48 surface nodes, each run stopped at its steady state (D and phi within 2e-3 over 2
#: time units); at 32 nodes D swings by +-0.8% with the tank-treading period for ever
STEADY_MESH = "surface_nodes = 48"
STEADY_TIME = "steady_tol = 2e-3\nsteady_window = 2.0"
STEADY_OUTPUT = "interval = 0.25\nfields_interval = 0.0\nplots = false"


def write_case(folder, text):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "case.toml").write_text(text)
    return load_case(folder / "case.toml")


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A tiny run at Ca = 0.2 to t = 0.3 (deformed, stressed): the state to start from."""
    folder = tmp_path_factory.mktemp("source")
    case = write_case(folder, tiny_case(0.3, output=OUTPUT.replace("0.01", "0.1")))
    run(case, RunDirectory.create(folder / "run"), quiet=True)
    return case, folder / "run"


def current_state(path):
    parts = ck.read_snapshot(ck.load(path / "checkpoint.npz"))
    return parts.history[parts.index] if parts.index >= 0 else parts.state


# ----------------------------------------------------------------------------- the transfer

@pytest.mark.parametrize("override, ca", [("flow.Ca=0.05", 0.05), ("flow.Ca=0.8", 0.8),
                                          ("particles.0.Ca=0.1", 0.1)])
def test_the_transfer_keeps_B(source, override, ca):
    """Ca tau (B^-1 = I - Ca tau) is the source's at every stress node; velocity,
    pressure, vertices and the reference area are the source's; time starts at 0."""
    case, path = source
    new = override_case(case, [override, f"start.from_run={path}"])
    sim, info = continued_simulation(new)
    old = current_state(path)
    sd = sim.problem.stress
    tau_old = old.U[sd.offset:sd.offset + sd.n].reshape(-1, 3)
    tau_new = sim.state.U[sd.offset:sd.offset + sd.n].reshape(-1, 3)
    assert np.abs(tau_old).max() > 0.1                   # a stressed state
    np.testing.assert_allclose(ca * tau_new, 0.2 * tau_old, rtol=1e-15, atol=1e-16)
    assert info.factors == (pytest.approx(0.2 / ca, rel=1e-15),)
    np.testing.assert_array_equal(sim.state.U[:sd.offset], old.U[:sd.offset])
    np.testing.assert_array_equal(sim.state.X, old.X)
    assert (sim.state.t, sim.state.step, sim.state.U_prev) == (0.0, 0, None)
    assert len(sim.history) == 1 and sim.problem.solid.ca == (ca,)
    stored = ck.unpack("attr", ck.load(path / "checkpoint.npz"), like={"areas0": []})
    assert sim.areas0 == stored["areas0"]
    assert info.time == pytest.approx(0.3) and set(node_particles(sim.problem)) == {0}


def test_a_continued_run_reaches_the_steady_D_of_a_cold_start(tmp_path):
    """Ca = 0.15 from rest and from the steady state of Ca = 0.1 (48 surface nodes):
    the same steady D within the steady tolerance, in fewer steps."""
    base = write_case(tmp_path, tiny_case(12.0, mesh=STEADY_MESH, time=STEADY_TIME,
                                          output=STEADY_OUTPUT).replace(
                                              "surface_nodes = 24\n", ""))
    runs = {}
    for name, sets in [("ca0.1", ["flow.Ca=0.1"]), ("cold", ["flow.Ca=0.15"]),
                       ("continued", ["flow.Ca=0.15", "start.from_run=ca0.1"])]:
        runs[name] = run(override_case(base, sets), RunDirectory.create(tmp_path / name),
                         quiet=True)
        assert runs[name]["message"].startswith("steady state"), name
    D_cold, D_cont = (runs[k]["particles"][0]["D"] for k in ("cold", "continued"))
    assert D_cont == pytest.approx(D_cold, rel=2e-3)
    assert runs["continued"]["steps"] < 0.75 * runs["cold"]["steps"]
    # its area error is still measured against the undeformed circle
    assert abs(runs["continued"]["particles"][0]["area_error"]) < 1e-3
    resolved = load_case(tmp_path / "continued" / "case.resolved.toml")
    assert resolved.start.from_run == "ca0.1"
    assert "start: the state of" in (tmp_path / "continued" / "run.log").read_text()


# ----------------------------------------------------------------------------- refusals

def test_a_bad_start_is_a_clear_error_before_anything_is_written(tmp_path, source):
    case, path = source

    def refused(sets, match):
        out = tmp_path / f"out{len(list(tmp_path.iterdir()))}"
        rd = RunDirectory.create(out)
        with pytest.raises(CaseError, match=match):
            run(override_case(case, sets), rd, quiet=True)
        assert list(out.iterdir()) == []

    refused([f"start.from_run={tmp_path / 'nowhere'}"], r"start\.from_run: .*nowhere: no such "
                                                        "run directory")
    (tmp_path / "empty").mkdir()
    refused([f"start.from_run={tmp_path / 'empty'}"], "no case.resolved.toml")
    refused([f"start.from_run={path}", "mesh.surface_nodes=32"],
            r"the state has mesh\.surface_nodes = 24, this case 32 \(a state carries over "
            "only to the same mesh resolution")
    refused([f"start.from_run={path}", "channel.H=5"], r"channel\.H = 4\.0, this case 5\.0")
    refused([f"start.from_run={path}", "flow.law=neo_hookean"], r"flow\.law")
    refused([f"start.from_run={path}", "particles.0.diameter=0.8"], r"diameter")
    with pytest.raises(CaseError, match="own directory"):
        run(override_case(case, [f"start.from_run={path}"]), RunDirectory(path), quiet=True)
    two = dataclasses.replace(case, particles=case.particles * 2)
    with pytest.raises(CaseError, match="particles = 1, this case 2"):
        check_compatible(case, two, "here")
    with pytest.raises(CaseError, match=r"start\.from_run: must not be empty"):
        override_case(case, ['start.from_run=""'])


# ----------------------------------------------------------------------------- sweeps

def write_sweep(folder, cas, extra="continuation = true", t_end=0.03, params=None):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "case.toml").write_text(tiny_case(t_end, output=OUTPUT))
    lines = ['base = "case.toml"', extra, "[parameters]", f'"flow.Ca" = {cas}']
    lines += [f'"{k}" = {v}' for k, v in (params or {}).items()]
    (folder / "sweep.toml").write_text("\n".join(lines) + "\n")
    return folder / "sweep.toml"


def test_points_are_chained_up_from_the_smallest_value(tmp_path):
    s = load_sweep(write_sweep(tmp_path / "a", "[0.3, 0.1, 0.2, 0.05, 0.4]"))
    ca = [p.case.flow.Ca for p in s.points]
    links = {ca[i]: (None if j is None else ca[j]) for i, j in enumerate(s.sources)}
    assert links == {0.05: None, 0.1: 0.05, 0.2: 0.1, 0.3: 0.2, 0.4: 0.3}
    # off by default; single-valued keys beside the swept one are fine
    assert load_sweep(write_sweep(tmp_path / "b", "[0.1, 0.2]", extra="")).sources == ()
    s = load_sweep(write_sweep(tmp_path / "c", "[0.1, 0.2]", params={"time.tol": "[1e-4]"}))
    assert s.sources == (None, 0)


@pytest.mark.parametrize("extra, params, match", [
    ("continuation = true", {"flow.Re": "[0.1, 0.5]"},
     "continuation: the points differ in flow.Ca, flow.Re; continuation orders"),
    ("continuation = true", {"mesh.surface_nodes": "[24, 32]"}, "differ in"),
    ("continuation = 1", {}, "continuation: expected true or false"),
])
def test_a_sweep_that_cannot_be_continued_is_refused(tmp_path, extra, params, match):
    with pytest.raises(CaseError, match=match):
        load_sweep(write_sweep(tmp_path, "[0.1, 0.2]", extra=extra, params=params))


def test_a_mesh_sweep_cannot_be_continued(tmp_path):
    f = tmp_path / "sweep.toml"
    write_sweep(tmp_path, "[0.2]", params={"mesh.surface_nodes": "[24, 32]"})
    with pytest.raises(CaseError, match=r"continuation: point flow.Ca=0.2,mesh.surface_nodes=32 from "
                                        r".*mesh\.surface_nodes = 24, this case 32"):
        load_sweep(f)


def test_a_point_starts_from_the_nearest_completed_point_of_its_chain(tmp_path):
    """The plan: a point waits for its source; when the source failed it starts from the
    source's own source (and from rest when none is left)."""
    s = load_sweep(write_sweep(tmp_path, "[0.05, 0.1, 0.2, 0.3, 0.4]"))
    plan = _Plan(s, list(s.points), {})
    start = lambda released: {p.case.flow.Ca: c.start.from_run for p, c in released}
    by_ca = {p.case.flow.Ca: p for p in s.points}
    assert start(plan.release()) == {0.05: None}
    assert start(plan.finish(by_ca[0.05], {"status": "completed"})) == {
        0.1: str(by_ca[0.05].path)}
    assert start(plan.finish(by_ca[0.1], {"status": "completed"})) == {
        0.2: str(by_ca[0.1].path)}
    assert start(plan.finish(by_ca[0.2], {"status": "failed"})) == {0.3: str(by_ca[0.1].path)}
    assert start(plan.finish(by_ca[0.3], {"status": "completed"})) == {
        0.4: str(by_ca[0.3].path)}
    assert plan.finish(by_ca[0.4], {"status": "completed"}) == [] and not plan.waiting
    # a first point that failed: the next starts from rest
    plan = _Plan(s, list(s.points), {})
    plan.release()
    assert start(plan.finish(by_ca[0.05], {"status": "error"})) == {0.1: None}
    # a point completed earlier is a source at once
    plan = _Plan(s, [p for p in s.points if p.case.flow.Ca != 0.2], {2: {}})
    assert start(plan.release()) == {0.05: None, 0.3: str(by_ca[0.2].path)}


def stop_at(t_stop):
    def stop(sim):
        if sim.state.t >= t_stop - 1e-12:
            raise KeyboardInterrupt("stopped by the test")
    return {"test_stop": Callback(stop, OutputTimes())}


def test_a_continued_sweep_runs_resumes_and_skips(tmp_path, capsys):
    """Serial: every point but the first starts from its neighbour's state (recorded in
    its case.resolved.toml and reported); an interrupted continued point resumes from its
    checkpoint to the same results as an uninterrupted sweep; a rerun skips them all."""
    ref = load_sweep(write_sweep(tmp_path / "ref", "[0.1, 0.2, 0.3]"))
    rows = run_sweep(ref, serial=True)
    assert [r["status"] for r in rows] == ["completed"] * 3
    err = capsys.readouterr().err
    assert "flow.Ca=0.2: completed (continued from flow.Ca=0.1" in err
    assert "flow.Ca=0.3: completed (continued from flow.Ca=0.2" in err
    for p, src in zip(ref.points, ref.sources):
        resolved = load_case(p.path / "case.resolved.toml")
        want = None if src is None else str(ref.points[src].path)
        assert resolved.start.from_run == want, p.name
    summaries = [json.loads((p.path / "summary.json").read_text()) for p in ref.points]
    assert all(s["final_time"] == pytest.approx(0.03) for s in summaries)

    # the same sweep elsewhere: its first point completed, the Ca = 0.2 point
    # interrupted at t = 0.02 after it started from the first
    s = load_sweep(write_sweep(tmp_path / "s", "[0.1, 0.2, 0.3]"))
    first, mid = s.points[0], s.points[1]
    run(first.case, RunDirectory.create(first.path), quiet=True)
    mid_case = dataclasses.replace(mid.case, start=StartConfig(from_run=str(first.path)))
    with pytest.raises(KeyboardInterrupt):
        run(mid_case, RunDirectory.create(mid.path), quiet=True, callbacks=stop_at(0.02))
    rows = run_sweep(s, serial=True)
    err = capsys.readouterr().err
    assert "flow.Ca=0.1: skipped (completed earlier)" in err
    assert "flow.Ca=0.2: completed (resumed from its checkpoint" in err
    assert "flow.Ca=0.3: completed (continued from flow.Ca=0.2" in err
    assert [r["status"] for r in rows] == ["completed"] * 3
    for p, q in zip(s.points, ref.points):
        a = np.loadtxt(p.path / "timeseries.csv", delimiter=",", skiprows=1)
        b = np.loadtxt(q.path / "timeseries.csv", delimiter=",", skiprows=1)
        header = (p.path / "timeseries.csv").read_text().splitlines()[0].split(",")
        keep = [k for k, h in enumerate(header) if h != "wall_seconds"]
        np.testing.assert_allclose(a[:, keep], b[:, keep], rtol=1e-12, atol=1e-12)

    run_sweep(s, serial=True)
    assert capsys.readouterr().err.count("skipped (completed earlier)") == 3


def test_a_continued_sweep_on_a_cluster(tmp_path, scheduler):
    """With dask workers a point is handed out once the point it starts from is done."""
    from test_sweep import run_cli
    f = write_sweep(tmp_path, "[0.1, 0.2, 0.3, 0.4]")
    proc = run_cli(["sweep", f, "--scheduler", scheduler], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "each waits for the point it starts from" in proc.stderr
    s = load_sweep(f)
    lines = [line for line in proc.stderr.splitlines() if "] flow.Ca=" in line]
    order = [line.split("] ")[1].split(":")[0] for line in lines]
    assert order == ["flow.Ca=0.1", "flow.Ca=0.2", "flow.Ca=0.3", "flow.Ca=0.4"]
    for p, src in zip(s.points, s.sources):
        want = None if src is None else str(s.points[src].path)
        assert load_case(p.path / "case.resolved.toml").start.from_run == want
    assert sum("continued from" in line for line in lines) == 3
