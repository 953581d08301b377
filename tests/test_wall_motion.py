"""Wall motion as a schedule (steady, stop, oscillatory), the exact oscillatory channel
flow, the first-harmonic moduli and the oscillatory runs that use them."""
import dataclasses
import json
import math

import numpy as np
import pytest

import almansi
from almansi.config import Case, CaseError, case_from_dict, case_to_toml, tomllib
from almansi.config import motion
from almansi.io.rundir import read_timeseries
from almansi.physics.exact import startup
from almansi.physics.oscillatory import (channel_velocity, first_harmonic, fit_moduli,
                                         wall_stress_periodic)
from almansi.simulation.setup import couette_profile, max_step, wall_speed_at, wall_strain_at

FREE = {"channel": {"particle_free": True}}


def oscillatory(omega=10.0, gamma0=0.5, **channel):
    """A particle-free oscillatory case table (fine enough outputs for omega)."""
    T = 2 * math.pi / omega
    return {"channel": {"particle_free": True, "wall_motion": "oscillatory",
                        "strain_amplitude": gamma0, "frequency": omega} | channel,
            "time": {"dt": T / 80}, "output": {"interval": T / 20}}


def error(d) -> str:
    with pytest.raises(CaseError) as info:
        case_from_dict(d, source="c.toml")
    return str(info.value)


# ----------------------------------------------------------------------------- the keys

def test_the_default_is_steady_and_a_stop_time_alone_means_stop():
    assert Case().channel.wall_motion == "steady"
    case = case_from_dict({"channel": {"particle_free": True, "stop_time": 2.0}})
    assert case.channel.wall_motion == "stop"
    again = case_from_dict(tomllib.loads(case_to_toml(case)))
    assert again == case and 'wall_motion = "stop"' in case_to_toml(case)
    # an explicit "steady" with a stop time is the same case: the stop time decides
    assert case_from_dict({"channel": FREE["channel"] | {"stop_time": 2.0,
                                                         "wall_motion": "steady"}}) == case


def test_keys_that_do_not_belong_to_the_motion_are_refused():
    free = FREE["channel"]
    assert error({"channel": free | {"wall_motion": "stop"}}) == \
        "c.toml: channel.stop_time: required with channel.wall_motion = 'stop'"
    assert error({"channel": free | {"frequency": 2.0}}) == (
        "c.toml: channel.frequency: only with channel.wall_motion = 'oscillatory' (the "
        "case's is 'steady')")
    assert error({"channel": free | {"strain_amplitude": 0.1, "stop_time": 1.0}}) == (
        "c.toml: channel.strain_amplitude: only with channel.wall_motion = 'oscillatory' "
        "(the case's is 'stop')")
    base = oscillatory()
    for key in ("strain_amplitude", "frequency"):
        d = oscillatory()
        del d["channel"][key]
        assert error(d) == (f"c.toml: channel.{key}: required with channel.wall_motion = "
                            "'oscillatory'")
    assert "channel.stop_time: not with channel.wall_motion = 'oscillatory'" in \
        error(oscillatory(stop_time=1.0))
    assert "channel.wall_speed: not used with channel.wall_motion = 'oscillatory'" in \
        error(oscillatory(wall_speed=2.0))
    assert "channel.initial_flow: 'shear' is the developed steady shear" in \
        error(oscillatory(initial_flow="shear"))
    assert "channel.frequency: must be > 0, got -1.0" in error(oscillatory(frequency=-1.0))
    assert "channel.strain_amplitude: must be > 0, got 0.0" in \
        error(oscillatory(strain_amplitude=0.0))
    assert "unknown wall motion 'oscillating'" in \
        error({"channel": free | {"wall_motion": "oscillating"}})
    case = case_from_dict(base)
    assert case_from_dict(tomllib.loads(case_to_toml(case))) == case
    for msg in (error(base | {"time": {"dt": 0.02}}), error(base | {"output": {"interval": 0.1}})):
        assert "of the period 2 pi / frequency = 0.628319 of the oscillatory walls" in msg
    assert error(base | {"time": {"dt": 0.02}}).startswith("c.toml: time.dt: must be <= 0.015708")
    assert error(base | {"output": {"interval": 0.1}}).startswith(
        "c.toml: output.interval: must be <= 0.0785398")


def test_rate_and_strain_of_each_motion():
    steady = Case(channel=dataclasses.replace(Case().channel, wall_speed=0.7))
    stop = Case(channel=dataclasses.replace(Case().channel, wall_speed=0.7, stop_time=2.0))
    osc = case_from_dict(oscillatory(omega=3.0, gamma0=0.2))
    # the steady rate is the key itself, bit for bit; the stop after stop_time only
    assert [wall_speed_at(steady, t) for t in (0.0, 5.0)] == [0.7, 0.7]
    assert [wall_speed_at(stop, t) for t in (2.0, 2.0 + 1e-12)] == [0.7, 0.0]
    assert wall_speed_at(osc, 0.4) == pytest.approx(0.2 * 3.0 * math.cos(1.2), rel=1e-15)
    assert wall_strain_at(osc, 0.4) == pytest.approx(0.2 * math.sin(1.2), rel=1e-15)
    assert wall_strain_at(stop, 5.0) == pytest.approx(1.4)
    for case in (steady, stop, osc):          # the strain is the integral of the rate
        t = np.linspace(0.0, 4.0, 40001)
        rate = np.array([wall_speed_at(case, s) for s in t])
        integral = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
        strain = np.array([wall_strain_at(case, s) for s in t])
        assert np.abs(integral - strain).max() < 1e-4


def test_the_step_limit_sees_the_period():
    assert max_step(Case()) == Case().time.dt_max
    osc = case_from_dict(oscillatory(omega=10.0))
    assert max_step(osc) == pytest.approx(2 * math.pi / 10.0 / motion.STEPS_PER_PERIOD)
    slow = case_from_dict(oscillatory(omega=0.1))
    assert max_step(slow) == slow.time.dt_max


# ----------------------------------------------------------------------------- exact flow

@pytest.mark.parametrize("Re", [0.5, 20.0])
def test_oscillatory_channel_solves_its_problem(Re):
    """Re u_t = u_yy, the walls at +-(H/2) gamma0 omega cos(omega t), rest at t = 0."""
    H, g0, w = 4.0, 0.3, 2.5
    u = lambda y, t: channel_velocity(y, t, H, Re, g0, w)
    y, t, h, dy = np.linspace(0, H, 41)[1:-1], 0.9, 1e-5, 1e-3
    ut = (u(y, t + h) - u(y, t - h)) / (2 * h)
    uyy = (u(y + dy, t) - 2 * u(y, t) + u(y - dy, t)) / dy ** 2
    assert np.abs(Re * ut - uyy).max() < 1e-5 * (1 + Re)
    walls = u(np.array([0.0, H]), t)
    assert walls == pytest.approx([-H / 2 * g0 * w * math.cos(w * t),
                                   H / 2 * g0 * w * math.cos(w * t)], rel=1e-12)
    assert np.abs(u(y, 1e-9)).max() < 0.01 * H * g0 * w
    # the periodic wall stress: du/dy at the top wall, long after the start-up
    t_late = t + 60 * Re
    h = 1e-4
    slope = (np.array([3, -4, 1]) @ u(H - h * np.arange(3), t_late)) / (2 * h)
    S = wall_stress_periodic(H, Re, g0, w)
    assert slope == pytest.approx((S * np.exp(1j * w * t_late)).real, abs=1e-5)


def test_oscillatory_channel_limits():
    H, Re = 4.0, 0.5
    y = np.linspace(0, H, 21)
    # omega -> 0 at a fixed rate: the Couette start-up
    w = 1e-7
    assert np.abs(channel_velocity(y, 0.2, H, Re, 1.0 / w, w) - startup(y, 0.2, H, Re)).max() \
        < 1e-6
    # Re = 0: the linear profile at the instantaneous rate
    assert channel_velocity(y, 0.3, H, 0.0, 0.2, 5.0) == \
        pytest.approx((y - H / 2) * 0.2 * 5.0 * math.cos(1.5), abs=1e-15)
    assert wall_stress_periodic(H, 0.0, 0.2, 5.0) == 1.0


def test_the_couette_profile_of_every_motion():
    H = 2.0
    stop = case_from_dict({"flow": {"Re": 0.5},
                           "channel": {"particle_free": True, "H": H, "stop_time": 1.0}})
    y = np.linspace(0, H, 11)
    assert np.array_equal(couette_profile(stop, 0.5)(y), startup(y, 0.5, H, 0.5))
    after = couette_profile(stop, 1.2)(y)
    assert after == pytest.approx(startup(y, 1.2, H, 0.5) - startup(y, 0.2, H, 0.5))
    assert after[[0, -1]] == pytest.approx([0.0, 0.0], abs=1e-12)   # the walls at rest
    osc = case_from_dict(oscillatory(omega=2.0, gamma0=0.5) | {"flow": {"Re": 0.5}})
    assert np.array_equal(couette_profile(osc, 0.7)(y),
                          channel_velocity(y, 0.7, osc.channel.H, 0.5, 0.5, 2.0))


# ----------------------------------------------------------------------------- the moduli

def test_first_harmonic_of_a_sampled_sinusoid_is_exact():
    t = np.sort(np.random.default_rng(3).uniform(0.0, 5.0, 37))
    f = 0.7 * np.sin(2.0 * t) - 0.2 * np.cos(2.0 * t) + 0.05
    assert first_harmonic(t, f, 2.0) == pytest.approx(complex(0.7, -0.2), abs=1e-12)


@pytest.mark.parametrize("spacing", [1 / 20, 0.0731])
def test_fit_recovers_known_moduli(spacing):
    """A stress gamma0 (G' sin + G'' cos) with a third harmonic and an offset, with and
    without a decaying start-up, on samples that divide the period or do not."""
    omega, g0, Gs, Gl = 2.5, 0.1, 1.7, 0.6
    T = 2 * math.pi / omega
    t = np.arange(1, int(7.3 / spacing) + 1) * spacing * T
    strain = g0 * np.sin(omega * t)
    sigma = (g0 * (Gs * np.sin(omega * t) + Gl * np.cos(omega * t))
             + 0.02 * np.sin(3 * omega * t + 0.4) + 0.01)
    m = fit_moduli(t, strain, sigma, omega)
    assert m.periods == 6
    assert m.t_end == t[-1] and m.t_start == pytest.approx(t[-1] - 6 * T)
    assert (m.G_storage, m.G_loss) == pytest.approx((Gs, Gl), abs=1e-12)
    # a start-up transient left in the window (3e-4 of the first harmonic where the
    # window starts) moves the moduli by about as much, relative
    m = fit_moduli(t, strain, sigma + 0.3 * np.exp(-5.0 * t / T), omega)
    assert (m.G_storage, m.G_loss) == pytest.approx((Gs, Gl), rel=1e-3)
    assert (m.G_storage, m.G_loss) != pytest.approx((Gs, Gl), rel=1e-6)
    # a pure first harmonic is fit exactly at any sampling, and a strain of another
    # phase gives the same moduli
    shift = 0.3
    pure = g0 * (Gs * np.sin(omega * t + shift) + Gl * np.cos(omega * t + shift))
    m = fit_moduli(t, g0 * np.sin(omega * t + shift), pure, omega)
    assert (m.G_storage, m.G_loss) == pytest.approx((Gs, Gl), abs=1e-12)


def test_fit_needs_a_whole_period_after_the_start_up():
    omega = 1.0
    t = np.linspace(0.1, 1.9 * 2 * math.pi, 50)
    m = fit_moduli(t, np.sin(t), np.cos(t), omega)
    assert m.periods == 0 and math.isnan(m.G_storage) and math.isnan(m.G_loss)
    m = fit_moduli(t, np.sin(t), np.cos(t), omega, skip_periods=0.5)
    assert m.periods == 1 and m.G_loss == pytest.approx(1.0, abs=1e-12)


# ----------------------------------------------------------------------------- runs

def run_oscillatory(tmp_path, Re, omega=10.0, gamma0=0.5, periods=3):
    T = 2 * math.pi / omega
    d = oscillatory(omega, gamma0, H=2.0, L=2.0)
    d["flow"] = {"Re": Re}
    d["mesh"] = {"far_size": 0.4}
    d["time"] |= {"t_end": periods * T}
    d["output"] |= {"fields_interval": 0.0}
    case = case_from_dict(d, base_dir=tmp_path)
    summary = almansi.run(case, out=tmp_path / "run", quiet=True)
    return case, summary, read_timeseries(tmp_path / "run")


def test_oscillatory_stokes_channel(tmp_path):
    """Re = 0, omega = 10: the steps resolve the period (at Re = 0 without particles no
    error estimate would), the flow is the exact linear profile at every output, and its
    stress gives G' = 0 and G'' = omega (viscosity 1)."""
    case, summary, ts = run_oscillatory(tmp_path, Re=0.0)
    T = 2 * math.pi / 10.0
    assert summary["status"] == "completed"
    assert list(ts)[-2:] == ["strain", "shear_rate"]
    assert ts["dt"].max() <= T / motion.STEPS_PER_PERIOD * (1 + 1e-12)
    assert ts["dt"].max() < case.time.dt_max / 10
    assert ts["strain"] == pytest.approx(0.5 * np.sin(10.0 * ts["time"]), abs=1e-15)
    assert ts["shear_rate"] == pytest.approx(5.0 * np.cos(10.0 * ts["time"]), abs=1e-14)
    assert ts["couette_error_l2"].max() < 1e-10
    assert "sigma_xy" in ts                      # the moduli are fitted from it
    osc = json.loads((tmp_path / "run" / "summary.json").read_text())["oscillatory"]
    assert osc["periods"] == 2 and osc["omega"] == 10.0 and osc["strain_amplitude"] == 0.5
    assert osc["G_storage"] == pytest.approx(0.0, abs=1e-8)
    assert osc["G_loss"] == pytest.approx(10.0, rel=1e-8)
    assert (tmp_path / "run" / "plots" / "lissajous.png").stat().st_size > 10_000
    # `almansi plot RUNDIR` redraws every figure of the run from its files, the
    # oscillatory run's Lissajous plot and rheology figure included
    from almansi.cli import main
    plots = tmp_path / "run" / "plots"
    made = sorted(p.name for p in plots.iterdir())
    for p in plots.iterdir():
        p.unlink()
    assert main(["plot", str(tmp_path / "run")]) == 0
    assert "lissajous.png" in made and "rheology.png" in made
    assert sorted(p.name for p in plots.iterdir()) == made
    assert (plots / "lissajous.png").stat().st_size > 10_000


def test_oscillatory_channel_with_inertia(tmp_path):
    """Re = 0.5, omega = 10: Stokes' second problem in the channel, the start-up from rest
    included, to the discretization error; the wall stress's moduli are those of the
    exact periodic wall stress."""
    case, summary, ts = run_oscillatory(tmp_path, Re=0.5, periods=4)
    T = 2 * math.pi / 10.0
    amplitude = 0.5 * 10.0 * case.channel.H / 2          # of the wall velocity
    assert ts["dt"].max() <= T / motion.STEPS_PER_PERIOD * (1 + 1e-12)
    # L2 error over the channel, relative to the L2 norm of the linear profile at the
    # walls' amplitude; the quasi-steady linear profile itself is 10% off at this Re
    norm = amplitude * math.sqrt(case.channel.L * case.channel.H / 3)
    rel = ts["couette_error_l2"] / norm
    assert rel.max() < 1e-2                      # the impulsive start
    assert rel[ts["time"] > T].max() < 2e-3
    linear = lambda y: (y - 1.0) * 5.0 * math.cos(10.0 * T)
    y = np.linspace(0.0, 2.0, 201)
    off = np.sqrt(np.mean((linear(y) - channel_velocity(y, T, 2.0, 0.5, 0.5, 10.0)) ** 2)
                  * case.channel.L * case.channel.H)
    assert off / norm > 0.05
    m = fit_moduli(ts["time"], ts["strain"], ts["wall_shear_stress"], 10.0)
    # Re[S e^{i omega t}] = gamma0 (G' sin + G'' cos): S = gamma0 (G'' - i G')
    S = wall_stress_periodic(case.channel.H, 0.5, 0.5, 10.0)
    assert m.periods == 3
    assert m.G_storage == pytest.approx(-S.imag / 0.5, rel=1e-2)
    assert m.G_loss == pytest.approx(S.real / 0.5, rel=1e-2)
    # the fluid's inertia: the wall stress leads the rate, an apparent G' < 0
    assert m.G_storage < -0.5 * m.G_loss
