"""Oscillatory shear of one elastic particle (Re = 0): the storage and loss moduli against
the frequency, their linearity in the strain amplitude, and the low-frequency limit
against steady shear.

    python -m tools.validate.oscillatory [--nodes 48] [--quick] [--write]
    python -m tools.validate.oscillatory --report [--write]

The geometry is that of the steady rheology validation (tools/validate/rheology.py): a
particle of diameter 1 at the centre of a channel H = 8, L = 16, far size 0.5, grading
0.3, Ca = 0.2.  The walls move with the strain gamma0 sin(omega t), gamma0 = 0.05, for
omega = 0.5 ... 50 (two decades around 1/Ca = 5).  Steps of at most 1/80 of a period
(``time.dt_max``), samples every 1/40.  The start-up left out is a whole number of
periods, at least one and at least 5 Ca (the solid's relaxation time is Ca in these
units), and G', G'' are fitted over the 3 whole periods after it
(:func:`almansi.physics.oscillatory.fit_moduli`, the ``sigma_xy`` of the suspension
stress).  The particle's part is given as intrinsic moduli, [G'] = G' / phi and
[G''] = (G'' - omega) / phi with phi the particle's area fraction on the mesh; the
fluid alone gives G' = 0 and G'' = omega.

Linearity: gamma0 = 0.1 against 0.05 at omega = 2.  Resolution: omega = 5 and 50 at 64
surface nodes, and omega = 5 with 160 steps a period.  Low-frequency limit: two steady
runs in the same geometry and mesh, averaged over t in [6, 12] as in the rheology
validation: Ca = 0.2 at shear rate 1, and the linear limit Ca gamma0 omega_min = 0.005
(at Re = 0 a steady state depends on Ca times the shear rate only, so this is the
particle at Ca = 0.2 sheared at the peak rate of the slowest oscillation).

The reference curves are the dilute, unbounded, linear theory, not a fit: the
correspondence principle turns the incompressible solid of shear modulus 1/Ca into an
inclusion of complex viscosity 1 / (i omega Ca), and the 2-D circular inclusion of
viscosity ratio lam has [eta] = 2 (lam - 1) / (lam + 1), so
[eta*] = 2 (1 - i omega Ca) / (1 + i omega Ca): [G'] = 4 omega^2 Ca / (1 + (omega Ca)^2),
[G''] / omega = 2 (1 - (omega Ca)^2) / (1 + (omega Ca)^2).  The walls at H/d = 8 add
about 3% (the rigid limit's [eta] is 2.062 there).

``--write`` stores docs/data/oscillatory_moduli.json, draws
docs/figures/oscillatory_moduli.png and regenerates the table in docs/validation.md
between ``<!-- oscillatory:start -->`` and ``<!-- oscillatory:end -->``; ``--report``
does the last two from the record only (without ``--write`` it says whether the page is
up to date).  ``--quick`` runs 24 nodes at two frequencies, one period fitted: a check
of the script, never written.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import pathlib
import subprocess
import time

import numpy as np

from almansi import __version__
from almansi.config import Case, case_from_dict
from almansi.io.rheology import rheology_averages
from almansi.physics.oscillatory import fit_moduli
from almansi.validation.runs import integrate
from tools.validate.docs import replace_between, update_page

ROOT = pathlib.Path(__file__).resolve().parents[2]
RECORD = ROOT / "docs" / "data" / "oscillatory_moduli.json"
FIGURE = ROOT / "docs" / "figures" / "oscillatory_moduli.png"
PAGE = ROOT / "docs" / "validation.md"
BEGIN, END = "<!-- oscillatory:start -->", "<!-- oscillatory:end -->"

H, CA, GAMMA0 = 8.0, 0.2, 0.05
OMEGAS = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)
LINEARITY = (2.0, 0.1)                  # omega, the larger gamma0
STEPS, SAMPLES, FIT_PERIODS = 80, 40, 3  # a period's steps (at most) and samples
SKIP_OVER_CA = 5.0                       # the start-up left out: at least 5 Ca
STEADY_T_END = 12.0


def case_table(Ca: float, nodes: int, channel: dict, t_end: float, dt: float,
               dt_max: float = 0.25, output: float = 0.1) -> dict:
    """The particle at the centre of the H x 2H channel (the rheology validation's)."""
    return {"flow": {"Re": 0.0, "Ca": Ca}, "channel": {"H": H, "L": 2 * H} | channel,
            "particles": [{"center": [H, H / 2]}],
            "mesh": {"surface_nodes": nodes, "far_size": 0.5, "grading": 0.3},
            "time": {"t_end": t_end, "dt": dt, "dt_max": dt_max},
            "output": {"interval": output}}


def skipped_periods(omega: float, Ca: float = CA) -> int:
    """Whole periods of start-up left out: at least one, and at least 5 Ca."""
    return max(1, math.ceil(SKIP_OVER_CA * Ca * omega / (2 * math.pi) - 1e-9))


def oscillatory_point(omega: float, gamma0: float, nodes: int, Ca: float = CA,
                      steps: int = STEPS, fit_periods: int = FIT_PERIODS) -> dict:
    """One oscillatory run: its moduli, the particle's intrinsic moduli, and how they
    move when only the last period is fitted (what is left of the start-up)."""
    T = 2 * math.pi / omega
    skip = skipped_periods(omega, Ca)
    t_end = (skip + fit_periods) * T
    channel = {"wall_motion": "oscillatory", "strain_amplitude": gamma0, "frequency": omega}
    case = case_from_dict(case_table(Ca, nodes, channel, t_end, dt=T / steps,
                                     dt_max=T / steps, output=T / SAMPLES),
                          source="validate.oscillatory")
    _, s, wall = integrate(case, sample=T / SAMPLES)
    m = fit_moduli(s["time"], s["strain"], s["sigma_xy"], omega, skip_periods=skip)
    last = fit_moduli(s["time"], s["strain"], s["sigma_xy"], omega,
                      skip_periods=skip + fit_periods - 1)
    wall_fit = fit_moduli(s["time"], s["strain"], s["wall_shear_stress"], omega,
                          skip_periods=skip)
    window = s["time"] > m.t_start + 1e-9 * T
    phi = float(np.mean(s["p0_area"][window])) / (H * 2 * H)
    return dict(omega=omega, gamma0=gamma0, Ca=Ca, nodes=nodes, steps_per_period=steps,
                periods_skipped=skip, periods_fitted=m.periods, phi=phi,
                G_storage=m.G_storage, G_loss=m.G_loss, dynamic_viscosity=m.G_loss / omega,
                intrinsic_storage=m.G_storage / phi,
                intrinsic_dynamic_viscosity=(m.G_loss / omega - 1) / phi,
                last_period_change_storage=(last.G_storage - m.G_storage) / phi,
                last_period_change_dynamic=(last.G_loss - m.G_loss) / omega / phi,
                wall_G_storage=wall_fit.G_storage, wall_G_loss=wall_fit.G_loss,
                D_max=float(np.max(s["p0_D"][window])), steps=int(s["step"][-1]),
                remeshes=int(s["remeshes"][-1]), wall_seconds=wall)


def steady_point(Ca: float, nodes: int, t_end: float = STEADY_T_END) -> dict:
    """Steady shear at rate 1 in the same geometry and mesh: the averages over the
    second half of the run (as tools/validate/rheology.py)."""
    case = case_from_dict(case_table(Ca, nodes, {}, t_end, dt=0.01),
                          source="validate.oscillatory")
    _, s, wall = integrate(case, sample=0.1)
    r = rheology_averages(s, t_from=t_end / 2)
    return dict(Ca=Ca, nodes=nodes, viscosity=r["viscosity"], viscosity_err=r["viscosity_err"],
                intrinsic_viscosity=r["intrinsic_viscosity"],
                intrinsic_viscosity_err=r["intrinsic_viscosity_err"],
                D=float(np.mean(s["p0_D"][s["time"] >= t_end / 2])), t_from=r["t_from"],
                t_to=r["t_to"], wall_seconds=wall)


def theory(omega, Ca: float = CA) -> tuple:
    """([G'], [G''] / omega) of the dilute, unbounded, linear theory (module docstring)."""
    x = np.asarray(omega, float) * Ca
    return 4 * x * x / Ca / (1 + x * x), 2 * (1 - x * x) / (1 + x * x)


def slope(x, y) -> float:
    """The least-squares slope of log y against log x."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def extrapolate(w, e) -> float:
    """e at omega -> 0 from the two lowest frequencies, as e(0) - c omega^2."""
    (w1, w2), (e1, e2) = w[:2], e[:2]
    return float(e1 + (e1 - e2) * w1 ** 2 / (w2 ** 2 - w1 ** 2))


def analysis(rec: dict) -> dict:
    """The figures the page states, from the record's rows."""
    rows = sorted(rec["rows"], key=lambda r: r["omega"])
    w = np.array([r["omega"] for r in rows])
    gs = np.array([r["intrinsic_storage"] for r in rows])
    ev = np.array([r["intrinsic_dynamic_viscosity"] for r in rows])
    lin, nonlin = rec["steady_linear"], rec["steady"]
    gap = lin["intrinsic_viscosity"] - ev
    out = dict(storage_slope_2=slope(w[:2], gs[:2]), storage_slope_3=slope(w[:3], gs[:3]),
               theory_slope_2=slope(w[:2], theory(w[:2])[0]),
               theory_slope_3=slope(w[:3], theory(w[:3])[0]),
               # the dynamic viscosity against either steady viscosity, per omega
               against_linear=[r["dynamic_viscosity"] / lin["viscosity"] - 1 for r in rows],
               against_steady=[r["dynamic_viscosity"] / nonlin["viscosity"] - 1
                               for r in rows],
               intrinsic_gap_linear=[float(g) for g in gap],
               gap_slope=slope(w[:2], gap[:2]) if np.all(gap[:2] > 0) else math.nan,
               limit=extrapolate(w, ev), theory_limit=extrapolate(w, theory(w)[1]),
               high_storage_ratio=float(gs[-1] / gs[-2]),
               theory_storage_ratio=float(theory(w[-1])[0] / theory(w[-2])[0]),
               high_dynamic_change=float(ev[-1] - ev[-2]),
               wall_mismatch=max(max(abs(r["wall_G_storage"] / r["G_storage"] - 1),
                                     abs(r["wall_G_loss"] / r["G_loss"] - 1)) for r in rows))
    lo, hi = (rec.get("linearity") or [None, None])[:2]
    if lo and hi:
        out["linearity_storage"] = hi["intrinsic_storage"] / lo["intrinsic_storage"] - 1
        out["linearity_dynamic"] = (hi["intrinsic_dynamic_viscosity"]
                                    / lo["intrinsic_dynamic_viscosity"] - 1)
    return out


def render(rec: dict) -> str:
    """The markdown of the record: the moduli table and what follows from it."""
    a = analysis(rec)
    lin, st = rec["steady_linear"], rec["steady"]
    rows = sorted(rec["rows"], key=lambda r: r["omega"])
    r0 = rows[0]
    lines = [f"Ca = {r0['Ca']:g}, Re = 0, H/d = {H:g}, L = 2H, {rec['nodes']} surface nodes, "
             f"gamma0 = {r0['gamma0']:g}, {r0['steps_per_period']} steps a period, "
             f"{r0['periods_fitted']} periods fitted after the start-up; "
             f"`{rec['command']}`, {rec['date']}, commit {rec['commit']}, stress trace "
             f"{rec['stress_trace']}, {rec['total_seconds']:.0f} s:", "",
             "| omega | omega Ca | skipped | G' | G'' | G''/omega | [G'] | [G'']/omega | "
             "theory [G'] | theory [G'']/omega | last period: d[G'], d[G'']/omega | "
             "D max | wall (s) |", "|" + "---|" * 13]
    for r in rows:
        tg, te = theory(r["omega"], r["Ca"])
        lines.append(
            f"| {r['omega']:g} | {r['omega'] * r['Ca']:g} | {r['periods_skipped']} | "
            f"{r['G_storage']:.4e} | {r['G_loss']:.6g} | {r['dynamic_viscosity']:.6f} | "
            f"{r['intrinsic_storage']:.4f} | {r['intrinsic_dynamic_viscosity']:.4f} | "
            f"{float(tg):.4f} | {float(te):.4f} | {r['last_period_change_storage']:+.1e}, "
            f"{r['last_period_change_dynamic']:+.1e} | {r['D_max']:.4f} | "
            f"{r['wall_seconds']:.0f} |")
    lines += ["", "Steady shear in the same geometry and mesh (averages over t in "
              f"[{st['t_from']:g}, {st['t_to']:g}]):", "",
              "| Ca | D | eta_eff | [eta] | error | wall (s) |", "|---|---|---|---|---|---|"]
    for s in (lin, st):
        lines.append(f"| {s['Ca']:g} | {s['D']:.4f} | {s['viscosity']:.6f} | "
                     f"{s['intrinsic_viscosity']:.4f} | {s['intrinsic_viscosity_err']:.1e} | "
                     f"{s['wall_seconds']:.0f} |")
    lines += ["", "G''/omega against the steady eta_eff, relative difference (and the "
              "intrinsic gap [eta](Ca = "
              f"{lin['Ca']:g}) - [G'']/omega):", "",
              "| omega | against eta_eff(Ca = " + f"{lin['Ca']:g}) | against eta_eff(Ca = "
              f"{st['Ca']:g}) | intrinsic gap |", "|---|---|---|---|"]
    for r, dl, ds, g in zip(rows, a["against_linear"], a["against_steady"],
                            a["intrinsic_gap_linear"]):
        lines.append(f"| {r['omega']:g} | {dl:+.2e} | {ds:+.2e} | {g:+.4f} |")
    lines += ["", f"- Low-frequency slope of G': {a['storage_slope_2']:.3f} over omega = "
              f"{rows[0]['omega']:g}, {rows[1]['omega']:g} and {a['storage_slope_3']:.3f} "
              f"over the lowest three (the theory's: {a['theory_slope_2']:.3f}, "
              f"{a['theory_slope_3']:.3f}; 2 as omega -> 0).",
              f"- The intrinsic gap goes as omega^{a['gap_slope']:.2f} between the two "
              "lowest frequencies." if math.isfinite(a["gap_slope"]) else
              "- The intrinsic gap is not positive at the two lowest frequencies.",
              f"- Extrapolated to omega -> 0 (e(0) - c omega^2 through the two lowest): "
              f"[G'']/omega -> {a['limit']:.4f} against the steady [eta] = "
              f"{lin['intrinsic_viscosity']:.4f} at Ca = {lin['Ca']:g} "
              f"({a['limit'] / lin['intrinsic_viscosity'] - 1:+.1e}); the same extrapolation "
              f"of the theory gives {a['theory_limit']:.4f} for its 2.",
              f"- High frequency: [G'] grows by a factor {a['high_storage_ratio']:.3f} from "
              f"omega = {rows[-2]['omega']:g} to {rows[-1]['omega']:g} (the theory's: "
              f"{a['theory_storage_ratio']:.3f}, towards 4 / Ca = {4 / r0['Ca']:g}) and "
              f"[G'']/omega moves by {a['high_dynamic_change']:+.4f}, towards the inviscid "
              "inclusion's -2 in the theory.",
              f"- The moduli of the wall shear stress agree with those of sigma_xy to "
              f"{a['wall_mismatch']:.1e} (relative, largest over the rows)."]
    if "linearity_storage" in a:
        lo, hi = rec["linearity"]
        lines.append(f"- Linearity (omega = {lo['omega']:g}): gamma0 = {hi['gamma0']:g} "
                     f"against {lo['gamma0']:g} changes [G'] by "
                     f"{a['linearity_storage']:+.2e} and [G'']/omega by "
                     f"{a['linearity_dynamic']:+.2e} (relative).")
    for c in rec.get("checks", []):
        base = [r for r in rows if r["omega"] == c["omega"]][0]
        lines.append(
            f"- {c['label']} (omega = {c['omega']:g}): [G'] {c['intrinsic_storage']:.4f} "
            f"against {base['intrinsic_storage']:.4f} "
            f"({c['intrinsic_storage'] / base['intrinsic_storage'] - 1:+.2e}), "
            f"[G'']/omega {c['intrinsic_dynamic_viscosity']:.4f} against "
            f"{base['intrinsic_dynamic_viscosity']:.4f}.")
    return "\n".join(lines) + "\n"


def plot(rec: dict, path: pathlib.Path) -> None:
    """[G'] and [G''] / omega against omega, with the theory and the steady values."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = sorted(rec["rows"], key=lambda r: r["omega"])
    w = np.array([r["omega"] for r in rows])
    wf = np.geomspace(w[0] / 2, w[-1] * 2, 200)
    tg, te = theory(wf, rows[0]["Ca"])
    fig = Figure(figsize=(10, 4.2))
    ax1, ax2 = fig.subplots(1, 2)
    ax1.loglog(w, [r["intrinsic_storage"] for r in rows], "o", color="C0",
               label=f"almansi, {rec['nodes']} nodes")
    ax1.loglog(wf, tg, "-", color="0.5", lw=1, label="dilute unbounded linear theory")
    g0 = rows[0]["intrinsic_storage"]
    ax1.loglog(wf[wf < w[2]], g0 * (wf[wf < w[2]] / w[0]) ** 2, ":", color="k",
               label="omega^2")
    ax1.set_xlabel("omega")
    ax1.set_ylabel("[G'] = G' / phi")
    ax2.semilogx(w, [r["intrinsic_dynamic_viscosity"] for r in rows], "o", color="C1",
                 label=f"almansi, {rec['nodes']} nodes")
    ax2.semilogx(wf, te, "-", color="0.5", lw=1, label="dilute unbounded linear theory")
    for s, style in ((rec["steady_linear"], "--"), (rec["steady"], "-.")):
        ax2.axhline(s["intrinsic_viscosity"], ls=style, color="C2", lw=1,
                    label=f"steady [eta], Ca = {s['Ca']:g}")
    ax2.set_xlabel("omega")
    ax2.set_ylabel("[G''] / omega = (G''/omega - 1) / phi")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    fig.suptitle(f"One particle, Ca = {rows[0]['Ca']:g}, Re = 0, H/d = {H:g}, "
                 f"gamma0 = {rows[0]['gamma0']:g}: intrinsic moduli")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)


def commit() -> str:
    """The commit of the working tree, with ``+changes`` when almansi/ differs from it."""
    git = lambda *a: subprocess.run(["git", *a], cwd=ROOT, capture_output=True,
                                    text=True).stdout.strip()
    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + ("+changes" if git("status", "--porcelain", "--", "almansi") else "")


def publish(rec: dict, write: bool) -> bool:
    """Regenerate the page's section (and with ``write`` the figure) from ``rec``."""
    table = render(rec)
    if write:
        plot(rec, FIGURE)
        print(f"wrote {FIGURE}")
    return update_page(PAGE, lambda old: replace_between(old, BEGIN, END, table), write)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.validate.oscillatory",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=48)
    ap.add_argument("--quick", action="store_true", help="24 nodes, two frequencies: a check")
    ap.add_argument("--report", action="store_true",
                    help="only regenerate the table (and with --write the figure) from "
                         "docs/data/oscillatory_moduli.json")
    ap.add_argument("--write", action="store_true",
                    help="store the record, draw the figure, regenerate docs/validation.md")
    a = ap.parse_args(argv)
    if a.quick and a.write:
        ap.error("--quick checks that the script runs; its figures are no result to --write")
    if a.report:
        return 0 if publish(json.loads(RECORD.read_text()), a.write) else 1
    nodes = 24 if a.quick else a.nodes
    omegas = (1.0, 10.0) if a.quick else OMEGAS
    fit = 1 if a.quick else FIT_PERIODS
    steps = 40 if a.quick else STEPS
    t0 = time.perf_counter()
    rows = []
    for omega in omegas:
        rows.append(oscillatory_point(omega, GAMMA0, nodes, steps=steps, fit_periods=fit))
        r = rows[-1]
        print(f"omega = {omega:g}: G' = {r['G_storage']:.5e}, G'' = {r['G_loss']:.6f}, "
              f"[G'] = {r['intrinsic_storage']:.4f}, [G'']/omega = "
              f"{r['intrinsic_dynamic_viscosity']:.4f} ({r['steps']} steps, "
              f"{r['wall_seconds']:.0f} s)", flush=True)
    w_lin, g_lin = (omegas[0], 2 * GAMMA0) if a.quick else LINEARITY
    base = [r for r in rows if r["omega"] == w_lin][0]
    linearity = [base, oscillatory_point(w_lin, g_lin, nodes, steps=steps, fit_periods=fit)]
    print(f"gamma0 = {g_lin:g}, omega = {w_lin:g}: [G'] = "
          f"{linearity[1]['intrinsic_storage']:.4f}, [G'']/omega = "
          f"{linearity[1]['intrinsic_dynamic_viscosity']:.4f}", flush=True)
    checks = []
    if not a.quick:
        for label, omega, kw in ((f"{nodes + 16} surface nodes", 5.0, dict(nodes=nodes + 16)),
                                 (f"{nodes + 16} surface nodes", 50.0, dict(nodes=nodes + 16)),
                                 (f"{2 * STEPS} steps a period", 5.0,
                                  dict(nodes=nodes, steps=2 * STEPS))):
            c = oscillatory_point(omega, GAMMA0, **kw)
            checks.append(dict(c, label=label))
            print(f"{label}, omega = {omega:g}: [G'] = {c['intrinsic_storage']:.4f}, "
                  f"[G'']/omega = {c['intrinsic_dynamic_viscosity']:.4f} "
                  f"({c['wall_seconds']:.0f} s)", flush=True)
    t_steady = 1.0 if a.quick else STEADY_T_END
    ca_linear = CA * GAMMA0 * min(omegas)
    steady_linear = steady_point(ca_linear, nodes, t_steady)
    steady = steady_point(CA, nodes, t_steady)
    for s in (steady_linear, steady):
        print(f"steady Ca = {s['Ca']:g}: eta_eff = {s['viscosity']:.6f}, [eta] = "
              f"{s['intrinsic_viscosity']:.4f} ({s['wall_seconds']:.0f} s)", flush=True)
    rec = dict(command=f"python -m tools.validate.oscillatory --nodes {nodes} --write",
               nodes=nodes, almansi_version=__version__, commit=commit(),
               stress_trace=Case().solver.stress_trace,
               date=datetime.date.today().isoformat(), rows=rows, linearity=linearity,
               checks=checks, steady_linear=steady_linear, steady=steady,
               total_seconds=time.perf_counter() - t0)
    print(render(rec))
    if a.write:
        RECORD.write_text(json.dumps(rec, indent=1) + "\n")
        print(f"wrote {RECORD}")
        publish(rec, write=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
