"""Adaptive step control for each registered time scheme (Milne's device: the step
against the extrapolation of the previous levels)."""
import tomllib

import numpy as np
import pytest

from almansi.case import case_from_dict
from almansi.simulation import Simulation
from tiny import tiny_case


def steady_D(scheme: str, tol: float, adaptive: bool = True, t_end: float = 2.0):
    d = tomllib.loads(tiny_case(t_end))
    d["time"].update(scheme=scheme, tol=tol, adaptive=adaptive)
    sim = Simulation(case_from_dict(d))
    sim.advance_to(t_end)
    return sim.row(0.0)["p0_D"], sim.state.step


@pytest.fixture(scope="module")
def reference():
    return steady_D("bdf2", 1e-4)[0]


def test_bdf1_step_follows_its_tolerance(reference):
    """The BDF1 step grows where the solution is smooth (fewer steps than the fixed
    first step would take), a tighter tol takes more steps, and both end near the BDF2
    reference."""
    D_loose, n_loose = steady_D("bdf1", 1e-2)
    D_tight, n_tight = steady_D("bdf1", 1e-3)
    n_fixed = round(2.0 / 0.01)
    assert n_loose < n_tight < n_fixed
    assert abs(D_tight / reference - 1) < 0.01
    assert abs(D_tight / reference - 1) <= abs(D_loose / reference - 1) + 1e-4


def test_bdf2_adaptive_matches_its_tight_reference(reference):
    D, n = steady_D("bdf2", 1e-3)
    assert n < round(2.0 / 0.01)
    assert abs(D / reference - 1) < 2e-3
