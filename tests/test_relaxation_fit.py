"""The relaxation fit of almansi.validation.criteria (used by the studies
tools/studies/re_relaxation.py and tools/studies/re50_convergence.py).

D(t) = D_inf + A exp(-(t - t0) / tau) is what those studies read the slow settling of a
finite-Re particle with; here it must recover a known relaxation under a small
oscillation, and must not find one in a flat, oscillating record.
"""
import numpy as np
import pytest

from almansi.validation import criteria


def test_a_known_relaxation_is_recovered_under_an_oscillation():
    t = np.arange(0.0, 120.0, 0.5)
    D = 0.55 + 0.03 * np.exp(-(t - 30.0) / 50.0) + 5e-4 * np.sin(2 * np.pi * t / 6.7)
    fit = criteria.relaxation_fit(t, D, 30.0)
    assert fit["limit"] == pytest.approx(0.55, abs=5e-4)
    assert fit["tau"] == pytest.approx(50.0, rel=0.05)
    assert fit["amplitude"] == pytest.approx(0.03, rel=0.05)
    # the residual is the oscillation: its standard deviation 5e-4 / sqrt(2) of 0.55
    assert fit["residual_std"] == pytest.approx(5e-4 / np.sqrt(2) / 0.55, rel=0.1)
    assert criteria.relaxes(fit, t[-1] - 30.0)
    # over 5 time units (most of a period of 6.7) the residual spans most of 2 x 5e-4
    ranges = criteria.residual_ranges(t, D, fit, 30.0)
    assert np.all(ranges < 2 * 5e-4 / 0.55 * 1.05) and np.median(ranges) > 1.5e-3


def test_a_flat_oscillating_record_has_no_relaxation():
    t = np.arange(0.0, 100.0, 0.5)
    D = 0.2039 + 1e-4 * np.sin(2 * np.pi * t / 6.7) + 2e-5 * np.cos(2 * np.pi * t / 23.0)
    fit = criteria.relaxation_fit(t, D, 30.0)
    assert not criteria.relaxes(fit, t[-1] - 30.0)
    assert abs(criteria.drift(t, D, 30.0)) < 1e-3


def test_the_re_verdict_passes_a_relaxation_and_fails_lasting_swings():
    """The re stress test's criterion: a run that settles by the viscous relaxation, with
    a residual of a few 1e-4, passes; one whose D swings by 3% about the same relaxation
    (as a solid whose memory fails does) does not, nor does a run that stopped."""
    t = np.arange(0.0, 100.0, 0.25)
    settling = 0.55 + 0.03 * np.exp(-(t - 30.0) / 56.0) + 3e-4 * np.sin(2 * np.pi * t / 6.5)
    swinging = settling + 0.008 * np.sin(2 * np.pi * t / 13.0)
    good = criteria.re_residual(t, settling)
    bad = criteria.re_residual(t, swinging)
    assert good["limit"] == pytest.approx(0.55, abs=1e-3)
    assert good["tau"] == pytest.approx(56.0, rel=0.1)
    assert good["residual_range"] < 2 * 3e-4 / 0.55 * 1.05
    assert bad["residual_range"] > 0.02
    assert criteria.re_verdict(True, "completed", good["residual_range"])
    assert not criteria.re_verdict(True, "completed", bad["residual_range"])
    assert not criteria.re_verdict(True, "failed", good["residual_range"])
    # a record that ends before the fit has ten time units is no verdict
    assert np.isnan(criteria.re_residual(t[t < 35.0], settling[t < 35.0])["residual_range"])
