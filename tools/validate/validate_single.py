"""Single elastic particle in shear: the paper's sections 3.1-3.4 at full resolution.

H = 8, L = 16, one particle of diameter 1 at the center, 150 surface nodes (about
12,000 triangles), adaptive BDF2 (almansi.validation.paper).  Prints a markdown report;
``--write`` stores the figures in docs/data/validate_single.json and regenerates the
single-particle part of docs/validation.md from it (the notes that follow it, after the
``single:end`` marker, and the many-particle section are kept).  ``--report`` only
regenerates the page from the stored record (with ``--write``; without it, it says
whether the page is up to date).  ``--quick`` runs everything at 32 surface nodes to
short end times (about two minutes on two cores): a check of the script, no result.
``--parts`` reruns some parts only; with ``--write`` their figures replace those of the
stored record, which says for each part when, with which version and with which trace
of the solid stress it was made.

    python -m tools.validate.validate_single [--quick] [--write] [--report] [--jobs 2]
                                             [--parts table1 recovery waves]
"""
from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from almansi import __version__
from almansi.errors import SolverFailure
from almansi.geometry.ale import vertex_normals
from almansi.physics.diagnostics import surface_profiles
from almansi.physics.probes import probe, spectrum
from almansi.validation.criteria import steady_value
from almansi.validation.paper import TARGETS, make_case
from almansi.validation.runs import integrate
from tools.validate.docs import update_page

ROOT = pathlib.Path(__file__).resolve().parents[2]
RECORD = ROOT / "docs" / "data" / "validate_single.json"
DOC = ROOT / "docs" / "validation.md"
COMMAND = "python -m tools.validate.validate_single"

CA_SWEEP = (0.02, 0.05, 0.08, 0.1, 0.2, 0.3, 0.5)
#: end of the part of docs/validation.md that this script writes
SINGLE_END = "<!-- single:end -->"
MULTI_BEGIN = "<!-- multi:begin -->"
#: end times of --quick (a check, not a result)
QUICK = dict(steady=1.0, table1=0.2, stop=0.5, recovery=1.0, waves=0.3, nodes=32)


def _mesh(quick, n=150):
    return dict(surface_nodes=QUICK["nodes"] if quick else n, far_size=0.5 if quick else 0.25,
                grading=0.3 if quick else 0.2)


def job_steady(args):
    """Steady D, phi, area error and tank-treading of one (Ca, Re, N, tol)."""
    Ca, Re, n, tol, t_end, quick = args
    t_end = QUICK["steady"] if quick else t_end
    case = make_case(flow=dict(Ca=Ca, Re=Re), mesh=_mesh(quick, n),
                     time=dict(t_end=t_end, tol=tol))
    try:
        sim, s, wall = integrate(case, sample=0.1)
    except SolverFailure as exc:
        return dict(Ca=Ca, Re=Re, n=n, tol=tol, failed=str(exc))
    t = s["time"]
    D, dD = steady_value(t, s["p0_D"])
    phi, dphi = steady_value(t, s["p0_phi"])
    # tank-treading: normal velocity on the surface relative to the tangential one
    mesh = sim.stepper.mesh_at(sim.state)
    srf = mesh.surfaces[0]
    vel = sim.stepper.nodal_velocity(sim.state.U)[srf] - [s["p0_u"][-1], s["p0_v"][-1]]
    n_hat = vertex_normals(mesh.vertices[srf])
    un = np.abs(np.sum(vel * n_hat, 1)).max()
    ut = np.abs(vel[:, 0] * -n_hat[:, 1] + vel[:, 1] * n_hat[:, 0]).mean()
    # monotone rise of D(t) until it first reaches 99% of its steady value
    D_t = s["p0_D"]
    k = int(np.argmax(D_t >= 0.99 * D))
    mono = bool(np.all(np.diff(D_t[:k + 1]) > 0))
    return dict(Ca=Ca, Re=Re, n=n, tol=tol, D=D, dD=dD, phi=phi, dphi=dphi,
                area=float(np.abs(s["p0_area_error"]).max()), un=un, ut=ut,
                monotone=mono, steps=int(sim.state.step), wall=wall)


def job_table1(quick):
    case = make_case(flow=dict(Ca=0.004), mesh=_mesh(quick), time=dict(t_end=QUICK["table1"] if quick else 4.0, dt=0.002))
    sim, s, wall = integrate(case, sample=0.1)
    prof = surface_profiles(sim.stepper.mesh_at(sim.state), sim.stepper, sim.state.U)
    th = prof["theta"]
    trace = prof["tau_xx"] + prof["tau_yy"]
    bretherton = -2 * np.sin(2 * th)
    return dict(trace=float(np.abs(trace).max()), txy=float(prof["tau_xy"].mean()),
                p_err=float(np.abs(prof["p_fluid"] - bretherton).max()),
                p_err_solid=float(np.abs(prof["p_solid"] - prof["p_solid"].mean()
                                         - (-2 * np.sin(2 * th) * 0)).max()),
                D=float(s["p0_D"][-1]), phi=float(s["p0_phi"][-1]), wall=wall,
                area=float(np.abs(s["p0_area_error"]).max()))


def job_recovery(quick):
    stop, t_end = (QUICK["stop"], QUICK["recovery"]) if quick else (8.0, 20.0)
    case = make_case(channel=dict(stop_time=stop), mesh=_mesh(quick), time=dict(t_end=t_end))
    sim, s, wall = integrate(case, sample=0.1)
    mesh = sim.stepper.mesh_at(sim.state)
    P = mesh.vertices[mesh.surfaces[0]]
    c = P.mean(0)
    r = np.linalg.norm(P - c, axis=1)
    D_stop = float(s["p0_D"][np.argmin(np.abs(s["time"] - stop))])
    return dict(D_stop=D_stop, D_end=float(s["p0_D"][-1]),
                r_dev=float(np.abs(r / 0.5 - 1).max()), wall=wall,
                area=float(np.abs(s["p0_area_error"]).max()))


def job_waves(quick):
    case = make_case(mesh=_mesh(quick), time=dict(t_end=QUICK["waves"] if quick else 1.5,
                                                  dt=0.002, dt_max=0.005))
    point = np.array([[8.05, 4.05]])
    cb = lambda sim: {"probe_v": float(probe(sim.stepper, sim.state, point)["vy"][0])}
    sim, s, wall = integrate(case, sample=0.005, callback=cb)
    sel = (s["time"] >= 0.1) & (s["time"] <= 1.0)
    # the probe follows the slow deformation too: remove it over 0.2 (> a wave period)
    _, _, f_peak = spectrum(s["time"][sel], s["probe_v"][sel], detrend_window=0.2)
    b = float(np.mean(s["p0_b"][sel]))
    c = 1 / np.sqrt(case.flow.Re * case.flow.Ca)
    return dict(f_peak=f_peak, f_theory=c / (2 * b), b=b, c=c, wall=wall)


#: the parts of the record, in the order they run
PARTS = ("convergence", "ca_sweep", "table1", "recovery", "waves")


def part_stamp() -> dict:
    """When, with which version and with which solid-stress trace a part was made."""
    return dict(date=datetime.date.today().isoformat(), almansi_version=__version__,
                stress_trace=make_case().solver.stress_trace)


def rerun_parts(stored: dict, parts, quick: bool, jobs: int) -> dict:
    """The stored record with ``parts`` rerun (the others kept as they are)."""
    new = run_all(quick, jobs, parts)
    rec = dict(stored)
    stamps = dict(stored.get("parts", {}))
    for part in parts:
        rec[part] = new[part]
        stamps[part] = new["parts"][part]
    if "convergence" in parts:
        rec["mesh_change"], rec["tol_change"] = new["mesh_change"], new["tol_change"]
    rec["parts"] = stamps
    return rec


def run_all(quick: bool, jobs: int, parts=PARTS) -> dict:
    """Run ``parts`` (every part by default); the record of their figures."""
    q = quick
    T = 12.0
    conv = [(0.2, 0.125, 100, 1e-3, T, q), (0.2, 0.125, 150, 1e-3, T, q),
            (0.2, 0.125, 150, 3e-4, T, q), (0.2, 0.5, 150, 1e-3, T, q),
            (0.2, 0.05, 150, 1e-3, T, q)]
    sweep = [(ca, 0.125, 150, 1e-3, T if ca < 0.3 else 16.0, q) for ca in CA_SWEEP if ca != 0.2]
    # the Ca = 0.2 row of the sweep is the 150-node row of the convergence study
    conv_jobs = conv if set(parts) & {"convergence", "ca_sweep"} else []
    with ProcessPoolExecutor(jobs) as pool:
        f_conv = [pool.submit(job_steady, j) for j in conv_jobs
                  if "convergence" in parts or j is conv[1]]
        f_sweep = [pool.submit(job_steady, j) for j in sweep] if "ca_sweep" in parts else []
        f_t1 = pool.submit(job_table1, q) if "table1" in parts else None
        f_rec = pool.submit(job_recovery, q) if "recovery" in parts else None
        f_w = pool.submit(job_waves, q) if "waves" in parts else None
        conv_r = [f.result() for f in f_conv]
        ca02 = conv_r[1] if "convergence" in parts else (conv_r[0] if conv_r else None)
        sweep_r = sorted([f.result() for f in f_sweep] + [ca02], key=lambda r: r["Ca"]) \
            if "ca_sweep" in parts else []
        out = {"table1": f_t1, "recovery": f_rec, "waves": f_w}
        out = {k: f.result() for k, f in out.items() if f is not None}
    for r in (conv_r if "convergence" in parts else []) + sweep_r:
        if "failed" not in r:
            r["un_over_ut"] = r["un"] / r["ut"]
            r["D_over_Ca"] = r["D"] / r["Ca"]
    if "waves" in out:
        out["waves"]["frequency_ratio"] = out["waves"]["f_peak"] / out["waves"]["f_theory"]
    rec = dict(command=COMMAND + (" --quick" if quick else "") + " --write", quick=quick,
               almansi_version=__version__, date=datetime.date.today().isoformat(),
               newton_tol=make_case().newton_tolerance(), **out,
               parts={p: part_stamp() for p in parts})
    if "convergence" in parts:
        d100, d150, d150t = (conv_r[k].get("D", np.nan) for k in range(3))
        rec.update(convergence=conv_r, mesh_change=abs(d100 - d150) / d150,
                   tol_change=abs(d150 - d150t) / d150t)
    if "ca_sweep" in parts:
        rec["ca_sweep"] = sweep_r
    return rec


def _nan_failed(r: dict) -> dict:
    """A row with NaN figures where its run failed."""
    if "failed" not in r:
        return r
    return dict(r, D=np.nan, dD=np.nan, phi=np.nan, dphi=np.nan, area=np.nan,
                un_over_ut=np.nan, D_over_Ca=np.nan, steps=0, wall=np.nan, monotone=False)


def provenance(rec: dict) -> str:
    """Which parts were made when, and with which trace of the solid stress (a record
    made before the parts were stamped: all of them on its date, with the transported
    trace, the default then)."""
    old = dict(date=rec["date"] or "an earlier run", almansi_version=rec["almansi_version"],
               stress_trace="transported")
    stamps = {p: rec.get("parts", {}).get(p, old) for p in PARTS}
    groups: dict = {}
    for p, st in stamps.items():
        groups.setdefault((st["date"], st["stress_trace"]), []).append(p)
    return "Made " + "; ".join(f"{', '.join(ps)}: {d}, {tr} stress trace"
                               for (d, tr), ps in groups.items()) + "."


def render(rec: dict) -> str:
    """The single-particle part of docs/validation.md from a record."""
    q = rec["quick"]
    conv_r = [_nan_failed(r) for r in rec["convergence"]]
    sweep_r = [_nan_failed(r) for r in rec["ca_sweep"]]
    t1, rv, wv = rec["table1"], rec["recovery"], rec["waves"]
    target = {k: f"(target {t.text})" for k, t in TARGETS.items()}
    out = [f"# Validation: one elastic particle in shear{' (quick, 32 nodes)' if q else ''}",
           "", f"Produced by `{COMMAND} --write` (H = 8, L = 16, "
           f"d = 1, adaptive BDF2, tol 1e-3 unless stated, Newton tol "
           f"{rec['newton_tol']:g}".replace("e-0", "e-") + "). Steady values are the mean over "
           "the last 4 time units; +- is half the peak-to-peak there.", "",
           provenance(rec), "",
           "## Ca = 0.2: convergence in mesh and time step", "",
           "| Re | surface nodes | tol | D | phi (deg) | max area error | max u.n / mean u.t | steps | wall (s) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in conv_r:
        out.append(f"| {r['Re']} | {r['n']} | {r['tol']:g} | {r['D']:.5f} +- {r['dD']:.5f} | "
                   f"{r['phi']:.2f} +- {r['dphi']:.2f} | {r['area']:.1e} | "
                   f"{r['un_over_ut']:.1e} | {r['steps']} | {r['wall']:.0f} |")
    out += ["", f"Mesh: |D(100) - D(150)| / D(150) = {rec['mesh_change']:.2%}; "
            f"time step: |D(tol 1e-3) - D(tol 3e-4)| / D = {rec['tol_change']:.2%}.",
            "", "## D against Ca (Re = 0.125, 150 nodes)", "",
            "| Ca | D | D/Ca | phi (deg) | D(t) monotone up to 99% of D | max area error | wall (s) |",
            "|---|---|---|---|---|---|---|"]
    for r in sweep_r:
        out.append(f"| {r['Ca']} | {r['D']:.5f} +- {r['dD']:.5f} | {r['D_over_Ca']:.3f} | "
                   f"{r['phi']:.2f} | {'yes' if r['monotone'] else 'no'} | {r['area']:.1e} | "
                   f"{r['wall']:.0f} |")
    failed = [r for r in conv_r + sweep_r if r.get("failed")]
    for r in failed:
        out.append(f"- Ca = {r['Ca']}, Re = {r['Re']}, {r['n']} nodes: FAILED: {r['failed']}")
    if failed:
        out.append("  (see docs/notes/2026-12-14-large-deformation.md for the diagnostics of a large-deformation "
                   "failure: tools/studies/watch_stress.py)")
    out += ["", "D/Ca above 1 at small Ca is the walls' confinement: it falls to 1.013 at "
            "H/d = 16 (`python -m tools.validate.confinement`, \"Wall confinement\" below)."]
    out += ["", "## Table 1: Ca = 0.004, Re = 0.125 (solid side of the surface)", "",
            f"- max |tau_xx + tau_yy| = {t1['trace']:.4f} {target['table1_trace']}",
            f"- mean tau_xy = {t1['txy']:.4f} {target['table1_tau_xy']}",
            f"- max |p_fluid + 2 sin 2 theta| = {t1['p_err']:.4f} {target['table1_pressure']}",
            f"- D = {t1['D']:.5f}, phi = {t1['phi']:.2f} deg, max area error {t1['area']:.1e}",
            "", "## Recovery: walls stopped at t = 8 (Ca = 0.2)", "",
            f"- D at the stop {rv['D_stop']:.5f}; at t = 20: D = {rv['D_end']:.5f} "
            f"{target['recovery_D']}",
            f"- max |r / r0 - 1| over the surface nodes at t = 20: {rv['r_dev']:.2%} "
            f"{target['recovery_radius']}",
            "", "## Elastic waves (Re = 0.125, Ca = 0.2)", "",
            f"- probe v at (8.05, 4.05), t in [0.1, 1], slow transient removed over 0.2: "
            f"spectral peak {wv['f_peak']:.2f}",
            f"- c / (2 b) = {wv['c']:.3f} / (2 x {wv['b']:.4f}) = {wv['f_theory']:.2f}; "
            f"ratio {wv['frequency_ratio']:.3f} {target['waves_frequency_ratio']}"]
    return "\n".join(out) + "\n"


def page(old: str, rec: dict) -> str:
    """docs/validation.md with its single-particle part regenerated from ``rec``: the
    notes after the single:end marker and the many-particle section are kept (before the
    marker existed, the part ended at the first ``###`` heading after the waves)."""
    if SINGLE_END in old:
        rest = old[old.index(SINGLE_END) + len(SINGLE_END):]
    else:
        start = old.find("## Elastic waves")
        ends = [k for k in (old.find("\n### ", start), old.find(MULTI_BEGIN, start))
                if start >= 0 and k >= 0]
        rest = "\n" + old[min(ends):].lstrip("\n") if ends else ""
    rest = rest.lstrip("\n")
    return render(rec) + SINGLE_END + "\n" + ("\n" + rest if rest else "")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog=COMMAND, description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="32 nodes, short runs: a check")
    ap.add_argument("--write", action="store_true",
                    help="store docs/data/validate_single.json and regenerate the page")
    ap.add_argument("--report", action="store_true",
                    help="only regenerate the page from the stored record")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--parts", nargs="+", choices=PARTS, default=None,
                    help="rerun these parts only (with --write: into the stored record)")
    a = ap.parse_args(argv)
    if a.quick and a.write:
        ap.error("--quick checks that the script runs; its figures are no result to --write")
    if a.report:
        rec = json.loads(RECORD.read_text())
        return 0 if update_page(DOC, lambda old: page(old, rec), a.write) else 1
    if a.parts and a.quick:
        # a check of those parts: their figures, no page
        print(json.dumps(run_all(True, a.jobs, a.parts), indent=1, default=float))
        return 0
    if a.parts:
        rec = rerun_parts(json.loads(RECORD.read_text()), a.parts, False, a.jobs)
    else:
        rec = run_all(a.quick, a.jobs)
    print(render(rec))
    if a.write:
        RECORD.write_text(json.dumps(rec, indent=1, default=float))
        print(f"stored in {RECORD}")
        update_page(DOC, lambda old: page(old, rec), True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
