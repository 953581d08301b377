"""Defaults live in one place, the case dataclasses of almansi.config.schema.

The solver built from a case file that names only a particle (the command line's path:
``almansi.load_case`` then ``Simulation``) and the one built from ``Case(...)`` in Python
must agree in every setting -- the solid's coefficients, the stepper's and mesh motion's
settings, the Newton controls, the linear solver's options -- and those must be the
field defaults of the schema.  The lower layers take every one of these as a required
argument, so a value can only come from the case.
"""
import dataclasses
import math

import pytest

import almansi
import builders
from almansi.config import schema
from almansi.config.schema import Case, ParticleConfig
from almansi.physics.constitutive import law
from almansi.simulation import Simulation

CENTER = (8.0, 4.0)


def _default(cls, name):
    """The schema's default of field ``name`` of the section dataclass ``cls``."""
    f = {f.name: f for f in dataclasses.fields(cls)}[name]
    assert f.default is not dataclasses.MISSING, f"{cls.__name__}.{name} has no default"
    return f.default


def settings(sim: Simulation) -> dict:
    """Every setting the solver of ``sim`` was built with, by object."""
    st, motion, newton = sim.stepper, sim.stepper.motion, sim.newton
    return {
        "solid": dataclasses.asdict(sim.problem.solid),
        "stepper": dict(scheme=st.scheme_name, geometry=st.geometry,
                        refactor_every=st.refactor_every),
        "motion": dict(relax_time=motion.relax_time, normals=motion.normals,
                       base_spacing=motion.base_spacing, gap_elements=motion.gap_elements,
                       max_turn=motion.max_turn),
        "newton": dict(tol=newton.tol, max_iter=newton.max_iter, rho_max=newton.rho_max,
                       reuse=newton.reuse, anderson=newton.anderson,
                       max_refactor=newton.max_refactor),
        "linear": dict(name=newton.linear.name, **newton.linear.options()),
    }


@pytest.fixture(scope="module")
def from_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("case") / "case.toml"
    path.write_text(f"[[particles]]\ncenter = [{CENTER[0]}, {CENTER[1]}]\n")
    return settings(Simulation(almansi.load_case(path)))


@pytest.fixture(scope="module")
def from_api():
    return settings(Simulation(Case(particles=(ParticleConfig(center=CENTER),))))


def test_case_file_and_api_build_the_same_solver(from_file, from_api):
    assert from_file.keys() == from_api.keys()
    for part in from_file:
        assert from_file[part] == from_api[part], part


def test_the_solver_settings_are_the_schema_defaults(from_api):
    s = from_api
    lw = law(_default(schema.FlowConfig, "law"))
    assert s["solid"] == dict(
        ca=(_default(schema.FlowConfig, "Ca"),), lower=lw.lower, upper=lw.upper,
        supg=_default(schema.ExperimentalConfig, "supg"),
        cip=_default(schema.SolverConfig, "stress_jump_penalty"),
        surface_term=_default(schema.ExperimentalConfig, "surface_term"),
        trace=_default(schema.SolverConfig, "stress_trace"),
        viscosity=_default(schema.FlowConfig, "viscosity_ratio"))
    assert s["solid"]["viscosity"] == 0.0  # the paper's purely elastic particle
    assert s["solid"]["cip"] > 0          # the penalty is on unless a case turns it off
    assert s["stepper"]["scheme"] == _default(schema.TimeConfig, "scheme")
    assert s["stepper"]["geometry"] == _default(schema.SolverConfig, "geometry")
    m = s["motion"]
    assert m["relax_time"] == _default(schema.MeshConfig, "surface_relax")
    assert m["normals"] == _default(schema.ExperimentalConfig, "surface_normals")
    assert m["gap_elements"] == _default(schema.MeshConfig, "gap_elements")
    assert m["max_turn"] == Case().surface_turn_limit() > 0
    diameter = _default(schema.ParticleConfig, "diameter")
    nodes = _default(schema.MeshConfig, "surface_nodes")
    assert m["base_spacing"] == pytest.approx((math.pi * diameter / nodes,), rel=1e-15)
    assert s["newton"]["tol"] == min(schema.NEWTON_TOL_MAX,
                                     schema.NEWTON_TOL_FRACTION * _default(schema.TimeConfig,
                                                                           "tol"))
    assert s["newton"]["max_iter"] == _default(schema.SolverConfig, "newton_max_iter")
    assert s["linear"]["name"] == _default(schema.MachineConfig, "linear_solver")
    assert s["linear"]["precision"] == _default(schema.MachineConfig, "factor_precision")


def test_the_test_builders_build_what_the_case_builds(from_api):
    """tests/builders.py, which the lower layers' tests use, gives the same settings."""
    s = from_api
    assert dataclasses.asdict(builders.solid(s["solid"]["ca"])) == s["solid"]
    newton = builders.newton()
    assert dict(name=newton.linear.name, **newton.linear.options()) == s["linear"]
    assert (newton.tol, newton.max_iter) == (s["newton"]["tol"], s["newton"]["max_iter"])
    sizes = builders.mesh_sizes()
    c = Case().mesh
    assert sizes == dict(far_size=c.far_size, grading=c.grading, wall_size=c.wall_size,
                         gap_elements=c.gap_elements)


@pytest.mark.parametrize("build, missing", [
    (lambda: builders.Solid(ca=(0.2,), lower=1.0, upper=0.0, supg=0.0, surface_term=False,
                            trace="transported", viscosity=0.0), "cip"),
    (lambda: builders.NewtonSolver(builders.linear_solver(), max_iter=12), "tol"),
    (lambda: builders.make_solver("superlu"), "precision"),
])
def test_a_setting_left_out_is_an_error(build, missing):
    """No lower-layer default can stand in for the case's value."""
    with pytest.raises(TypeError, match=missing):
        build()
