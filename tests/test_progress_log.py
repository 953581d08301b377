"""Progress display (terminal bar, plain lines, quiet) and the run's ``run.log``."""
import io
import logging
import time
import types

import numpy as np

import pytest

from almansi.config import case_from_dict
from almansi.simulation.progress import Progress
from almansi.io.rundir import RunDirectory
from almansi.simulation import Simulation, run
from almansi.simulation.engine import log

SMALL = {"flow": {"Re": 0.125, "Ca": 0.2}, "channel": {"H": 4.0, "L": 8.0},
         "particles": [{"center": [4.0, 2.0]}],
         "mesh": {"surface_nodes": 24, "far_size": 1.0, "grading": 0.5},
         "time": {"t_end": 0.75, "dt": 0.01},
         "output": {"interval": 0.25, "fields_interval": 0.0, "plots": False},
         "start": {"shape": "circle"}}         # from rest: the particle deforms, remeshes


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.fixture(scope="module")
def sim():
    s = Simulation(case_from_dict(SMALL))
    s.advance_to(0.05)
    return s


def test_plain_lines_when_not_a_terminal(sim):
    out, clock = io.StringIO(), Clock()
    p = Progress(0.75, stream=out, clock=clock)
    p.start(sim)
    p.update(sim)
    clock.now += 5.0
    p.update(sim)
    assert out.getvalue() == ""                  # nothing before 10 s of wall time
    clock.now += 5.0
    p.update(sim)
    clock.now += 1.0
    p.update(sim)
    p.close(sim)
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in out.getvalue()
    t = f"{sim.state.t:.6g}"
    assert lines[0].startswith(f"almansi: t = {t} / 0.75 (") and "steps/s" in lines[0]
    assert "D0 0." in lines[0]
    assert "ETA" not in lines[0]          # no step since the start: no estimate yet


def test_terminal_bar_is_redrawn_in_place(sim):
    out, clock = Terminal(), Clock()
    p = Progress(0.75, stream=out, clock=clock)
    p.start(sim)
    p.update(sim)
    clock.now += 0.5
    p.update(sim)
    p.close(sim)
    text = out.getvalue()
    assert text.count("\r") == 3 and text.count("\n") == 1 and text.endswith("\n")
    assert "%" in text and "steps/s" in text and "D0 0." in text and "ETA" not in text


class FakeSim:
    """A simulation whose state the test advances (no particles)."""

    class _Stepper:
        def mesh_at(self, state):
            return types.SimpleNamespace(vertices=np.zeros((0, 2)), surfaces=[])

    def __init__(self):
        self.state = types.SimpleNamespace(t=0.0, step=0)
        self.stepper = self._Stepper()

    def step(self, dt=0.01):
        self.state = types.SimpleNamespace(t=self.state.t + dt, step=self.state.step + 1)


def test_eta_only_once_it_means_something():
    """The rates leave out the first step (which may compile the kernels); the time left
    is shown after MIN_STEPS steps and MIN_SECONDS of wall time, and is then right for a
    steady rate."""
    out, clock, fake = io.StringIO(), Clock(), FakeSim()
    p = Progress(1.0, stream=out, clock=clock, interval=0.0, notice_after=0)
    p.start(fake)
    clock.now += 30.0                         # a slow first step (compiling)
    fake.step()
    p.update(fake)
    for _ in range(Progress.MIN_STEPS - 1):
        clock.now += 0.1
        fake.step()
        p.update(fake)
    assert "ETA" not in out.getvalue()
    for _ in range(20):                       # 0.01 time units per 0.1 s of wall time
        clock.now += 0.1
        fake.step()
        p.update(fake)
    last = out.getvalue().splitlines()[-1]
    assert "ETA" in last and "10.0 steps/s" in last
    # 0.7 time units left at 0.1 per second: 7 s, not minutes or hours
    assert last.split("ETA ")[1].startswith("0:07"), last


def test_a_slow_first_step_is_announced():
    """No silence while the first step runs: after notice_after seconds one line says
    what the run is doing; a run whose first step ends earlier writes no such line."""
    out, fake = io.StringIO(), FakeSim()
    p = Progress(1.0, stream=out, notice_after=0.05)
    p.start(fake)
    time.sleep(0.5)
    text = out.getvalue()
    assert text.count("\n") == 1 and ("compiling the numerical kernels" in text
                                       or "taking the first step" in text)
    p.close(fake)
    out2, fake2 = io.StringIO(), FakeSim()
    p2 = Progress(1.0, stream=out2, notice_after=0.3, interval=1e9)
    p2.start(fake2)
    fake2.step()
    p2.update(fake2)
    time.sleep(0.6)
    assert out2.getvalue() == ""
    p2.close(fake2)


def test_quiet_writes_nothing(sim):
    out = Terminal()
    p = Progress(0.75, stream=out, quiet=True, interval=0.0)
    p.start(sim)
    p.update(sim, force=True)
    p.close(sim)
    assert out.getvalue() == ""


def test_run_log_and_progress_of_a_run(tmp_path, capfd):
    """A run with rejected first steps and a tight remesh threshold: run.log has the
    start, the rejections with their reason, the remesh with its reason, every output,
    the checkpoint and the final status; stderr (not a terminal) gets plain lines."""
    case = case_from_dict(SMALL | {"mesh": SMALL["mesh"] | {"remesh_min_angle": 24.0}})
    before = (log.level, list(log.handlers))
    summary = run(case, RunDirectory.create(tmp_path / "run"), quiet=False)
    assert (log.level, log.handlers) == before
    assert summary["remeshes"] >= 1 and summary["rejected_steps"] >= 1
    err = capfd.readouterr().err
    assert "\r" not in err and err.splitlines()[-1].startswith("almansi: t = 0.75 / 0.75 (100.0%)")
    text = (tmp_path / "run" / "run.log").read_text()
    lines = text.splitlines()
    assert "almansi 0.1.0: run of <dict>" in lines[0]
    assert any("step rejected at t = " in x and "local error estimate" in x for x in lines)
    assert any("remesh 1 at t = " in x and "minimum angle" in x for x in lines)
    for k, t in enumerate(("0.25", "0.5", "0.75"), start=1):
        assert any(f"output {k}: t = {t}, step " in x and "newton" in x for x in lines)
    assert any("checkpoint (end) at t = 0.75" in x for x in lines)
    assert "status completed at t = 0.75" in lines[-1]
    # a second run replaces the log; quiet writes nothing to stderr
    run(case_from_dict(SMALL), RunDirectory.create(tmp_path / "run", force=True), quiet=True)
    assert capfd.readouterr().err == ""
    assert (tmp_path / "run" / "run.log").read_text().count("run of") == 1


def test_remesh_now_is_logged_with_its_reason(tmp_path):
    sim = Simulation(case_from_dict(SMALL))
    sim.advance_to(0.05)
    handler = logging.FileHandler(tmp_path / "x.log")
    log.addHandler(handler)
    old = log.level
    log.setLevel(logging.INFO)
    try:
        sim.remesh_now("for the test")
    finally:
        log.removeHandler(handler)
        log.setLevel(old)
        handler.close()
    assert sim.last_remesh_reason == "for the test"
    assert "remesh 1 at t = 0.05 (step" in (tmp_path / "x.log").read_text()
    assert "for the test" in (tmp_path / "x.log").read_text()


def test_a_slow_set_up_is_announced():
    from almansi.simulation.progress import Notice
    out = io.StringIO()
    with Notice("meshing", after=0.05, stream=out):
        time.sleep(0.4)
    assert out.getvalue() == "almansi: meshing ...\n"
    quick, quiet = io.StringIO(), io.StringIO()
    with Notice("meshing", after=0.5, stream=quick):
        pass
    with Notice("meshing", after=0.0, stream=quiet, quiet=True):
        time.sleep(0.1)
    time.sleep(0.6)
    assert quick.getvalue() == "" and quiet.getvalue() == ""
