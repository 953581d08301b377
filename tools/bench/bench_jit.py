"""JIT compile cost of a first run and the start-up of a cached one.

Runs the tiny one-particle case (24 surface nodes, a few steps, two particles so the gap
and remesh code is compiled too) in a fresh interpreter twice: first with an empty numba
cache (the cost every new user and every CI run pays once), then with the cache warm.
Prints the wall time of each process, of its import, of its start (import, case,
mesh, pattern, first time step) and of the whole tiny run, and the CPU time of the
process (user + system): compilation runs on one core, so on a shared machine the CPU
time is the figure that compares between runs.

    python -m tools.bench.bench_jit [--keep-cache]

Without ``--keep-cache`` the numba cache files of almansi (``__pycache__/*.nbi|*.nbc``)
are deleted first, so the first process is a true cold start.
"""
from __future__ import annotations

import argparse
import pathlib
import resource
import subprocess
import sys
import tempfile
import time
from tools.bench import harness

ROOT = pathlib.Path(__file__).resolve().parents[2]

CASE = """
[flow]
Re = 0.125
Ca = 0.2
[channel]
H = 4.0
L = 8.0
[[particles]]
center = [2.5, 2.3]
[[particles]]
center = [5.5, 1.7]
[mesh]
surface_nodes = 24
far_size = 1.0
grading = 0.5
[time]
t_end = 0.05
dt = 0.01
[output]
interval = 0.05
fields_interval = 0.05
plots = false
"""

PROBE = """
import time, sys
t0 = time.perf_counter()
import almansi.simulation as s
from almansi.config import load_case
from almansi.io.rundir import RunDirectory
t1 = time.perf_counter()
case = load_case(sys.argv[1])
sim = s.Simulation(case)
sim.advance_to(case.time.dt)
t2 = time.perf_counter()
s.run(case, RunDirectory.create(sys.argv[2], force=True), quiet=True)
t3 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f} {t3 - t2:.3f}")
"""


def clear_cache() -> int:
    n = 0
    for f in ROOT.joinpath("almansi").rglob("__pycache__/*"):
        if f.suffix in (".nbi", ".nbc"):
            f.unlink()
            n += 1
    return n


def one_process(case: pathlib.Path, out: pathlib.Path) -> tuple[float, ...]:
    """Wall seconds of the process, its import, its first step (setup included), a
    whole run of the case through ``run`` (output and plots' code paths), and the CPU
    seconds of the process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", PROBE, str(case), str(out)], cwd=ROOT,
                       capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    imp, first, body = map(float, r.stdout.split()[-3:])
    return wall, imp, first, body, cpu


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep-cache", action="store_true")
    harness.add_common(ap)
    a = ap.parse_args(argv)
    harness.apply_quick(a)
    harness.record_output("bench_jit", a)
    removed = 0 if a.keep_cache else clear_cache()
    with tempfile.TemporaryDirectory() as tmp:
        case = pathlib.Path(tmp) / "case.toml"
        case.write_text(CASE)
        cold = one_process(case, pathlib.Path(tmp) / "run1")
        warm = [one_process(case, pathlib.Path(tmp) / f"run{k}") for k in range(2, 5)]
    warm.sort()
    w = warm[1]
    print(f"numba cache files removed first: {removed}")
    for label, r in ((f"first run (cache {'as found' if a.keep_cache else 'empty'})", cold),
                     ("cached (median of 3)", w)):
        print(f"{label}: process {r[0]:.2f} s; import {r[1]:.2f} s, case to first step done "
              f"{r[2]:.2f} s (start {r[1] + r[2]:.2f} s), whole run {r[3]:.2f} s; "
              f"CPU {r[4]:.2f} s")


if __name__ == "__main__":
    main()
