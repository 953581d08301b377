"""Every shipped case loads, validates and runs a few steps."""
import pathlib

import numpy as np
import pytest

from almansi.case import load_case
from almansi.simulation import Simulation

CASES = sorted(p.parent for p in (pathlib.Path(__file__).parents[1] / "cases").glob("*/case.toml"))


@pytest.mark.parametrize("path", CASES, ids=[p.name for p in CASES])
def test_case_runs_a_few_steps(path):
    case = load_case(path)
    sim = Simulation(case)
    sim.advance_to(min(case.time.t_end, 5 * case.time.dt))
    row = sim.row(0.0)
    assert sim.state.step >= 1
    assert np.all(np.isfinite(list(row.values())))
    for k in range(len(case.particles)):
        assert abs(row[f"p{k}_area_error"]) < 1e-3


def test_cases_exist():
    assert {p.name for p in CASES} >= {"quickstart", "couette_startup"}
