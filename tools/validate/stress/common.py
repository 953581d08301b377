"""What the stress tests share: their end times, the base case, running a case with the
test's ``--set`` items, and the stored record of a test."""
from __future__ import annotations

import concurrent.futures
import datetime
import json
import multiprocessing
import pathlib

from almansi import __version__
from almansi.config import Case, apply_overrides
from almansi.validation import paper
from almansi.validation.runs import Outcome, outcome_of, run_table

ROOT = pathlib.Path(__file__).resolve().parents[3]
DATA = ROOT / "docs" / "data"
DOC = ROOT / "docs" / "stability.md"
COMMAND = "python -m tools.validate.stress"

TESTS = ("ca", "re", "dt", "gap", "long", "perturb")

#: the first step of the dt test's reference, and the default time.dt
DT_DEFAULT = 0.01

#: end times and windows of the full tests, and of --quick (a check, not a result)
FULL = dict(ca=30.0, re=100.0, re_fit_from=30.0, dt=10.0, dt_window=6.0, gap_pair=5.0,
            gap_wall=2.0, long=200.0, long_window=150.0, long_mean=10.0, perturb=10.0,
            perturb_window=6.0, steady_window=5.0)
QUICK = dict(ca=4.0, re=2.0, re_fit_from=1.0, dt=2.0, dt_window=0.5, gap_pair=0.2,
             gap_wall=0.1, long=8.0, long_window=6.0, long_mean=1.0, perturb=2.0,
             perturb_window=0.5, steady_window=1.0)
#: the surface nodes of a --quick run unless --nodes says otherwise
QUICK_NODES = 32


def trace_of(a) -> str:
    """The trace of the solid stress the test's runs use: the default, or a ``--set``."""
    return apply_overrides({"solver": {"stress_trace": Case().solver.stress_trace}},
                           [s for s in a.settings if s.startswith("solver.")]
                           )["solver"]["stress_trace"]


def base_case(nodes: int, t_end: float, interval: float = 0.5) -> dict:
    """The single particle of the tests (almansi.validation.paper.scaled_case_table)."""
    return paper.scaled_case_table(nodes, t_end, interval)


def run_case(a, d: dict, out: pathlib.Path, label: str, on_step=None) -> Outcome:
    """Run case table ``d`` with the test's ``--set`` items into ``out``, stopped after
    ``--wall-cap`` seconds if given; with ``--from-runs``, read how the run already in
    ``out`` ended instead."""
    if getattr(a, "from_runs", False):
        return outcome_of(out, label, d["time"]["t_end"])
    return run_table(d, out, label, a.settings, on_step=on_step, source="stress",
                     wall_cap=getattr(a, "wall_cap", None))


def rows_of(row, values, a, first=None) -> list:
    """``[row(v, a) for v in values]``, with ``--workers`` > 1 in that many processes
    (``first``: the order to start them in, longest first, so that the short ones fill
    the pool at the end)."""
    if a.workers <= 1:
        return [row(v, a) for v in values]
    with concurrent.futures.ProcessPoolExecutor(
            min(a.workers, len(values)),
            mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {v: pool.submit(row, v, a) for v in (first or values)}
        return [futures[v].result() for v in values]


def workdir(a, name: str) -> pathlib.Path:
    return pathlib.Path(a.workdir) / name


def record(name: str, a, criterion: str, passed: bool, rows: list, **extra) -> dict:
    """The stored figures of one test."""
    command = f"{COMMAND} {name} --nodes {a.nodes}" + (" --quick" if a.quick else "")
    if name == "gap" and getattr(a, "configs", None):
        command += " --configs " + " ".join(a.configs)
    if getattr(a, "wall_cap", None):
        command += f" --wall-cap {a.wall_cap:g}"
    command += "".join(f" --set {s}" for s in a.settings) + (f" --tag {a.tag}" if a.tag else "")
    mesh = apply_overrides({"mesh": paper.mesh_keys(a.nodes)},
                           [s for s in a.settings if s.startswith("mesh.")])["mesh"]
    return dict(test=name, command=command, nodes=a.nodes, mesh=mesh,
                settings=list(a.settings), tag=a.tag or "", stress_trace=trace_of(a),
                quick=a.quick, almansi_version=__version__,
                date=datetime.date.today().isoformat(), criterion=criterion,
                passed=bool(passed), rows=rows, **extra)


def record_path(test: str, tag: str | None = None, data: pathlib.Path = DATA) -> pathlib.Path:
    """Where the record of ``test`` (made with ``--tag tag``, if any) is stored."""
    return data / (f"stress_{test}" + (f"_{tag}" if tag else "") + ".json")


def save(rec: dict) -> pathlib.Path:
    """Store a test's record in docs/data/."""
    DATA.mkdir(parents=True, exist_ok=True)
    path = record_path(rec["test"], rec.get("tag"))
    path.write_text(json.dumps(rec, indent=1, default=float))
    return path


def verdict(rec: dict) -> str:
    return f"{'PASS' if rec['passed'] else 'FAIL'} {rec['test']}: {rec['criterion']}"


def show(row: dict, keys) -> None:
    """One line of a test's figures."""
    def fmt(v):
        return f"{v:.6g}" if isinstance(v, float) else str(v)
    print("  " + ", ".join(f"{k} {fmt(row[k])}" for k in keys if k in row), flush=True)
