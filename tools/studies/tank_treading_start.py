"""Study of 2026-12-18, conclusion in docs/notes/2026-12-18-tank-treading-start.md: the
solid's memory error from a circle start against a tank-treading start.

The single particle of the stress tests (almansi.validation.paper.scaled_case_table:
Ca = 0.2, H/d = 8, L = 16, element sizes scaled with the surface nodes) runs to t = 30
from unstressed circles (``start.shape = "circle"``, the walls started from rest) or
from the exact steady state of unbounded shear (``"tank_treading"``).  D then carries a
lasting oscillation at half the material's revolution period, the solid's memory error
(docs/notes/2026-12-16-memory-error.md).  Its amplitude is measured by a least-squares
fit D = m + A cos(w t) + B sin(w t) over whole periods from t = 3 (period 6.35, the
least-squares period of every run here), one fit per period; the amplitude is
sqrt(A^2 + B^2), its phase atan2(B, A).  A range over a fixed window, the measure of
the stress tests, depends on where the window falls in the period; the fit does not.

    python -m tools.studies.tank_treading_start [--rows circle:64:0.125 ...] [--workers 2] [--write]
    python -m tools.studies.tank_treading_start --report

``--write`` merges the rows into docs/data/tank_treading_start.json (keyed by shape,
nodes and Re).  The shape ``tank_treading+stokes`` is the tank-treading start with its
velocity from a Stokes step (almansi.simulation.engine.EQUILIBRATE, off by default).
"""
from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from almansi.config import case_from_dict
from almansi.io.rundir import RunDirectory, read_timeseries
from almansi.simulation import run
from almansi.validation.paper import scaled_case_table

ROOT = pathlib.Path(__file__).resolve().parents[2]
RECORD = ROOT / "docs" / "data" / "tank_treading_start.json"
PERIOD = 6.35          # of D's oscillation at Ca = 0.2 (least squares over t = 3-30)
FROM, T_END = 3.0, 30.0
ROWS = [f"{s}:{n}:{re}" for re in ("0.125", "0") for n in (64, 128)
        for s in ("circle", "tank_treading")] + ["circle:150:0.125", "tank_treading:150:0.125"]


def oscillation(t: np.ndarray, D: np.ndarray, t0: float = FROM, T: float = PERIOD):
    """Mean, amplitude and phase (degrees) of D's oscillation, one fit per whole period
    from ``t0``: ``[(t_start, mean, amplitude, phase)]``."""
    w, out = 2 * np.pi / T, []
    for a in np.arange(t0, t.max() - T + 1e-9, T):
        k = (t >= a) & (t < a + T)
        A = np.stack([np.ones(k.sum()), np.cos(w * t[k]), np.sin(w * t[k])], 1)
        c = np.linalg.lstsq(A, D[k], rcond=None)[0]
        out.append((float(a), float(c[0]), float(np.hypot(c[1], c[2])),
                    float(np.degrees(np.arctan2(c[2], c[1])))))
    return out


def one(spec: str, work: str) -> dict:
    """One row; ``spec`` is shape:nodes:Re, the shape ``tank_treading+stokes`` for the
    tank-treading start with the velocity of a Stokes step (engine.EQUILIBRATE)."""
    from almansi.simulation import engine
    shape, nodes, Re = spec.split(":")
    engine.EQUILIBRATE = shape.endswith("+stokes")
    label, shape = shape, shape.split("+")[0]
    d = scaled_case_table(int(nodes), T_END, interval=0.25)
    d["flow"]["Re"] = float(Re)
    d["start"] = {"shape": shape}
    folder = pathlib.Path(work) / spec.replace(":", "_")
    t0 = time.perf_counter()
    summary = run(case_from_dict(d, source="tank_treading_start"),
                  RunDirectory.create(folder, force=True), quiet=True)
    ts = read_timeseries(folder)
    fits = oscillation(ts["time"], ts["p0_D"])
    amp = [f[2] for f in fits]
    mean = float(np.mean([f[1] for f in fits]))
    return dict(shape=label, nodes=int(nodes), Re=float(Re), status=summary.get("status"),
                steps=int(summary.get("steps", 0)), D=mean, amplitude=float(np.mean(amp)),
                amplitude_first=amp[0], amplitude_last=amp[-1], phase=fits[0][3],
                lasting_range_rel=2 * float(np.mean(amp)) / mean,
                wall_seconds=time.perf_counter() - t0)


def commit() -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def store(rows: list[dict]) -> None:
    old = json.loads(RECORD.read_text()) if RECORD.exists() else {}
    key = lambda r: (r["shape"], r["nodes"], r["Re"])
    merged = {key(r): r for r in old.get("rows", [])}
    merged.update({key(r): r for r in rows})
    RECORD.write_text(json.dumps({
        "command": "python -m tools.studies.tank_treading_start --write",
        "case": "scaled_case_table (Ca = 0.2, H/d = 8, L = 16), t = 0-30, outputs every 0.25",
        "measure": f"least-squares sinusoid of period {PERIOD} over whole periods from t = {FROM}",
        "rows": sorted(merged.values(), key=lambda r: (-r["Re"], r["nodes"], r["shape"]))},
        indent=1))


def report() -> str:
    rec = json.loads(RECORD.read_text())
    lines = ["| Re | surface nodes | start | D (mean) | amplitude of D | lasting range (rel.) | "
             "amplitude, first / last period | steps | commit |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rec["rows"]:
        lines.append(f"| {r['Re']:g} | {r['nodes']} | {r['shape']} | {r['D']:.5f} | "
                     f"{r['amplitude']:.2e} | {r['lasting_range_rel']:.2e} | "
                     f"{r['amplitude_first']:.2e} / {r['amplitude_last']:.2e} | {r['steps']} | "
                     f"{r.get('commit', '')} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.studies.tank_treading_start",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--rows", nargs="+", default=ROWS, help="shape:nodes:Re")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--write", action="store_true")
    ap.add_argument("--report", action="store_true")
    a = ap.parse_args(argv)
    if a.report:
        print(report())
        return 0
    work = tempfile.mkdtemp(prefix="almansi_tt_start_")
    with ProcessPoolExecutor(a.workers) as pool:
        for row in pool.map(one, a.rows, [work] * len(a.rows)):
            row["commit"] = commit()
            print(f"{row['shape']:>13} {row['nodes']:4d} nodes Re {row['Re']:g}: D "
                  f"{row['D']:.5f}, amplitude {row['amplitude']:.2e} (first {row['amplitude_first']:.2e}, "
                  f"last {row['amplitude_last']:.2e}), {row['steps']} steps, "
                  f"{row['wall_seconds']:.0f} s", flush=True)
            if a.write:
                store([row])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
