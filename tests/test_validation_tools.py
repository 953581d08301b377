"""almansi.validation and the scripts under tools/validate.

* the paper's mesh keys scale the element sizes with the surface nodes, and the targets
  say when a value meets them;
* the stress-test criteria tell steady, periodic and unsteady records apart, and a run
  that wrote a NaN is never clean;
* the tables of docs/validation.md and docs/stability.md are what the records in
  docs/data/ give (``python -m tools.validate.all --report``), and regenerating a page
  twice changes nothing;
* (slow) the --quick runs of validate_single, validate_multi and the stress tests end
  without an error and leave docs/ as it was.
"""
import json
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

from almansi.validation import criteria, paper

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


# ---------------------------------------------------------------------- paper
def test_mesh_keys_are_the_papers_at_150_nodes_and_scale_with_the_spacing():
    assert paper.mesh_keys() == {"surface_nodes": 150, "far_size": 0.25, "grading": 0.2}
    assert paper.mesh_keys(100)["far_size"] == pytest.approx(0.375)
    assert paper.mesh_keys(300)["far_size"] == pytest.approx(0.125)
    assert paper.mesh_keys(64)["far_size"] == paper.FAR_SIZE_CAP       # capped at 0.5
    case = paper.make_case()
    assert (case.channel.H, case.channel.L) == (8.0, 16.0)
    assert case.particles[0].center == (8.0, 4.0) or list(case.particles[0].center) == [8, 4]
    assert case.mesh.surface_nodes == 150 and case.mesh.far_size == 0.25


def test_with_keys_updates_sections_and_replaces_lists_without_touching_the_original():
    d = paper.single_case_table()
    e = paper.with_keys(d, flow={"Ca": 0.1}, particles=[{"center": [1.0, 1.0]}])
    assert e["flow"] == {"Re": 0.125, "Ca": 0.1} and e["particles"] == [{"center": [1.0, 1.0]}]
    assert d["flow"]["Ca"] == 0.2 and d["particles"][0]["center"] == [8.0, 4.0]


@pytest.mark.parametrize("name, good, bad", [
    ("table1_trace", 0.02, 0.031), ("table1_tau_xy", 2.09, 2.11),
    ("two_x_separation", 3.91, 3.89), ("waves_frequency_ratio", 1.09, 1.11),
])
def test_targets_are_met_inside_and_missed_outside(name, good, bad):
    t = paper.TARGETS[name]
    assert t.met(good) and not t.met(bad) and not t.met(float("nan"))


# ---------------------------------------------------------------------- criteria
def test_steady_periodic_and_unsteady_records_are_told_apart():
    t = np.arange(0.0, 30.0, 0.05)
    steady = 0.2 + 1e-5 * np.sin(t)
    periodic = 0.2 + 0.01 * np.sin(2 * np.pi * t / 3.0)
    growing = 0.2 + 0.01 * t / 30 * np.sin(2 * np.pi * t * (1 + t / 30) / 3.0)
    assert criteria.classify("completed", [], t, steady) == "steady"
    assert criteria.classify("completed", [], t, periodic) == "periodic"
    assert criteria.classify("completed", [], t, growing) == "unsteady"
    assert criteria.classify("failed", [], t, steady) == "failed"
    assert criteria.classify("completed", ["timeseries.csv:p0_D"], t, steady) \
        == "completed, NaN in output"
    assert criteria.relative_range(t, periodic, 5.0) == pytest.approx(0.1, rel=1e-2)


def test_a_run_is_clean_only_when_completed_or_stopped_with_its_state_and_no_nan():
    assert criteria.is_clean("completed", "completed", "", False, [])
    assert criteria.is_clean("failed", "failed", "step size below time.dt_min", True, [])
    assert not criteria.is_clean("failed", "failed", "step size below", False, [])
    assert not criteria.is_clean("crashed", "", "ValueError: x", False, [])
    assert not criteria.is_clean("completed", "completed", "", False, ["shapes/shape_1.csv"])
    # stopped from outside (a wall-clock cap, a kill): clean unless it wrote a NaN
    assert criteria.is_clean("stopped", "completed", "wall cap of 5 s at t = 1", False, [])
    assert criteria.is_clean("stopped", "", "no summary.json", False, [])
    assert not criteria.is_clean("stopped", "", "", False, ["timeseries.csv:p0_D"])


def test_a_wall_cap_stops_a_run_that_is_then_read_back_the_same(tmp_path):
    """run_table's wall cap ends a run early, written and resumable; outcome_of reads
    the same outcome from the directory, and a killed run (no summary.json) from its
    last row."""
    import tomllib

    from almansi.validation.runs import outcome_of, run_table
    from tests.tiny import tiny_case

    d = tomllib.loads(tiny_case(5.0, output="interval = 0.01\nplots = false"))
    out = tmp_path / "run"
    o = run_table(d, out, "tiny", wall_cap=1e-9)      # stops after its first step
    assert o.status == "stopped" and o.clean and o.final_time < 0.1
    assert o.message.startswith("wall cap of 1e-09 s at t = ")
    assert (out / "checkpoint.npz").exists()
    again = outcome_of(out, "tiny", 5.0)
    assert (again.status, again.message, again.steps) == (o.status, o.message, o.steps)
    # a run killed at t = 0.05 of its 5: no summary.json, the rows it wrote
    run_table(tomllib.loads(tiny_case(0.05, output="interval = 0.01\nplots = false")),
              out, "tiny")
    (out / "summary.json").unlink()
    killed = outcome_of(out, "tiny", 5.0)
    assert killed.status == "stopped" and killed.clean
    assert killed.message == "no summary.json: stopped from outside"
    assert killed.steps == int(killed.series["step"][-1]) >= 2
    assert killed.final_time == pytest.approx(0.05)
    # a run that ends before its t_end at its steady state has completed
    steady = run_table(tomllib.loads(tiny_case(
        5.0, time="steady_tol = 0.9\nsteady_window = 0.03",
        output="interval = 0.01\nplots = false")), out, "tiny")
    assert steady.final_time < 1.0 and steady.message.startswith("steady state at t = ")
    assert steady.status == outcome_of(out, "tiny", 5.0).status == "completed"


# ---------------------------------------------------------------------- the docs' tables
#: any spelling of a stress-test or validation command, old or new
COMMAND = re.compile(r"python (-m )?tools[./](validate[./])?(stress|validate_multi|"
                     r"validate_single)(\.py)?")


def tables(text: str, stop: str | None = None) -> list[str]:
    """The table rows of a page (up to ``stop``), with the commands' spelling normalised."""
    if stop and stop in text:
        text = text[:text.index(stop)]
    return [COMMAND.sub("CMD", line) for line in text.splitlines() if line.startswith("|")]


def run_tool(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_the_stability_tables_are_what_the_stress_records_give():
    from tools.validate.stress import report
    page = (DOCS / "stability.md").read_text()
    new = report.render(page)
    assert len(tables(new, "<!-- notes")) > 40
    assert tables(new, "<!-- notes") == tables(page, "<!-- notes")
    assert report.render(new) == new
    assert new[new.index(report.NOTES):].split("\n", 1)[1] == \
        re.split(r"<!-- notes: kept by [^>]*-->", page, maxsplit=1)[1].split("\n", 1)[1]


def test_the_validation_tables_are_what_the_single_and_multi_records_give():
    from tools.validate import validate_multi, validate_single
    page = (DOCS / "validation.md").read_text()
    rec = json.loads(validate_single.RECORD.read_text())
    new = validate_multi.page(validate_single.page(page, rec))
    assert len(tables(new)) > 30
    assert tables(new) == tables(page)
    assert validate_multi.page(validate_single.page(new, rec)) == new
    # what is written by hand after the generated parts is kept
    assert page[page.index(validate_multi.END):] in new


def test_report_without_write_changes_nothing_under_docs():
    pages = [DOCS / "validation.md", DOCS / "stability.md"]
    before = [p.read_bytes() for p in pages]
    out = run_tool("tools.validate.all", "--report")
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    assert [p.read_bytes() for p in pages] == before


# ---------------------------------------------------------------------- --quick runs
@pytest.mark.slow
@pytest.mark.parametrize("args", [
    ("tools.validate.validate_single", "--quick"),
    ("tools.validate.validate_multi", "two", "--quick"),
    ("tools.validate.stress", "dt", "--quick"),
    ("tools.validate.stress", "perturb", "--quick"),
], ids=["validate_single", "validate_multi-two", "stress-dt", "stress-perturb"])
def test_a_quick_run_ends_without_an_error_and_writes_nothing_under_docs(args, tmp_path):
    def written():          # what the validation scripts could write
        files = [DOCS / "validation.md", DOCS / "stability.md", *DOCS.glob("data/*")]
        return {p: p.stat().st_mtime_ns for p in files if p.is_file()}
    before = written()
    out = run_tool(*args, "--workdir", str(tmp_path)) if args[0] != \
        "tools.validate.validate_single" else run_tool(*args)
    assert out.returncode in (0, 1), out.stderr[-2000:]       # 1: a stress test that FAILs
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    assert written() == before
    if args[0] == "tools.validate.stress":
        assert re.search(rf"^(PASS|FAIL) {args[1]}: ", out.stdout, re.M), out.stdout[-2000:]
    else:
        assert "D" in out.stdout
