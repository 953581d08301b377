"""[run] accuracy: the settings chosen from the error model, the mean steady stop, and the
accuracy object of summary.json (almansi/config/accuracy.py, almansi/simulation/steady.py)."""
import json
import math
import pathlib

import numpy as np
import pytest

from almansi.config import CaseError, case_from_dict, case_to_toml, override_case, tomllib
from almansi.config import accuracy as acc
from almansi.simulation.loop import SteadyWatch
from almansi.simulation.steady import MeanSteadyWatch, mean_change

ROOT = pathlib.Path(__file__).resolve().parents[1]
ONE = {"particles": [{"center": [8.0, 4.0]}]}


def with_accuracy(a, ca=0.2, **sections):
    d = {"run": {"accuracy": a}, "flow": {"Ca": ca}} | ONE
    for name, table in sections.items():
        d[name] = d.get(name, {}) | table
    return case_from_dict(d)


@pytest.mark.parametrize("ca", [0.02, 0.05, 0.2, 0.5, 1.0])
def test_a_tighter_request_never_asks_for_less(ca):
    requests = [0.1, 0.03, 1e-2, 3e-3, 1e-3, 5e-4, 3e-4, 1e-4]
    choices = [acc.choose(a, [ca]) for a in requests]
    for loose, tight in zip(choices, choices[1:]):
        assert tight.surface_nodes >= loose.surface_nodes
        assert tight.far_size <= loose.far_size
        assert tight.tol <= loose.tol
        assert tight.steady_tol < loose.steady_tol
    assert choices[-1].surface_nodes > choices[0].surface_nodes
    for c in choices:
        prior = acc.a_priori(c.surface_nodes, c.tol, ca)
        # the a priori part fits in its shares of the request, unless a bound stopped it
        assert (prior["mesh"] <= acc.MESH_SHARE * c.accuracy * (1 + 1e-9)
                or c.surface_nodes == acc.NODES_MAX)
        assert prior["time"] <= acc.TIME_SHARE * c.accuracy * (1 + 1e-9) or c.tol == acc.TOL_MIN
        left = (1 - acc.MESH_SHARE - acc.TIME_SHARE - acc.STEADY_SHARE) * c.accuracy
        assert (acc.K_S * acc.range_model(c.surface_nodes, c.tol) <= left * (1 + 1e-9)
                or c.surface_nodes == acc.NODES_MAX)


def test_a_case_with_accuracy_resolves_to_the_chosen_settings():
    case = with_accuracy(1e-3)
    c = acc.choose(1e-3, [0.2])
    assert (case.mesh.surface_nodes, case.mesh.far_size, case.mesh.grading) == \
        (c.surface_nodes, c.far_size, c.grading)
    assert (case.time.tol, case.time.steady_tol, case.time.steady_window,
            case.time.steady_measure) == (c.tol, c.steady_tol, acc.WINDOW, "mean")
    assert case.time.t_end == acc.T_END_CAP             # unset: the cap
    assert with_accuracy(1e-3, time={"t_end": 15.0}).time.t_end == 15.0
    # the resolved case says what was chosen and reads back into the same case
    text = case_to_toml(case)
    assert text.startswith("# run.accuracy = 0.001 chose mesh.surface_nodes = "
                           f"{c.surface_nodes},")
    assert case_from_dict(tomllib.loads(text)) == case
    # a request for Ca = 0.05 asks for more nodes than one at Ca = 0.2 (fitted)
    assert with_accuracy(1e-3, ca=0.05).mesh.surface_nodes > case.mesh.surface_nodes
    # a case without a request writes no [run] table and keeps its defaults
    plain = case_from_dict(ONE)
    assert plain.run.accuracy is None and "[run]" not in case_to_toml(plain)
    assert plain.time.steady_measure == "range"


def test_choose_false_keeps_the_settings_as_written():
    # what case.resolved.toml writes: a run resumes with what it ran, whatever the model
    case = with_accuracy(1e-3, run={"choose": False}, mesh={"surface_nodes": 40},
                         time={"tol": 2e-3})
    assert (case.mesh.surface_nodes, case.time.tol, case.time.t_end) == (40, 2e-3, 10.0)
    assert case.time.steady_measure == "range"           # nothing chosen
    text = case_to_toml(with_accuracy(1e-3))
    assert "[run]\naccuracy = 0.001\nchoose = false\n" in text
    # and an override of the written case chooses again
    again = override_case(with_accuracy(1e-3), ["flow.Ca=0.5"])
    assert again.run.choose and again.mesh.surface_nodes == acc.choose(1e-3, [0.5]).surface_nodes


def test_several_particles_take_the_largest_mesh_term():
    d = {"run": {"accuracy": 1e-3}, "channel": {"L": 32.0},
         "particles": [{"center": [8.0, 4.0], "Ca": 0.2}, {"center": [24.0, 4.0], "Ca": 0.05}]}
    case = case_from_dict(d)
    assert case.mesh.surface_nodes == acc.choose(1e-3, [0.05]).surface_nodes


@pytest.mark.parametrize("section,key,value", [
    ("mesh", "surface_nodes", 150), ("mesh", "far_size", 0.25), ("time", "tol", 1e-4),
    ("time", "steady_tol", 0.0), ("time", "steady_measure", "range")])
def test_setting_a_chosen_key_otherwise_is_refused(section, key, value):
    with pytest.raises(CaseError, match=rf"{section}\.{key}: set to .*, but run\.accuracy = "
                                        r"0\.001 chooses .*leave"):
        with_accuracy(1e-3, **{section: {key: value}})
    with pytest.raises(CaseError, match=rf"{section}\.{key}: set to"):
        override_case(case_from_dict(ONE), ["run.accuracy=1e-3", f"{section}.{key}={value!r}"
                                            if not isinstance(value, str) else
                                            f"{section}.{key}={value}"])
    # the value it would choose is accepted
    chosen = dict((f"{s}.{k}", v) for (s, k), v in acc.choose(1e-3, [0.2]).values().items())
    assert with_accuracy(1e-3, **{section: {key: chosen[f"{section}.{key}"]}}) == \
        with_accuracy(1e-3)


def test_accuracy_needs_a_steady_state_of_particles():
    with pytest.raises(CaseError, match=r"run\.accuracy: the case has no particles"):
        case_from_dict({"run": {"accuracy": 1e-3}, "channel": {"particle_free": True}})
    with pytest.raises(CaseError, match=r"run\.accuracy: only with steady wall motion"):
        with_accuracy(1e-3, channel={"stop_time": 5.0})


@pytest.mark.parametrize("a", [1e-5, 0.5, 0.0])
def test_an_accuracy_out_of_range_is_refused(a):
    with pytest.raises(CaseError, match=r"run\.accuracy: must be"):
        with_accuracy(a)


def test_the_constants_are_the_fit():
    model = json.loads((ROOT / "docs" / "data" / "accuracy_model.json").read_text())
    assert acc.CA_FIT == tuple(model["ca_fit"])
    assert np.allclose(acc.LOG_C, model["log_c"], rtol=0, atol=1e-3)
    assert np.allclose(acc.P_FIT, model["p"], rtol=0, atol=1e-3)
    assert np.allclose(acc.C_T, model["c_t"], rtol=1e-3, atol=0)
    for name in ("SAFETY", "K_S", "R_LOG", "R_N", "R_TOL"):
        assert math.isclose(getattr(acc, name), model[name.lower()], rel_tol=1e-3), name
    assert acc.WINDOW == model["window"]
    # the a priori part bounds every point of the fit
    for q in model["points"]:
        prior = acc.a_priori(q["nodes"], q["tol"], q["Ca"])["total"]
        assert q["error"] <= prior * (1 + 1e-3), q


def test_the_mean_stop_averages_a_lasting_oscillation_out():
    t = np.arange(0.5, 30.01, 0.5)
    D = 0.2 * (1 - np.exp(-2 * t)) * (1 + 3e-3 * np.sin(2 * np.pi * t / 6.5))
    phi = 40.0 + 0.05 * np.sin(2 * np.pi * t / 6.5)
    rng, mean = SteadyWatch(1, 1e-3, 6.5), MeanSteadyWatch(1, 1e-4, 6.5)
    stops = {"range": None, "mean": None}
    for k, ti in enumerate(t):
        row = {"time": ti, "p0_D": D[k], "p0_phi": phi[k]}
        for name, w in (("range", rng), ("mean", mean)):
            if w.update(row) and stops[name] is None:
                stops[name] = ti
    assert stops["range"] is None                      # 0.6% range: never within 0.1%
    assert stops["mean"] is not None and stops["mean"] <= 14.0
    k = int(np.searchsorted(t, stops["mean"]))
    st = mean_change(t[:k + 1], D[:k + 1, None], phi[:k + 1, None], 6.5)
    assert abs(st["D"][0] / 0.2 - 1) < 1e-4 and st["change"][0] <= 1e-4
    assert st["range"][0] == pytest.approx(6e-3, rel=0.05)


def test_summary_carries_the_accuracy(tmp_path):
    from almansi.io.rundir import RunDirectory
    from almansi.simulation.loop import run
    case = case_from_dict({"run": {"accuracy": 0.05}, "flow": {"Ca": 0.2}, **ONE,
                           "time": {"t_end": 12.0},
                           "output": {"fields_interval": 0.0, "plots": False}},
                          base_dir=tmp_path)
    assert case.mesh.surface_nodes == acc.NODES_MIN and case.time.tol == acc.TOL_MAX
    summary = run(case, RunDirectory.create(tmp_path / "run"), quiet=True)
    a = summary["accuracy"]
    assert a["requested"] == 0.05 and a["steady_stop"] and a["reached"]
    assert summary["final_time"] < 12.0                 # it ended at its steady state
    assert 0 < a["estimated"] <= 0.05
    assert a["settings"]["mesh.surface_nodes"] == acc.NODES_MIN
    p = a["particles"][0]
    assert p["estimated"] == pytest.approx(p["a_priori"]["total"] + p["uncertainty"])
    assert abs(p["D"] / 0.2039 - 1) < 0.05
    on_disk = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert on_disk["accuracy"]["estimated"] == a["estimated"]


def test_a_sweep_chooses_per_point(tmp_path):
    from almansi.simulation.sweep import load_sweep
    (tmp_path / "case.toml").write_text('[run]\naccuracy = 1e-3\n[[particles]]\n'
                                        'center = [8.0, 4.0]\n')
    (tmp_path / "sweep.toml").write_text('base = "case.toml"\n[parameters]\n'
                                         '"flow.Ca" = [0.05, 0.5]\n"run.accuracy" = [1e-2, 1e-3]\n')
    points = load_sweep(tmp_path / "sweep.toml").points
    for p in points:
        c = acc.choose(p.case.run.accuracy, [p.case.flow.Ca])
        assert (p.case.mesh.surface_nodes, p.case.time.tol) == (c.surface_nodes, c.tol)
    assert len({p.case.mesh.surface_nodes for p in points}) > 1
