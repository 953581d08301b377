"""Check of the accuracy request: at run.accuracy = 1e-2, 1e-3 and 3e-4 and Ca = 0.05, 0.2
and 0.5, is the true error within the request, and within the estimate?

Each point is one particle (Re = 0.125, H = 8, L = 16, from rest) with ``[run] accuracy``
and nothing else about resolution or stopping: almansi chooses the mesh, the time
tolerance and the steady stop (almansi/config/accuracy.py).  The true error is the
larger of the relative errors of the reported window means of D and phi (phi relative to
90 degrees) against the converged values of docs/data/ca_sweep_precise.csv (150
surface nodes, a start-up on 300, tol 1e-4, steady to 0.1%).  The points run one after
the other, in this process.

    python -m tools.validate.accuracy [--ca 0.05 0.2 0.5] [--accuracy 1e-2 1e-3 3e-4]
                                      [--resume] [--write]

``--write`` stores the rows in docs/data/accuracy_check.json and the table in
docs/performance.md between the ``accuracy-check`` markers; ``--resume`` keeps the
stored rows and runs the missing points only.
"""
from __future__ import annotations

import argparse
import csv
import json
import pathlib
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "data" / "accuracy_check.json"
PRECISE = ROOT / "docs" / "data" / "ca_sweep_precise.csv"
DOC = ROOT / "docs" / "performance.md"
BEGIN, END = "<!-- accuracy-check:begin -->", "<!-- accuracy-check:end -->"


def references() -> dict[float, dict]:
    with open(PRECISE, newline="") as f:
        return {float(r["flow.Ca"]): {"D": float(r["p0_D"]), "phi": float(r["p0_phi"])}
                for r in csv.DictReader(f)}


def one_point(ca: float, accuracy: float, ref: dict) -> dict:
    """Run one request and compare what it reports with the converged values."""
    import almansi
    from almansi.config import case_from_dict
    case = case_from_dict({"run": {"accuracy": accuracy}, "flow": {"Re": 0.125, "Ca": ca},
                           "channel": {"H": 8.0, "L": 16.0},
                           "particles": [{"center": [8.0, 4.0], "diameter": 1.0}],
                           "output": {"fields_interval": 0.0, "plots": False}},
                          source=f"<accuracy check Ca {ca:g}, {accuracy:g}>")
    w0, c0 = time.perf_counter(), time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        s = almansi.run(case, out=pathlib.Path(tmp) / "run", quiet=True)
        ts = almansi.read_run(pathlib.Path(tmp) / "run").timeseries
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    a, p = s["accuracy"], s["accuracy"]["particles"][0]
    err_D = abs(p["D"] / ref["D"] - 1)
    err_phi = abs(p["phi"] - ref["phi"]) / 90.0
    err = max(err_D, err_phi)
    return dict(Ca=ca, requested=accuracy, nodes=a["settings"]["mesh.surface_nodes"],
                far_size=a["settings"]["mesh.far_size"], tol=a["settings"]["time.tol"],
                steady_tol=a["settings"]["time.steady_tol"], stop_time=s["final_time"],
                steady_stop=a["steady_stop"], D=p["D"], phi=p["phi"], D_ref=ref["D"],
                phi_ref=ref["phi"], error_D=err_D, error_phi=err_phi, error=err,
                estimated=a["estimated"], a_priori=p["a_priori"]["total"],
                uncertainty=p["uncertainty"], change=p["change"], range=p["range"],
                within_request=err <= accuracy,
                within_estimate=a["estimated"] is not None and err <= a["estimated"],
                steps=s["steps"], rejected=s["rejected_steps"],
                triangles=s["mesh"]["triangles"], cpu_s=cpu, wall_s=wall,
                run_wall_s=s["wall_seconds"],
                series={"time": [float(x) for x in ts["time"]],
                        "D": [round(float(x), 8) for x in ts["p0_D"]],
                        "phi": [round(float(x), 5) for x in ts["p0_phi"]]})


def table(rows: list[dict]) -> str:
    lines = ["| Ca | requested | nodes | tol | steady stop at t | estimated | true error "
             "(D, phi) | within request | steps | CPU s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["Ca"], -r["requested"])):
        lines.append(
            f"| {r['Ca']:g} | {r['requested']:g} | {r['nodes']} | {r['tol']:g} | "
            f"{r['stop_time']:g}{'' if r['steady_stop'] else ' (cap)'} | "
            f"{r['estimated']:.1e} | {r['error']:.1e} ({r['error_D']:.1e}, "
            f"{r['error_phi']:.1e}) | {'yes' if r['within_request'] else '**no**'} | "
            f"{r['steps']} | {r['cpu_s']:.1f} |")
    return "\n".join(lines)


def write_doc(rows: list[dict], command: str) -> None:
    text = DOC.read_text(encoding="utf-8")
    block = "\n".join([BEGIN, f"`{command}`", "", table(rows), "", END])
    if BEGIN in text:
        head, rest = text.split(BEGIN, 1)
        text = head + block + rest.split(END, 1)[1]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    DOC.write_text(text, encoding="utf-8")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ca", type=float, nargs="+", default=[0.05, 0.2, 0.5])
    ap.add_argument("--accuracy", type=float, nargs="+", default=[1e-2, 1e-3, 3e-4])
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args(argv)
    refs = references()
    rows = json.loads(DATA.read_text())["rows"] if args.resume and DATA.exists() else []
    have = {(r["Ca"], r["requested"], r["nodes"], r["tol"]) for r in rows}
    from almansi.config.accuracy import choose
    for ca in args.ca:
        for a in args.accuracy:
            c = choose(a, [ca])
            if (ca, a, c.surface_nodes, c.tol) in have:
                continue
            rows = [r for r in rows if (r["Ca"], r["requested"]) != (ca, a)]
            r = one_point(ca, a, refs[ca])
            rows.append(r)
            print(f"Ca {ca:g} accuracy {a:g}: {r['nodes']} nodes, tol {r['tol']:g}, stop at "
                  f"t = {r['stop_time']:g}; estimated {r['estimated']:.2e}, true "
                  f"{r['error']:.2e} (D {r['error_D']:.2e}, phi {r['error_phi']:.2e}); "
                  f"{r['steps']} steps, CPU {r['cpu_s']:.1f} s, wall {r['wall_s']:.1f} s",
                  flush=True)
            if args.write:
                DATA.write_text(json.dumps({"command": "python -m tools.validate.accuracy "
                                            "--write", "reference": str(PRECISE.name),
                                            "rows": rows}, indent=1) + "\n")
    print(table(rows))
    if args.write:
        write_doc(rows, "python -m tools.validate.accuracy --write")


if __name__ == "__main__":
    main()
