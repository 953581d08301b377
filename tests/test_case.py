"""Case files: defaults, round trip, overrides, geometry checks and every bad input."""
import dataclasses
import math
import pathlib

import pytest

from almansi.config import (CHOICES, MOVED_KEYS, SECTIONS, Case, CaseError, Registry,
                            UnknownName, apply_overrides, case_from_dict, case_notes,
                            case_to_toml, check_name, load_case, override_case,
                            periodic_distance, tomllib)
from almansi.config.registry import CONSTITUTIVE_LAWS, LINEAR_SOLVERS, TIME_SCHEMES

#: The least case: a channel without particles, which must be asked for.
FREE = {"channel": {"particle_free": True}}
FREE_TEXT = "[channel]\nparticle_free = true\n"


def write_case(tmp_path, text, name="case.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def case_error(tmp_path, text) -> tuple[str, pathlib.Path]:
    path = write_case(tmp_path, text)
    with pytest.raises(CaseError) as info:
        load_case(path)
    return str(info.value), path


# ----------------------------------------------------------------------------- good cases

def test_defaults():
    case = case_from_dict(FREE)
    assert (case.flow.Re, case.flow.Ca, case.flow.law) == (0.125, 0.2, "almansi")
    assert (case.channel.H, case.channel.L, case.channel.wall_speed) == (8.0, 16.0, 1.0)
    assert case.particles == ()
    assert (case.mesh.surface_nodes, case.mesh.far_size, case.mesh.grading,
            case.mesh.wall_size) == (100, 0.5, 0.25, None)
    assert (case.time.t_end, case.time.dt, case.time.scheme) == (10.0, 0.01, "bdf2")
    assert (case.output.directory, case.output.interval) == ("run", 0.5)
    assert case.output.checkpoint_interval == 120.0
    assert (case.machine.linear_solver, case.machine.factor_precision, case.solver.newton_tol,
            case.solver.newton_max_iter) == ("superlu", "single", None, 12)
    assert (case.experimental.surface_normals, case.experimental.supg,
            case.experimental.surface_term) == ("upwind", 0.0, False)
    assert case.channel.particle_free is True and case.overrides == ()
    assert case.newton_tolerance() == pytest.approx(1e-5)     # 0.01 x time.tol
    assert (case.time.adaptive, case.time.tol, case.channel.stop_time) == (True, 1e-3, None)
    assert case.flow.law in CONSTITUTIVE_LAWS
    assert case.time.scheme in TIME_SCHEMES
    assert case.machine.linear_solver in LINEAR_SOLVERS


def test_newton_tolerance_follows_time_tol_unless_set():
    """Unset: a hundredth of time.tol, at most 1e-5; set: as given."""
    assert case_from_dict(FREE | {"time": {"tol": 1e-4}}).newton_tolerance() == pytest.approx(1e-6)
    assert case_from_dict(FREE | {"time": {"tol": 1e-2}}).newton_tolerance() == pytest.approx(1e-5)
    assert case_from_dict(FREE | {"time": {"tol": 1e-4},
                                  "solver": {"newton_tol": 1e-8}}).newton_tolerance() == 1e-8


def test_particle_defaults_and_ca_fallback():
    case = case_from_dict({"flow": {"Ca": 0.3},
                           "particles": [{"center": [4, 4]}, {"center": [8, 4], "Ca": 0.1}]})
    p = case.particles[0]
    assert p.center == (4.0, 4.0) and isinstance(p.center[0], float)
    assert p.diameter == 1.0 and p.Ca is None
    assert case.particle_ca(0) == 0.3
    assert case.particle_ca(1) == 0.1


def test_cases_are_frozen():
    case = case_from_dict(FREE)
    with pytest.raises(dataclasses.FrozenInstanceError):
        case.flow.Re = 1.0


def test_int_accepted_for_float():
    case = case_from_dict({"flow": {"Re": 1, "Ca": 2}, "channel": {"H": 10, "particle_free": True}})
    assert case.flow.Re == 1.0 and isinstance(case.flow.Re, float)
    assert isinstance(case.channel.H, float)


def test_load_file_and_directory(tmp_path):
    path = write_case(tmp_path, FREE_TEXT + "[flow]\nRe = 0.5\n")
    by_file, by_dir = load_case(path), load_case(tmp_path)
    assert by_file == by_dir
    assert by_file.flow.Re == 0.5
    assert by_file.source == str(path) and by_dir.source == str(path)
    assert by_file.base_dir == tmp_path.absolute()


def test_output_path_relative_to_case_folder(tmp_path, monkeypatch):
    sub = tmp_path / "cases" / "one"
    sub.mkdir(parents=True)
    write_case(sub, FREE_TEXT + '[output]\ndirectory = "out/a"\n')
    monkeypatch.chdir(tmp_path)
    case = load_case("cases/one")
    assert case.output_path() == sub.absolute() / "out" / "a"
    absolute = tmp_path / "elsewhere"
    case = case_from_dict(FREE | {"output": {"directory": str(absolute)}}, base_dir=sub)
    assert case.output_path() == absolute


FULL = """\
[flow]
Re = 0.0
Ca = 0.05
law = "neo_hookean"

[channel]
H = 6
L = 12.5
wall_speed = -0.3

[[particles]]
center = [0.0, 3.0]
diameter = 1.5

[[particles]]
center = [6.1, 2.0]
diameter = 0.7
Ca = 0.125

[mesh]
surface_nodes = 64
far_size = 0.3
grading = 0.1
wall_size = 0.2

[time]
t_end = 2.0
dt = 2.0
scheme = "bdf1"

[output]
directory = "out \\"quoted\\" \\\\ dir"
interval = 0.1
checkpoint_interval = 0.0

[solver]
newton_tol = 1e-12
newton_max_iter = 30

[machine]
linear_solver = "pardiso"
factor_precision = "double"
"""


@pytest.mark.parametrize("text", [FREE_TEXT, FULL], ids=["defaults", "full"])
def test_round_trip(tmp_path, text):
    case = load_case(write_case(tmp_path, text))
    toml = case_to_toml(case)
    again = case_from_dict(tomllib.loads(toml))
    assert again == case
    assert case_to_toml(again) == toml
    (tmp_path / "again").mkdir()
    back = load_case(write_case(tmp_path / "again", toml))
    assert back == case


def test_round_trip_keeps_values_exactly():
    case = case_from_dict({"flow": {"Re": 0.1 + 0.2}, "time": {"dt": 1 / 3},
                           "particles": [{"center": [math.pi, math.e], "Ca": 1e-7}]})
    again = case_from_dict(tomllib.loads(case_to_toml(case)))
    assert again.flow.Re == 0.1 + 0.2
    assert again.time.dt == 1 / 3
    assert again.particles[0].center == (math.pi, math.e)
    assert again.particles[0].Ca == 1e-7


def test_full_case_values(tmp_path):
    case = load_case(write_case(tmp_path, FULL))
    assert case.flow.law == "neo_hookean"
    assert case.channel.wall_speed == -0.3
    assert len(case.particles) == 2
    assert case.particles[1].Ca == 0.125
    assert case.output.directory == 'out "quoted" \\ dir'
    assert case.output.checkpoint_interval == 0.0


# ----------------------------------------------------------------------------- overrides

def test_overrides():
    d = {"flow": {"Re": 0.1}, "particles": [{"center": [4, 4]}]}
    out = apply_overrides(d, ["flow.Re=0.5", "particles.0.diameter=1.2", "time.scheme=bdf1",
                              "particles.1.center=[10, 4]", 'output.directory="a b"',
                              "mesh.surface_nodes = 200"])
    assert out is d
    case = case_from_dict(d)
    assert case.flow.Re == 0.5
    assert case.particles[0].diameter == 1.2
    assert case.particles[1].center == (10.0, 4.0)
    assert case.time.scheme == "bdf1"
    assert case.output.directory == "a b"
    assert case.mesh.surface_nodes == 200


def test_overrides_in_load_case(tmp_path):
    path = write_case(tmp_path, FREE_TEXT + "[flow]\nRe = 0.1\n")
    assert load_case(path, overrides=["flow.Re=2"]).flow.Re == 2.0


def test_override_unknown_key_is_suggested(tmp_path):
    path = write_case(tmp_path, "")
    with pytest.raises(CaseError, match=r"flow\.Reynolds: .*did you mean 'flow\.Re'\?"):
        load_case(path, overrides=["flow.Reynolds=1"])


def test_override_value_is_validated(tmp_path):
    path = write_case(tmp_path, "")
    with pytest.raises(CaseError, match=r"flow\.Re: must be >= 0, got -1\.0"):
        load_case(path, overrides=["flow.Re=-1"])


@pytest.mark.parametrize("item", ["flow.Re", "Re=1", "=1", "flow..Re=1",
                                  "particles.3.diameter=1", "flow.Re.x=1"])
def test_bad_override(item):
    with pytest.raises(CaseError) as info:
        apply_overrides({"flow": {"Re": 1.0}, "particles": [{"center": [4, 4]}]}, [item])
    assert "\n" not in str(info.value)


# ----------------------------------------------------------------------------- geometry

def test_periodic_distance():
    assert periodic_distance((0.2, 4.0), (15.8, 4.0), 16.0) == (pytest.approx(0.4), True)
    assert periodic_distance((3.0, 4.0), (6.0, 8.0), 16.0) == (5.0, False)
    assert periodic_distance((1.0, 1.0), (15.0, 1.0), 16.0)[0] == pytest.approx(2.0)


def test_particles_apart_across_period_are_fine():
    case = case_from_dict({"particles": [{"center": [0.6, 4]}, {"center": [15.3, 4]}]})
    assert len(case.particles) == 2


def test_touching_particles_are_refused():
    """Touching surfaces leave no gap for the mesh: refused at load, not by the mesher."""
    with pytest.raises(CaseError, match="gap to particles\\[0\\] is 0 diameters"):
        case_from_dict({"particles": [{"center": [4, 4]}, {"center": [5, 4]}]})


def test_overlap_across_periodic_boundary():
    # 0.2 and 15.5 are 15.3 apart directly but only 0.7 apart through x = L.
    with pytest.raises(CaseError, match=r"particles\[1\]\.center: overlaps particles\[0\] "
                                        r"across the periodic boundary"):
        case_from_dict({"particles": [{"center": [0.2, 4]}, {"center": [15.5, 4]}]})


def test_overlap_across_periodic_boundary_depends_on_L():
    d = {"particles": [{"center": [0.2, 4]}, {"center": [15.5, 4]}], "channel": {"L": 30}}
    assert len(case_from_dict(d).particles) == 2


# ----------------------------------------------------------------------------- bad input

P = "[[particles]]\ncenter = [{x}, {y}]\n"

BAD = [
    # id, case text, key named in the message, fragment of the message
    ("syntax", "[flow]\nRe = 0.5\nCa = \n", "line 3", "TOML syntax error"),
    ("syntax-header", "[flow\nRe = 1\n", "line 1", "TOML syntax error"),
    ("unknown-section", "[flw]\nRe = 1\n", "flw", "unknown section 'flw'; did you mean 'flow'?"),
    ("unknown-key", "[flow]\nReynolds = 1\n", "flow.Reynolds",
     "unknown key 'flow.Reynolds'; did you mean 'flow.Re'?"),
    ("unknown-key-typo", "[mesh]\nsurface_node = 100\n", "mesh.surface_node",
     "did you mean 'mesh.surface_nodes'?"),
    ("unknown-particle-key", P.format(x=4, y=4) + "diam = 1\n", "particles[0].diam",
     "did you mean 'particles[0].diameter'?"),
    ("section-not-table", "flow = 1\n", "flow", "must be a table"),
    ("particles-not-array", "[particles]\ncenter = [4, 4]\n", "particles",
     "must be an array of tables"),
    ("string-for-number", '[flow]\nRe = "0.5"\n', "flow.Re", "expected a number, got string"),
    ("bool-for-number", "[flow]\nCa = true\n", "flow.Ca", "expected a number, got boolean"),
    ("bool-for-int", "[solver]\nnewton_max_iter = true\n", "solver.newton_max_iter",
     "expected an integer, got boolean"),
    ("float-for-int", "[mesh]\nsurface_nodes = 20.5\n", "mesh.surface_nodes",
     "expected an integer"),
    ("number-for-string", "[flow]\nlaw = 1\n", "flow.law", "expected a string"),
    ("nan", "[channel]\nH = nan\n", "channel.H", "must be finite"),
    ("Re-negative", "[flow]\nRe = -1\n", "flow.Re", "must be >= 0, got -1.0"),
    ("Ca-zero", "[flow]\nCa = 0\n", "flow.Ca", "must be > 0, got 0.0"),
    ("Ca-negative", "[flow]\nCa = -0.2\n", "flow.Ca", "must be > 0"),
    ("particle-Ca-zero", P.format(x=4, y=4) + "Ca = 0.0\n", "particles[0].Ca", "must be > 0"),
    ("particle-Ca-negative", P.format(x=4, y=4) + P.format(x=8, y=4) + "Ca = -1\n",
     "particles[1].Ca", "must be > 0"),
    ("particle-diameter-zero", P.format(x=4, y=4) + "diameter = 0\n",
     "particles[0].diameter", "must be > 0"),
    ("particle-diameter-string", P.format(x=4, y=4) + 'diameter = "big"\n',
     "particles[0].diameter", "expected a number"),
    ("particle-no-center", "[[particles]]\ndiameter = 1.0\n", "particles[0].center", "missing"),
    ("particle-center-3", "[[particles]]\ncenter = [1, 2, 3]\n", "particles[0].center",
     "expected an array of 2 numbers"),
    ("particle-center-bool", "[[particles]]\ncenter = [1, true]\n", "particles[0].center",
     "expected a number, got boolean"),
    ("particle-x-negative", P.format(x=-0.5, y=4), "particles[0].center", "outside [0, L)"),
    ("particle-x-equals-L", P.format(x=16.0, y=4), "particles[0].center", "outside [0, L)"),
    ("wall-bottom", P.format(x=4, y=0.4), "particles[0].center", "crosses the wall y = 0"),
    ("wall-bottom-touching", P.format(x=4, y=0.5), "particles[0].center", "crosses the wall"),
    ("wall-top", P.format(x=4, y=7.6), "particles[0].center", "crosses the wall y = H"),
    ("wall-top-smaller-H", "[channel]\nH = 4\n" + P.format(x=4, y=3.9),
     "particles[0].center", "crosses the wall y = H"),
    ("overlap", P.format(x=4, y=4) + P.format(x=4.5, y=4.3), "particles[1].center",
     "overlaps particles[0]"),
    ("overlap-third", P.format(x=2, y=4) + P.format(x=8, y=4) + P.format(x=8.2, y=3.4),
     "particles[2].center", "overlaps particles[1]"),
    ("overlap-periodic", P.format(x=0.1, y=4) + P.format(x=15.4, y=4.2),
     "particles[1].center", "overlaps particles[0] across the periodic boundary"),
    ("diameter-vs-L", "[channel]\nL = 2\nH = 8\n" + P.format(x=1, y=4) + "diameter = 2.5\n",
     "particles[0].diameter", "periodic image"),
    ("H-zero", "[channel]\nH = 0\n", "channel.H", "must be > 0"),
    ("L-negative", "[channel]\nL = -16\n", "channel.L", "must be > 0"),
    ("surface-nodes-small", "[mesh]\nsurface_nodes = 15\n", "mesh.surface_nodes",
     "must be >= 16, got 15"),
    ("far-size-zero", "[mesh]\nfar_size = 0\n", "mesh.far_size", "must be > 0"),
    ("grading-negative", "[mesh]\ngrading = -0.1\n", "mesh.grading", "must be > 0"),
    ("wall-size-zero", "[mesh]\nwall_size = 0\n", "mesh.wall_size", "must be > 0"),
    ("t-end-zero", "[time]\nt_end = 0\n", "time.t_end", "must be > 0"),
    ("t-end-negative", "[time]\nt_end = -1.0\n", "time.t_end", "must be > 0"),
    ("dt-zero", "[time]\ndt = 0\n", "time.dt", "must be > 0"),
    ("dt-above-t-end", "[time]\nt_end = 1\ndt = 2\n", "time.dt", "must be <= time.t_end"),
    ("interval-zero", "[output]\ninterval = 0\n", "output.interval", "must be > 0"),
    ("checkpoint-interval", "[output]\ncheckpoint_interval = -1\n", "output.checkpoint_interval",
     "must be >= 0"),
    ("directory-empty", '[output]\ndirectory = ""\n', "output.directory", "must not be empty"),
    ("newton-tol-zero", "[solver]\nnewton_tol = 0\n", "solver.newton_tol", "must be > 0"),
    ("newton-iter-zero", "[solver]\nnewton_max_iter = 0\n", "solver.newton_max_iter",
     "must be >= 1"),
    ("unknown-law", '[flow]\nlaw = "almansy"\n', "flow.law",
     "unknown constitutive law 'almansy' (valid: almansi, neo_hookean); "
     "did you mean 'almansi'?"),
    ("unknown-scheme", '[time]\nscheme = "bdf22"\n', "time.scheme",
     "unknown time scheme 'bdf22' (valid: bdf2, bdf1); did you mean 'bdf2'?"),
    ("unknown-linear", '[machine]\nlinear_solver = "superl"\n', "machine.linear_solver",
     "unknown linear solver 'superl' (valid: superlu, pardiso); did you mean 'superlu'?"),
    ("unknown-geometry", '[solver]\ngeometry = "implicitt"\n', "solver.geometry",
     "did you mean 'implicit'?"),
    ("probe-outside", "[output]\nprobes = [[1.0, 9.0]]\n", "output.probes", "outside the channel"),
    ("probe-shape", "[output]\nprobes = [[1.0]]\n", "output.probes", "expected an array of 2"),
    ("adaptive-not-bool", "[time]\nadaptive = 1\n", "time.adaptive", "expected true or false"),
    ("dt-min-above-max", "[time]\ndt_min = 0.5\ndt_max = 0.1\n", "time.dt_min",
     "must be <= time.dt_max"),
    ("stop-time-zero", "[channel]\nstop_time = 0\n", "channel.stop_time", "must be > 0"),
]


@pytest.mark.parametrize("text, key, fragment", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input(tmp_path, text, key, fragment):
    message, path = case_error(tmp_path, text)
    assert "\n" not in message
    assert message.startswith(f"{path}: {key}"), message
    assert fragment in message, message


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(CaseError, match="no such case file") as info:
        load_case(path)
    assert str(info.value).startswith(str(path))


def test_directory_without_case_file(tmp_path):
    (tmp_path / "other.toml").write_text("")
    with pytest.raises(CaseError, match="no case.toml in this directory") as info:
        load_case(tmp_path)
    assert str(info.value).startswith(str(tmp_path))


def test_not_utf8(tmp_path):
    path = tmp_path / "case.toml"
    path.write_bytes(b"[flow]\nlaw = \"\xff\"\n")
    with pytest.raises(CaseError, match="UTF-8"):
        load_case(path)


def test_case_from_dict_source_in_message():
    with pytest.raises(CaseError, match=r"^here\.toml: flow\.Re: "):
        case_from_dict({"flow": {"Re": -2}}, source="here.toml")


def test_case_is_plain_data():
    assert isinstance(case_from_dict(FREE), Case)
    a = case_from_dict(FREE, source="a", base_dir="/x")
    b = case_from_dict(FREE, source="b", base_dir="/y")
    assert a == b  # where a case came from is not part of its content


@pytest.mark.parametrize("centers, match", [
    ([[7.499, 4.0], [8.501, 4.0]], "gap to particles\\[0\\] is 0.002 diameters"),
    ([[4.0, 0.505]], "gap to the wall y = 0 is 0.005 diameters"),
    ([[0.001, 4.0], [14.996, 4.0]], "across the periodic boundary"),
])
def test_a_gap_below_min_gap_is_refused_at_load(centers, match):
    """Particles placed closer (to each other or to a wall) than mesh.min_gap cannot be
    meshed at the resolution the run promises: refused with the figures."""
    d = {"flow": {"Re": 0.1, "Ca": 0.2}, "channel": {"H": 8.0, "L": 16.0},
         "particles": [{"center": c} for c in centers]}
    with pytest.raises(CaseError, match=match):
        case_from_dict(d)
    d["mesh"] = {"min_gap": 0.001}
    case_from_dict(d)          # allowed once min_gap is below the gap


def test_surface_turn_limit_follows_the_surface_resolution():
    """Curvature refinement acts above mesh.surface_max_turn (default 10 degrees), but
    never below 1.5x the turn of the initial circle, so a coarse surface is not refined
    from the start; 0 turns it off."""
    def limit(**mesh):
        return case_from_dict({"particles": [{"center": [8.0, 4.0]}], "mesh": mesh}
                              ).surface_turn_limit()
    assert limit(surface_nodes=64) == 10.0
    assert limit(surface_nodes=150) == 10.0
    assert limit(surface_nodes=24) == pytest.approx(22.5)
    assert limit(surface_nodes=64, surface_max_turn=0.0) == 0.0


# ----------------------------------------------------------------------------- moved keys

@pytest.mark.parametrize("old, new", sorted(MOVED_KEYS.items()))
def test_a_moved_key_is_refused_naming_its_new_place(tmp_path, old, new):
    section, _, key = old.partition(".")
    value = {"linear": '"superlu"', "factor_precision": '"single"', "surface_normals": '"upwind"',
             "supg": "0.0", "surface_term": "false"}[key]
    message, path = case_error(tmp_path, f"{FREE_TEXT}[{section}]\n{key} = {value}\n")
    assert "\n" not in message
    assert message.startswith(f"{path}: {old}: has moved to {new}"), message
    new_section, _, new_key = new.partition(".")
    assert f"{new_key} in the [{new_section}] section" in message


def test_moved_keys_land_where_they_say():
    """Every new home of a moved key is a field of the schema, with the old default."""
    old_defaults = {"solver.linear": "superlu", "solver.factor_precision": "single",
                    "mesh.surface_normals": "upwind", "solver.supg": 0.0,
                    "solver.surface_term": False}
    case = case_from_dict(FREE)
    for old, new in MOVED_KEYS.items():
        section, _, key = new.partition(".")
        assert getattr(getattr(case, section), key) == old_defaults[old], new


def test_machine_settings_are_read():
    case = case_from_dict(FREE | {"machine": {"linear_solver": "pardiso",
                                              "factor_precision": "double"}})
    assert (case.machine.linear_solver, case.machine.factor_precision) == ("pardiso", "double")


# ----------------------------------------------------------------------------- experimental

@pytest.mark.parametrize("key, value", [("surface_normals", "centered"), ("supg", 0.5),
                                        ("surface_term", True)])
def test_an_experimental_option_off_its_default_warns(key, value):
    with pytest.warns(UserWarning, match=rf"experimental option experimental\.{key} = ") as rec:
        case = case_from_dict(FREE | {"experimental": {key: value}})
    assert getattr(case.experimental, key) == value
    assert len(rec) == 1 and "default" in str(rec[0].message)
    (note,) = [n for n in case_notes(case) if key in n]
    assert case_to_toml(case).startswith(f"# {note}\n")       # and the written case says so


def test_default_experimental_options_do_not_warn():
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        case = case_from_dict(FREE | {"experimental": {"surface_normals": "upwind", "supg": 0.0,
                                                       "surface_term": False}})
    assert case.experimental_changes() == [] and case_notes(case) == []
    assert case_to_toml(case).startswith("[flow]\n")


def test_experimental_values_are_still_checked():
    with pytest.raises(CaseError, match=r"experimental\.surface_normals: unknown surface normal "
                                        r"'centred' \(valid: upwind, centered\); did you mean"):
        case_from_dict(FREE | {"experimental": {"surface_normals": "centred"}})
    with pytest.raises(CaseError, match=r"experimental\.supg: must be >= 0"):
        case_from_dict(FREE | {"experimental": {"supg": -1.0}})


# ----------------------------------------------------------------------------- registry

def test_every_named_choice_is_checked_against_the_registry():
    """Every string key with a fixed set of values names a kind of the one table; a wrong
    value's message lists the valid names from that table."""
    kinds = {}
    for name, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            if f.metadata.get("choice"):
                kinds[f"{name}.{f.name}"] = f.metadata["choice"]
    assert set(kinds.values()) <= set(CHOICES)
    assert {"flow.law", "time.scheme", "machine.linear_solver", "solver.geometry",
            "experimental.surface_normals", "solver.stress_trace", "machine.factor_precision",
            "channel.initial_flow"} <= set(kinds)
    for key, kind in kinds.items():
        section, _, field_name = key.partition(".")
        with pytest.raises(CaseError) as info:
            case_from_dict(FREE | {section: {field_name: "nonsense"}})
        assert f"{key}: unknown {kind} 'nonsense' (valid: {', '.join(CHOICES[kind])})" \
            in str(info.value)


def test_registry_refuses_a_name_outside_its_table():
    reg = Registry("time scheme")
    reg.register("bdf1", object())
    with pytest.raises(UnknownName, match=r"unknown time scheme 'bdf3' \(valid: bdf2, bdf1\); "
                                          r"did you mean"):
        reg.register("bdf3", object())
    assert check_name("linear solver", "pardiso") == "pardiso"
    with pytest.raises(UnknownName, match="did you mean 'pardiso'"):
        check_name("linear solver", "pardis")


# ----------------------------------------------------------------------------- a new user

def test_an_empty_case_file_is_an_error(tmp_path):
    message, path = case_error(tmp_path, "")
    assert message == (f"{path}: particles: the case has no [[particles]]; add one, or set "
                       "channel.particle_free = true for a channel flow without particles")
    message, _ = case_error(tmp_path, "[flow]\nRe = 1.0\n[time]\nt_end = 2.0\n")
    assert "particles: the case has no [[particles]]" in message


def test_a_particle_free_channel_is_asked_for(tmp_path):
    case = load_case(write_case(tmp_path, FREE_TEXT))
    assert case.particles == () and case.channel.particle_free
    message, path = case_error(tmp_path, FREE_TEXT + P.format(x=4, y=4))
    assert message.startswith(f"{path}: channel.particle_free: true, but the case has 1 "
                              "[[particles]]"), message
    couette = load_case(pathlib.Path(__file__).resolve().parents[1] / "cases" / "couette_startup")
    assert couette.channel.particle_free and couette.particles == ()


@pytest.mark.parametrize("nodes", [4001, 1000000])
def test_surface_nodes_have_an_upper_bound_that_says_why(tmp_path, nodes):
    message, path = case_error(tmp_path, P.format(x=8, y=4) + f"[mesh]\nsurface_nodes = {nodes}\n")
    assert message.startswith(f"{path}: mesh.surface_nodes: must be <= 4000 ("), message
    assert "triangles" in message and message.endswith(f"got {nodes}")


def test_the_refined_start_up_counts_against_the_surface_node_bound(tmp_path):
    base = P.format(x=8, y=4) + "[mesh]\nsurface_nodes = 2000\n"
    assert load_case(write_case(tmp_path, base + "startup_refine = 2.0\n"))
    message, path = case_error(tmp_path, base + "startup_refine = 2.5\n")
    assert message.startswith(f"{path}: mesh.startup_refine: the start-up surface would have "
                              "5000 nodes"), message


@pytest.mark.parametrize("text, key", [
    ("[flow]\nCa = 1e6\n" + P.format(x=8, y=4), "flow.Ca"),
    ("[flow]\nCa = 2.5\n" + P.format(x=8, y=4), "flow.Ca"),
    (P.format(x=8, y=4) + "Ca = 1e6\n", "particles[0].Ca"),
])
def test_ca_beyond_what_the_solver_handles_is_refused(tmp_path, text, key):
    message, path = case_error(tmp_path, text)
    assert message.startswith(f"{path}: {key}: must be <= 2 (the stress tests reach steady "
                              "states up to Ca = 1"), message
    assert "docs/stability.md" in message


def test_ca_at_the_bound_is_accepted():
    case = case_from_dict({"flow": {"Ca": 2.0}, "particles": [{"center": [8, 4], "Ca": 1.5}]})
    assert case.flow.Ca == 2.0 and case.particle_ca(0) == 1.5


# ----------------------------------------------------------------------------- overrides recorded

def test_overrides_are_recorded_and_written(tmp_path):
    path = write_case(tmp_path, P.format(x=8, y=4))
    case = load_case(path, overrides=["flow.Re=0.5", "time.t_end=3"])
    assert case.overrides == ("flow.Re=0.5", "time.t_end=3")
    text = case_to_toml(case)
    assert text.splitlines()[0] == "# --set overrides: flow.Re=0.5 time.t_end=3"
    back = case_from_dict(tomllib.loads(text))
    assert back == case and back.flow.Re == 0.5      # the comment is only a record
    again = override_case(case, ["mesh.surface_nodes=64"])
    assert again.overrides == ("flow.Re=0.5", "time.t_end=3", "mesh.surface_nodes=64")
    assert load_case(path).overrides == () and case_notes(load_case(path)) == []


def test_the_resolved_case_of_a_run_lists_the_overrides(tmp_path):
    from almansi.io.rundir import RESOLVED_CASE, RunDirectory
    case = load_case(write_case(tmp_path, P.format(x=8, y=4)), overrides=["flow.Ca=0.3"])
    rd = RunDirectory.create(tmp_path / "run")
    rd.write_resolved(case)
    lines = (tmp_path / "run" / RESOLVED_CASE).read_text().splitlines()
    assert lines[0].startswith("# almansi ")
    assert lines[1] == "# --set overrides: flow.Ca=0.3"
    assert load_case(tmp_path / "run" / RESOLVED_CASE) == case


def test_the_run_log_lists_the_overrides(tmp_path):
    import almansi
    from tiny import tiny_case
    (tmp_path / "case.toml").write_text(tiny_case(0.02, output="fields_interval = 0.0\n"
                                                               "plots = false"))
    almansi.run(tmp_path, out=tmp_path / "run", overrides=["time.dt=0.02", "flow.Re=0.25"])
    log = (tmp_path / "run" / "run.log").read_text()
    assert "case: --set overrides: time.dt=0.02 flow.Re=0.25\n" in log
