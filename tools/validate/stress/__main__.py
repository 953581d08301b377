"""The command line of the stress tests (the tests and options: ``tools.validate.stress``)."""
from __future__ import annotations

import argparse
import re
import sys
import tempfile

import tools.validate.stress as package
from tools.validate.docs import update_page
from tools.validate.stress import ca, dt, gap, long, perturb, report, reynolds
from tools.validate.stress.common import DOC, FULL, QUICK, QUICK_NODES, TESTS, save, verdict

RUNNERS = {"ca": ca.check, "re": reynolds.check, "dt": dt.check, "gap": gap.check,
           "long": long.check, "perturb": perturb.check}


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m tools.validate.stress",
                                 description=package.__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("test", choices=TESTS + ("all", "report"))
    ap.add_argument("--nodes", type=int, default=None,
                    help=f"surface nodes per particle (default 64; {QUICK_NODES} with --quick)")
    ap.add_argument("--workdir", default=None, help="where the runs go (default: a temp dir)")
    ap.add_argument("--quick", action="store_true",
                    help="shortened end times: checks a test end to end, gives no result")
    ap.add_argument("--write", action="store_true",
                    help="store the record in docs/data/ and regenerate docs/stability.md")
    ap.add_argument("--configs", nargs="+", choices=("pair", "wall"), default=None,
                    help="gap: rerun these configurations only (the others' rows are kept "
                         "from the stored record of the same --nodes)")
    ap.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                    help="change every case of the test (needs --tag)")
    ap.add_argument("--tag", default=None, help="name of the record made with --set")
    ap.add_argument("--wall-cap", type=float, default=None, metavar="SECONDS",
                    help="stop each run after this many wall-clock seconds (it counts as "
                         "not completed; its checkpoint is kept)")
    ap.add_argument("--from-runs", action="store_true",
                    help="judge the runs already in --workdir instead of running them "
                         "(the test's figures from kept run directories, also ones "
                         "stopped from outside)")
    ap.add_argument("--workers", type=int, default=1,
                    help="ca, re: run this many cases at a time (one process each)")
    return ap


def main(argv=None) -> int:
    ap = parser()
    a = ap.parse_args(argv)
    if a.settings and not a.tag:
        ap.error("--set needs --tag NAME (the record goes to stress_<test>_<NAME>.json)")
    if a.tag and not re.fullmatch(r"[A-Za-z0-9_.-]+", a.tag):
        ap.error(f"--tag {a.tag!r}: letters, digits, '_', '.', '-' only")
    if a.quick and a.write:
        ap.error("--quick checks that a test runs; its figures are no result to --write")
    if a.test == "report":
        return 0 if update_page(DOC, report.render, a.write) else 1
    a.nodes = a.nodes or (QUICK_NODES if a.quick else 64)
    a.times = QUICK if a.quick else FULL
    if a.from_runs and a.workdir is None:
        ap.error("--from-runs reads the runs of --workdir DIR")
    if a.workdir is None:
        a.workdir = tempfile.mkdtemp(prefix="almansi_stress_")
    print(f"runs in {a.workdir}", flush=True)
    passed = True
    for name in (TESTS if a.test == "all" else (a.test,)):
        print(f"{name}:", flush=True)
        rec = RUNNERS[name](a)
        print(verdict(rec))
        if a.write:
            print(f"  stored in {save(rec)}")
        passed &= rec["passed"]
    if a.write:
        update_page(DOC, report.render, True)
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
