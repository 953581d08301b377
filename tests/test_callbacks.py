"""Callbacks and schedules: when each schedule fires, a user's callbacks in a run, a stop
requested by a callback, a user's step check, and the examples of docs/callbacks.md."""
import os
import pathlib
import re
import types

import numpy as np
import pytest

import almansi
from almansi.config import case_from_dict
from almansi.io.rundir import RunDirectory, read_timeseries
from almansi.simulation import (Callback, EveryAttempt, EveryStep, IterationInterval,
                                OutputTimes, Simulation, TimeInterval, WallTimeInterval, run)
from almansi.simulation.callbacks import Moment
from almansi.simulation.checks import Verdict

ROOT = pathlib.Path(__file__).resolve().parents[1]

SMALL = {"flow": {"Re": 0.125, "Ca": 0.2}, "channel": {"H": 4.0, "L": 8.0},
         "particles": [{"center": [4.0, 2.0]}],
         "mesh": {"surface_nodes": 24, "far_size": 1.0, "grading": 0.5},
         "time": {"t_end": 0.5, "dt": 0.01},
         "output": {"interval": 0.25, "fields_interval": 0.0, "plots": False}}


def at(t, step):
    return types.SimpleNamespace(state=types.SimpleNamespace(t=t, step=step))


def test_each_schedule_fires_at_its_moments():
    sim = at(0.0, 0)
    assert EveryAttempt().due(sim, Moment.ATTEMPT) and not EveryAttempt().due(sim, Moment.STEP)
    assert EveryStep().due(sim, Moment.STEP) and not EveryStep().due(sim, Moment.ATTEMPT)
    assert OutputTimes().due(sim, Moment.OUTPUT) and not OutputTimes().due(sim, Moment.STEP)
    every3 = IterationInterval(3)
    assert [s for s in range(1, 10) if every3.due(at(0.1 * s, s), Moment.STEP)] == [3, 6, 9]
    ti = TimeInterval(0.25)
    times = np.arange(1, 40) * 0.03                            # steps of 0.03
    fired = [round(t, 2) for t in times if ti.due(at(t, 0), Moment.STEP)]
    assert fired == [0.27, 0.51, 0.75, 1.02]    # the first step at or past each multiple
    with pytest.raises(ValueError):
        TimeInterval(0.0)
    with pytest.raises(ValueError):
        IterationInterval(0)


def test_wall_time_interval_fires_first_then_every_so_often():
    now = [0.0]
    w = WallTimeInterval(10.0, clock=lambda: now[0])
    sim = at(0.0, 0)
    assert not w.due(sim, Moment.STEP)           # only at output times
    assert w.due(sim, Moment.OUTPUT)             # the first one at once
    now[0] = 5.0
    assert not w.due(sim, Moment.OUTPUT)
    now[0] = 10.5
    assert w.due(sim, Moment.OUTPUT)
    always = WallTimeInterval(0.0, clock=lambda: now[0])
    assert always.due(sim, Moment.OUTPUT) and always.due(sim, Moment.OUTPUT)


def test_user_callbacks_in_a_run(tmp_path):
    """Step callbacks see every accepted step, output callbacks every output row (after
    it is written), attempt callbacks every step including rejected ones; the run's
    outputs are the same as without them."""
    case = case_from_dict(SMALL)
    seen = {"step": [], "attempt": 0, "output": [], "rows": []}

    def on_output(sim):
        seen["output"].append(sim.state.t)
        seen["rows"].append(len(read_timeseries(tmp_path / "a" / "timeseries.csv")["time"]))

    callbacks = {
        "steps": Callback(lambda sim: seen["step"].append(sim.state.step), EveryStep()),
        "attempts": Callback(lambda sim: seen.__setitem__("attempt", seen["attempt"] + 1),
                             EveryAttempt()),
        "outputs": Callback(on_output, OutputTimes()),
    }
    with pytest.raises(ValueError, match="exists already"):
        run(case, RunDirectory.create(tmp_path / "x"), quiet=True, callbacks=callbacks)
    callbacks["mine"] = callbacks.pop("outputs")
    summary = run(case, RunDirectory.create(tmp_path / "a"), quiet=True, callbacks=callbacks)
    assert seen["step"] == list(range(1, summary["steps"] + 1))
    assert seen["attempt"] == summary["steps"] + summary["rejected_steps"]
    assert seen["output"] == [0.25, 0.5] and seen["rows"] == [1, 2]
    plain = run(case, RunDirectory.create(tmp_path / "b"), quiet=True)
    a = read_timeseries(tmp_path / "a" / "timeseries.csv")
    b = read_timeseries(tmp_path / "b" / "timeseries.csv")
    for key in a:
        if key != "wall_seconds":
            assert np.array_equal(a[key], b[key]), key
    assert plain["steps"] == summary["steps"]


def test_a_callback_may_stop_the_run(tmp_path):
    case = case_from_dict(SMALL)

    def stop_after_d(sim):
        if sim.state.t >= 0.1:
            sim.request_stop("D is large enough")

    summary = run(case, RunDirectory.create(tmp_path / "r"), quiet=True,
                  callbacks={"stop": Callback(stop_after_d, EveryStep())})
    assert summary["status"] == "completed" and summary["message"] == "D is large enough"
    assert 0.1 <= summary["final_time"] < 0.12
    assert "checkpoint (end)" in (tmp_path / "r" / "run.log").read_text()


def test_a_user_check_rejects_steps():
    """A check of the candidate state: steps longer than 0.004 are retried smaller."""
    sim = Simulation(case_from_dict(SMALL))
    sim.dt = 0.02
    sim.checks["short_steps"] = lambda s, new: (
        Verdict.reject("too long") if new.t - s.state.t > 0.004 else Verdict())
    dts = []
    sim.add_callback("dt", lambda s: dts.append(s.last_info.dt))
    sim.advance_to(0.05)
    assert sim.rejected >= 1 and max(dts) <= 0.004 + 1e-15 and len(dts) >= 13


@pytest.mark.slow
def test_the_examples_of_the_callbacks_page(tmp_path, monkeypatch, capsys):
    text = (ROOT / "docs" / "callbacks.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 2
    monkeypatch.chdir(tmp_path)
    os.symlink(ROOT / "cases", tmp_path / "cases")
    scope = {}
    exec(compile(blocks[0], "callbacks.md", "exec"), scope)
    lines = capsys.readouterr().out.splitlines()
    assert all(re.match(r"t = 0\.\d\d: max \|tau\| \d", s) for s in lines)
    assert scope["summary"]["status"] == "completed"
    t = [s[0] for s in scope["samples"]]
    # one sample at the first step past each multiple of 0.1 (a step that passes two
    # multiples gives one sample)
    assert len(lines) == len(t) >= 4 and t == sorted(t) and 0.1 <= t[0] < 0.2
    assert len({int(x / 0.1 + 1e-9) for x in t}) == len(t)
    assert all(s[1] > 0 for s in scope["samples"])
    n = len(scope["samples"])
    exec(compile(blocks[1], "callbacks.md", "exec"), scope)
    assert len(scope["samples"]) - n == scope["sim"].state.step
    assert isinstance(almansi.SolverFailure("x"), RuntimeError)
