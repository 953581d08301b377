"""Command line: bad input exits 2 with one line on stderr and writes nothing.

The error cases run ``python -m almansi`` in a subprocess.  The exit codes of a run
(success, solver failure, interrupt) are checked in-process with a stand-in for
``almansi.simulation.loop`` that uses the run-directory API the way the solver does.
"""
import json
import math
import subprocess
import sys
import types

import numpy as np
import pytest

from almansi.config import case_from_dict, load_case, tomllib  # tomli on 3.10
from almansi.cli import main
from almansi.errors import SolverFailure
from almansi.io.rundir import RunDirectory, read_timeseries

P = "[[particles]]\ncenter = [{x}, {y}]\n"
FREE = "[channel]\nparticle_free = true\n"   # the least valid case: no particles

BAD = [
    # id, case text, extra arguments, text the one stderr line must contain
    ("syntax", "[flow]\nRe = = 1\n", [], "line 2"),
    ("unknown-section", "[flw]\nRe = 1\n", [], "flw: unknown section"),
    ("unknown-key", "[flow]\nReynolds = 1\n", [], "flow.Reynolds: unknown key 'flow.Reynolds'; "
                                                 "did you mean 'flow.Re'?"),
    ("wrong-type", '[channel]\nH = "eight"\n', [], "channel.H: expected a number"),
    ("bool-as-number", "[flow]\nRe = false\n", [], "flow.Re: expected a number, got boolean"),
    ("Re-negative", "[flow]\nRe = -1\n", [], "flow.Re: must be >= 0, got -1.0"),
    ("Ca-zero", "[flow]\nCa = 0\n", [], "flow.Ca: must be > 0"),
    ("particle-Ca", P.format(x=4, y=4) + "Ca = -0.1\n", [], "particles[0].Ca: must be > 0"),
    ("wall", P.format(x=4, y=7.8), [], "particles[0].center: particle crosses the wall"),
    ("overlap", P.format(x=4, y=4) + P.format(x=4.6, y=4), [],
     "particles[1].center: overlaps particles[0]"),
    ("overlap-periodic", P.format(x=15.9, y=4) + P.format(x=0.3, y=4), [],
     "particles[1].center: overlaps particles[0] across the periodic boundary"),
    ("surface-nodes", "[mesh]\nsurface_nodes = 8\n", [], "mesh.surface_nodes: must be >= 16"),
    ("t-end", "[time]\nt_end = 0\n", [], "time.t_end: must be > 0"),
    ("law", '[flow]\nlaw = "neohookean"\n', [], "flow.law: unknown constitutive law "
                                                "'neohookean' (valid: almansi, neo_hookean); "
                                                "did you mean 'neo_hookean'?"),
    ("scheme", '[time]\nscheme = "bdf"\n', [], "time.scheme: unknown time scheme 'bdf'"),
    ("linear", '[machine]\nlinear_solver = "pardis"\n', [], "machine.linear_solver: unknown linear solver "
                                                    "'pardis' (valid: superlu, pardiso); "
                                                    "did you mean 'pardiso'?"),
    ("override-bad-value", "", ["--set", "flow.Re=-3"], "flow.Re: must be >= 0"),
    ("override-unknown-key", "", ["--set", "time.tend=3"], "time.tend: unknown key 'time.tend'; "
                                                           "did you mean 'time.t_end'?"),
]


def snapshot(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def run_cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "almansi", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def assert_one_line_error(proc, *fragments):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stderr.count("\n") == 1 and proc.stderr.endswith("\n"), proc.stderr
    assert proc.stderr.startswith("almansi: error: "), proc.stderr
    for fragment in fragments:
        assert fragment in proc.stderr, proc.stderr


@pytest.fixture
def workdir(tmp_path):
    """A folder holding only the case file (written by the test) and a cwd inside it."""
    (tmp_path / "cwd").mkdir()
    return tmp_path


@pytest.mark.parametrize("text, extra, fragment", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_case_exits_2_and_writes_nothing(workdir, text, extra, fragment):
    case = workdir / "case.toml"
    case.write_text(text)
    before = snapshot(workdir)
    proc = run_cli([case, *extra], cwd=workdir / "cwd")
    assert_one_line_error(proc, f"{case}: ", fragment)
    assert proc.stdout == ""
    assert snapshot(workdir) == before


def test_missing_file(workdir):
    before = snapshot(workdir)
    proc = run_cli([workdir / "missing.toml"], cwd=workdir / "cwd")
    assert_one_line_error(proc, str(workdir / "missing.toml"), "no such case file")
    assert snapshot(workdir) == before


def test_directory_without_case_file(workdir):
    (workdir / "empty").mkdir()
    before = snapshot(workdir)
    proc = run_cli([workdir / "empty"], cwd=workdir / "cwd")
    assert_one_line_error(proc, str(workdir / "empty"), "no case.toml")
    assert snapshot(workdir) == before


def test_out_under_regular_file(workdir):
    case = workdir / "case.toml"
    case.write_text(FREE)
    (workdir / "blocker").write_text("not a folder")
    before = snapshot(workdir)
    target = workdir / "blocker" / "deep" / "run"
    proc = run_cli([case, "--out", target], cwd=workdir / "cwd")
    assert_one_line_error(proc, str(target), "cannot create run directory")
    assert snapshot(workdir) == before


def test_output_directory_under_regular_file(workdir):
    case = workdir / "case.toml"
    case.write_text(FREE + '[output]\ndirectory = "blocker/run"\n')
    (workdir / "blocker").write_text("not a folder")
    before = snapshot(workdir)
    proc = run_cli([case], cwd=workdir / "cwd")
    assert_one_line_error(proc, "blocker", "cannot create run directory")
    assert snapshot(workdir) == before


def test_out_is_a_regular_file(workdir):
    case = workdir / "case.toml"
    case.write_text(FREE)
    (workdir / "taken").write_text("x")
    before = snapshot(workdir)
    proc = run_cli([case, "--out", workdir / "taken"], cwd=workdir / "cwd")
    assert_one_line_error(proc, str(workdir / "taken"), "not a directory")
    assert snapshot(workdir) == before


def test_non_empty_run_directory_needs_force(workdir):
    case = workdir / "case.toml"
    case.write_text(FREE)
    (workdir / "run").mkdir()
    (workdir / "run" / "summary.json").write_text("{}")
    before = snapshot(workdir)
    proc = run_cli([case], cwd=workdir / "cwd")
    # the message names both ways on: overwrite, or continue the run there
    assert_one_line_error(proc, str(workdir / "run"), "use --force to overwrite it",
                          f"python -m almansi resume {workdir / 'run'} to continue it")
    assert snapshot(workdir) == before
    assert (workdir / "run" / "summary.json").read_text() == "{}"


def test_dry_run(workdir):
    case = workdir / "case.toml"
    case.write_text(P.format(x=4, y=4) + "[flow]\nRe = 0.25\n")
    before = snapshot(workdir)
    proc = run_cli([case, "--dry-run", "--set", "time.t_end=3", "--set", "time.scheme=bdf1"],
                   cwd=workdir / "cwd")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    printed = case_from_dict(tomllib.loads(proc.stdout))
    expected = load_case(case, overrides=["time.t_end=3", "time.scheme=bdf1"])
    assert printed == expected
    assert printed.flow.Re == 0.25 and printed.time.t_end == 3.0
    assert snapshot(workdir) == before


def test_help_has_example():
    proc = run_cli(["--help"], cwd=None)
    assert proc.returncode == 0
    assert "example" in proc.stdout and "--set" in proc.stdout


# ----------------------------------------------------------------------------- run exit codes

def fake_simulation(monkeypatch, behaviour):
    """Install a stand-in ``almansi.simulation.loop`` whose ``run`` calls ``behaviour``."""
    calls = []

    def run(case, rundir, quiet):
        calls.append((case, rundir, quiet))
        rundir.write_resolved(case)
        with rundir.timeseries(["t", "x", "step"]) as ts:
            for k in range(3):
                ts.append({"t": k * case.time.dt, "x": 1 / 3 + k, "step": k})
        return behaviour(rundir)

    import almansi.simulation  # noqa: F401 (the real package first, then the stand-in loop)
    module = types.ModuleType("almansi.simulation.loop")
    module.run = run
    monkeypatch.setitem(sys.modules, "almansi.simulation.loop", module)
    return calls


def succeed(rundir):
    summary = {"ok": True, "value": math.pi}
    rundir.write_summary(summary)
    return summary


def test_run_success_writes_outputs(tmp_path, monkeypatch, capsys):
    calls = fake_simulation(monkeypatch, succeed)
    case = tmp_path / "case.toml"
    case.write_text(P.format(x=4, y=4) + "[time]\ndt = 0.1\n")
    assert main([str(case), "--quiet"]) == 0
    (loaded, rundir, quiet), = calls
    assert quiet is True and isinstance(rundir, RunDirectory)
    assert rundir.path == tmp_path / "run"
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and str(tmp_path / "run") in out[0]

    resolved = (tmp_path / "run" / "case.resolved.toml").read_text()
    assert resolved.startswith("# almansi ")
    assert case_from_dict(tomllib.loads(resolved)) == loaded
    series = read_timeseries(tmp_path / "run")
    assert list(series) == ["t", "x", "step"]
    assert series["x"].tolist() == [1 / 3, 1 / 3 + 1, 1 / 3 + 2]  # exact, via %.17g
    assert series["step"].tolist() == [0.0, 1.0, 2.0]
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["value"] == math.pi
    assert not [p for p in (tmp_path / "run").iterdir() if p.name.endswith(".tmp")]


def test_run_force_reuses_directory(tmp_path, monkeypatch):
    fake_simulation(monkeypatch, succeed)
    case = tmp_path / "case.toml"
    case.write_text(FREE)
    out = tmp_path / "elsewhere" / "r1"
    out.mkdir(parents=True)
    (out / "summary.json").write_text("old")
    (out / "notes.txt").write_text("mine")
    assert main([str(case), "--out", str(out), "--quiet"]) == 2
    assert main([str(case), "--out", str(out), "--force", "--quiet"]) == 0
    assert json.loads((out / "summary.json").read_text())["ok"] is True
    assert (out / "notes.txt").read_text() == "mine"


def test_solver_failure_exits_3(tmp_path, monkeypatch, capsys):
    def fail(rundir):
        raise SolverFailure("Newton did not converge at t = 0.3")

    fake_simulation(monkeypatch, fail)
    case = tmp_path / "case.toml"
    case.write_text(FREE)
    assert main([str(case), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "Newton did not converge" in err and err.count("\n") == 1


def test_interrupt_exits_130(tmp_path, monkeypatch):
    def interrupt(rundir):
        raise KeyboardInterrupt

    fake_simulation(monkeypatch, interrupt)
    case = tmp_path / "case.toml"
    case.write_text(FREE)
    assert main([str(case), "--quiet"]) == 130


def test_other_errors_are_not_hidden(tmp_path, monkeypatch):
    def crash(rundir):
        raise ZeroDivisionError("bug")

    fake_simulation(monkeypatch, crash)
    case = tmp_path / "case.toml"
    case.write_text(FREE)
    with pytest.raises(ZeroDivisionError):
        main([str(case), "--quiet"])


# ----------------------------------------------------------------------------- subcommands

def test_run_subcommand_is_the_bare_form(tmp_path, monkeypatch, capsys):
    calls = fake_simulation(monkeypatch, succeed)
    case = tmp_path / "case.toml"
    case.write_text(FREE)
    assert main(["run", str(case), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    assert main([str(case), "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert main(["--quiet", str(case), "--out", str(tmp_path / "c")]) == 0
    assert [c[1].path.name for c in calls] == ["a", "b", "c"]
    assert calls[0][0] == calls[1][0] == calls[2][0]


@pytest.mark.parametrize("command", ["run", "resume", "plot", "sweep", "cases"])
def test_each_command_has_help_with_an_example(command):
    proc = run_cli([command, "--help"], cwd=None)
    assert proc.returncode == 0, proc.stderr
    assert "example" in proc.stdout and f"python -m almansi {command}" in proc.stdout


def test_cases_lists_the_shipped_cases():
    proc = run_cli(["cases"], cwd=None)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    names = [line.split()[0] for line in lines]
    assert {"quickstart", "couette_startup", "ca_sweep/sweep.toml"} <= set(names)
    quick = lines[names.index("quickstart")]
    assert quick.split(None, 1)[1].startswith("Quick start: one elastic particle")


def _not_a_run(workdir):
    d = workdir / "notarun"
    d.mkdir()
    (d / "notes.txt").write_text("hello")
    return d


def test_resume_of_a_directory_that_is_not_a_run(workdir):
    d = _not_a_run(workdir)
    before = snapshot(workdir)
    proc = run_cli(["resume", d], cwd=workdir / "cwd")
    assert_one_line_error(proc, f"{d}: not a run directory (no case.resolved.toml)")
    assert snapshot(workdir) == before


def test_resume_of_a_missing_directory(workdir):
    proc = run_cli(["resume", workdir / "gone"], cwd=workdir / "cwd")
    assert_one_line_error(proc, f"{workdir / 'gone'}: no such run directory")
    assert not (workdir / "gone").exists()


def test_plot_of_a_directory_that_is_not_a_run(workdir):
    d = _not_a_run(workdir)
    before = snapshot(workdir)
    proc = run_cli(["plot", d], cwd=workdir / "cwd")
    assert_one_line_error(proc, f"{d}: not a run directory")
    assert snapshot(workdir) == before


def test_plot_of_a_run_without_timeseries(workdir):
    d = workdir / "r"
    d.mkdir()
    (d / "case.resolved.toml").write_text("")
    before = snapshot(workdir)
    proc = run_cli(["plot", d], cwd=workdir / "cwd")
    assert_one_line_error(proc, f"{d}: timeseries.csv: missing")
    assert snapshot(workdir) == before


def test_plot_regenerates_the_plots(tmp_path, capsys):
    d = tmp_path / "run"
    rd = RunDirectory.create(d)
    rd.write_resolved(load_case_text(tmp_path, FREE))      # no particles: couette.png
    with rd.timeseries(["time", "kinetic_energy", "couette_error_l2"]) as ts:
        for k in range(1, 4):
            ts.append({"time": 0.5 * k, "kinetic_energy": 1.0 - 0.1 * k,
                       "couette_error_l2": 10.0 ** -k})
    assert main(["plot", str(d)]) == 0
    assert capsys.readouterr().out.split() == [str(d / "plots" / "couette.png")]
    assert (d / "plots" / "couette.png").stat().st_size > 1000


def test_plot_of_a_broken_timeseries(tmp_path, capsys):
    d = tmp_path / "run"
    rd = RunDirectory.create(d)
    rd.write_resolved(load_case_text(tmp_path, FREE))
    with rd.timeseries(["t", "x"]) as ts:
        ts.append({"t": 0.0, "x": 1.0})
    assert main(["plot", str(d)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{d}: cannot plot" in err and "'time'" in err


def test_sweep_over_an_unknown_key(workdir):
    (workdir / "case.toml").write_text(FREE)
    sweep = workdir / "sweep.toml"
    sweep.write_text('base = "case.toml"\n[parameters]\n"flow.Reynolds" = [1, 2]\n')
    before = snapshot(workdir)
    proc = run_cli(["sweep", sweep], cwd=workdir / "cwd")
    assert_one_line_error(proc, f"{sweep}: flow.Reynolds: unknown key 'flow.Reynolds'; "
                                "did you mean 'flow.Re'?")
    assert snapshot(workdir) == before


def test_run_subcommand_out_under_a_regular_file(workdir):
    case = workdir / "case.toml"
    case.write_text(FREE)
    (workdir / "somefile").write_text("x")
    before = snapshot(workdir)
    proc = run_cli(["run", case, "--out", workdir / "somefile" / "run"], cwd=workdir / "cwd")
    assert_one_line_error(proc, str(workdir / "somefile" / "run"), "cannot create run directory")
    assert snapshot(workdir) == before


# ----------------------------------------------------------------------------- resume wiring

def _run_dir(tmp_path):
    d = tmp_path / "r"
    rd = RunDirectory.create(d)
    rd.write_resolved(load_case_text(tmp_path, FREE))
    return d


def load_case_text(tmp_path, text):
    f = tmp_path / "c.toml"
    f.write_text(text)
    return load_case(f)


def test_resume_calls_simulation_resume(tmp_path, monkeypatch, capsys):
    import almansi.simulation as simulation
    calls = []
    monkeypatch.setattr(simulation, "resume",
                        lambda path, quiet, t_end: calls.append((path, quiet, t_end)))
    d = _run_dir(tmp_path)
    assert main(["resume", str(d), "--quiet"]) == 0
    assert main(["resume", str(d), "--t-end", "25"]) == 0
    assert calls == [(d, True, None), (d, False, 25.0)]
    assert str(d) in capsys.readouterr().out

    def fail(path, quiet, t_end):
        raise SolverFailure("Newton did not converge")

    monkeypatch.setattr(simulation, "resume", fail)
    assert main(["resume", str(d)]) == 3
    assert "Newton did not converge" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "1e999"])
def test_resume_refuses_a_non_finite_end_time(workdir, value):
    """Refused when the arguments are read (not for a reason the checkpoint gives)."""
    d = _run_dir(workdir)
    before = snapshot(workdir)
    proc = run_cli(["resume", d, f"--t-end={value}"], cwd=workdir / "cwd")
    assert_one_line_error(proc, f"argument --t-end: must be a finite time, got '{value}'",
                          "python -m almansi resume --help")
    assert "checkpoint" not in proc.stderr and proc.stdout == ""
    assert snapshot(workdir) == before


def test_resume_refuses_a_non_number_end_time(workdir, capsys):
    d = _run_dir(workdir)
    with pytest.raises(SystemExit) as exc:
        main(["resume", str(d), "--t-end", "later"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err == ("almansi: error: argument --t-end: expected a number, got 'later' "
                   "(see 'python -m almansi resume --help')\n")


def test_usage_errors_are_one_line(workdir):
    proc = run_cli(["resume"], cwd=workdir / "cwd")
    assert_one_line_error(proc, "RUNDIR", "python -m almansi resume --help")
    proc = run_cli([], cwd=workdir / "cwd")
    assert_one_line_error(proc, "COMMAND")


def test_plot_redraws_the_snapshot_from_the_checkpoint(tmp_path, capsys):
    from matplotlib.image import imread
    from tiny import tiny_case

    case = tmp_path / "case.toml"
    case.write_text(tiny_case(0.03, output="interval = 0.01\nplots = true"))
    d = tmp_path / "run"
    assert main([str(case), "--out", str(d), "--quiet"]) == 0
    drawn = imread(d / "plots" / "snapshot.png")
    made = sorted(f.name for f in (d / "plots").iterdir())
    for f in (d / "plots").iterdir():
        f.unlink()
    capsys.readouterr()
    assert main(["plot", str(d)]) == 0
    out = capsys.readouterr()
    assert out.out.split() == [str(d / "plots" / n) for n in ("deformation.png", "shapes.png",
                                                             "rheology.png", "snapshot.png")]
    assert sorted(f.name for f in (d / "plots").iterdir()) == made   # all the run drew
    assert out.err == ""
    # the same state drawn the same way: the run's own figure, pixel for pixel
    assert np.array_equal(imread(d / "plots" / "snapshot.png"), drawn)


def test_plot_says_why_there_is_no_snapshot(tmp_path, capsys):
    d = tmp_path / "run"
    rd = RunDirectory.create(d)
    rd.write_resolved(load_case_text(tmp_path, FREE))
    with rd.timeseries(["time", "kinetic_energy", "couette_error_l2"]) as ts:
        ts.append({"time": 0.5, "kinetic_energy": 1.0, "couette_error_l2": 0.1})
    assert main(["plot", str(d)]) == 0
    out = capsys.readouterr()
    assert out.out.split() == [str(d / "plots" / "couette.png")]
    assert out.err == (f"almansi: plots/snapshot.png not redrawn: {d}: no checkpoint.npz "
                       "(the run saved no state to draw)\n")
    (d / "checkpoint.npz").write_bytes(b"not a checkpoint")
    assert main(["plot", str(d)]) == 0
    err = capsys.readouterr().err
    assert err.startswith("almansi: plots/snapshot.png not redrawn: ")
    assert "cannot read checkpoint" in err and err.count("\n") == 1
    assert not (d / "plots" / "snapshot.png").exists()
