"""The oscillatory-shear validation (tools/validate/oscillatory.py): its table is what its
record gives, the record holds the physics it reports, and reduced runs of one particle
give the moduli of the record and, in the rigid limit, the steady viscosity."""
import json
import math
import subprocess
import sys

import pytest

from tools.validate import oscillatory as tool


def record() -> dict:
    return json.loads(tool.RECORD.read_text())


def test_the_oscillatory_table_is_what_the_record_gives():
    page = tool.PAGE.read_text()
    section = page.split(tool.BEGIN, 1)[1].split(tool.END, 1)[0]
    assert section == "\n" + tool.render(record())
    assert tool.FIGURE.stat().st_size > 20_000


def test_the_record_is_the_study_the_page_describes():
    rec = record()
    rows = sorted(rec["rows"], key=lambda r: r["omega"])
    assert [r["omega"] for r in rows] == list(tool.OMEGAS)
    for r in rows:
        assert r["periods_fitted"] == tool.FIT_PERIODS and r["nodes"] == rec["nodes"]
        assert r["periods_skipped"] == tool.skipped_periods(r["omega"])
        # the intrinsic moduli are the suspension's, less the fluid's, over phi
        assert r["intrinsic_storage"] == pytest.approx(r["G_storage"] / r["phi"], rel=1e-12)
        assert r["intrinsic_dynamic_viscosity"] == pytest.approx(
            (r["G_loss"] / r["omega"] - 1) / r["phi"], rel=1e-12)
        assert r["phi"] == pytest.approx(math.pi / 4 / (2 * tool.H ** 2), rel=5e-3)
    a = tool.analysis(rec)
    assert rec["steady_linear"]["Ca"] == pytest.approx(tool.CA * tool.GAMMA0 * rows[0]["omega"])
    assert a["against_linear"][0] == pytest.approx(
        rows[0]["dynamic_viscosity"] / rec["steady_linear"]["viscosity"] - 1, rel=1e-12)


def test_the_recorded_moduli_follow_the_linear_theory():
    """Measured in the record: [G'] within 7% of the dilute unbounded theory at every
    omega (6.3% at most: the walls at H/d = 8), G' ~ omega^2 at low frequency, the
    dynamic viscosity falling from the steady zero-shear value (to which it extrapolates
    within 2e-4) to near the inviscid inclusion's -2 at omega Ca = 10, and G''/omega
    closing on the steady eta_eff as omega falls."""
    rec = record()
    rows = sorted(rec["rows"], key=lambda r: r["omega"])
    for r in rows:
        g, e = tool.theory(r["omega"], r["Ca"])
        assert r["intrinsic_storage"] == pytest.approx(float(g), rel=0.07)
        assert r["intrinsic_dynamic_viscosity"] == pytest.approx(float(e), abs=0.12)
    a = tool.analysis(rec)
    # the low-frequency slope of G' is the theory's at the same two omegas (1.954
    # against 1.958 measured), not yet its limit 2
    assert a["storage_slope_2"] == pytest.approx(a["theory_slope_2"], abs=0.01)
    assert rows[0]["intrinsic_dynamic_viscosity"] < rec["steady_linear"]["intrinsic_viscosity"]
    assert a["limit"] == pytest.approx(rec["steady_linear"]["intrinsic_viscosity"], rel=1e-3)
    gaps = [abs(d) for d in a["against_linear"]]
    assert gaps == sorted(gaps) and gaps[0] < 5e-4
    # the gap to the steady zero-shear value of the same mesh closes as omega^2, the
    # leading term of its low-frequency expansion (1.990 measured; the unbounded theory
    # gives 1.958 between the same omegas, its next term larger than with the walls)
    assert a["gap_slope"] == pytest.approx(2.0, abs=0.02)
    assert rows[-1]["intrinsic_dynamic_viscosity"] < -1.8
    lo, hi = rec["linearity"]
    assert hi["intrinsic_storage"] == pytest.approx(lo["intrinsic_storage"], rel=2e-3)


def point(omega, Ca, nodes=32, fit=2):
    return tool.oscillatory_point(omega, tool.GAMMA0, nodes, Ca=Ca, steps=40, fit_periods=fit)


def test_one_particle_at_omega_one_over_ca():
    """omega Ca = 1 at 32 surface nodes, 40 steps a period: the intrinsic moduli of the
    48-node record within the measured resolution error, and the theory's [G'] = 2 / Ca
    and [G''] = 0 to the walls' few per cent.  Swapping G' and G'', dropping phi or the
    fluid's omega would miss by orders of magnitude."""
    r = point(5.0, tool.CA)
    ref = [x for x in record()["rows"] if x["omega"] == 5.0][0]
    assert r["periods_fitted"] == 2
    assert r["intrinsic_storage"] == pytest.approx(ref["intrinsic_storage"], rel=5e-3)
    assert r["intrinsic_dynamic_viscosity"] == pytest.approx(
        ref["intrinsic_dynamic_viscosity"], abs=0.02)
    assert r["intrinsic_storage"] == pytest.approx(2 / tool.CA, rel=0.03)
    assert abs(r["intrinsic_dynamic_viscosity"]) < 0.1
    # at Re = 0 the wall's shear stress carries the same moduli
    assert r["wall_G_storage"] == pytest.approx(r["G_storage"], rel=1e-3)
    assert r["wall_G_loss"] == pytest.approx(r["G_loss"], rel=1e-6)


def test_rigid_limit_dynamic_viscosity_is_the_steady_viscosity():
    """Ca = 1e-3, omega = 2: the particle is nearly rigid, so [G'] is the theory's tiny
    4 omega^2 Ca (measured 7.6% above it: the walls) and G''/omega the steady eta_eff of
    the same mesh (measured: 2e-6 apart)."""
    r = point(2.0, 1e-3, fit=2)
    s = tool.steady_point(1e-3, 32, t_end=2.0)
    assert r["intrinsic_storage"] == pytest.approx(4 * 2.0 ** 2 * 1e-3, rel=0.15)
    assert r["dynamic_viscosity"] == pytest.approx(s["viscosity"], rel=2e-5)
    assert r["intrinsic_dynamic_viscosity"] == pytest.approx(s["intrinsic_viscosity"],
                                                             rel=1e-3)


@pytest.mark.slow
def test_the_quick_form_runs_and_writes_nothing():
    before = {p: p.stat().st_mtime_ns for p in (tool.RECORD, tool.PAGE, tool.FIGURE)}
    proc = subprocess.run([sys.executable, "-m", "tools.validate.oscillatory", "--quick"],
                          capture_output=True, text=True, cwd=tool.ROOT, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "| omega | omega Ca |" in proc.stdout and "| 10 | 2 |" in proc.stdout
    assert {p: p.stat().st_mtime_ns for p in before} == before
