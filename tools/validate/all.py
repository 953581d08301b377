"""Rerun the whole validation: validate_single, validate_multi (every part), the stress
tests (every test), the steady rheology and the oscillatory moduli, then regenerate their tables in docs/ from
docs/data/.

    python -m tools.validate.all [--quick] [--write]     # run everything (hours; --quick: minutes)
    python -m tools.validate.all --report [--write]      # only regenerate the tables

Each step runs as its own process (``python -m tools.validate.<script>``), so a failure
of one does not stop the others; the exit status is 1 when any step failed or any
stress test did not pass.  Without ``--write`` nothing under docs/ changes: ``--report``
then prints whether docs/validation.md and docs/stability.md are what docs/data/ gives.
"""
from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]

#: (script, its arguments to run everything, its arguments to regenerate its tables)
STEPS = (("tools.validate.validate_single", [], ["--report"]),
         ("tools.validate.validate_multi", ["all"], ["report"]),
         ("tools.validate.stress", ["all"], ["report"]),
         ("tools.validate.rheology", ["--workers", "2"], ["--report"]),
         ("tools.validate.oscillatory", [], ["--report"]))


def commands(report: bool, quick: bool, write: bool) -> list[list[str]]:
    """The command lines of the steps."""
    out = []
    for module, run_args, report_args in STEPS:
        args = list(report_args if report else run_args)
        args += (["--quick"] if quick and not report else []) + (["--write"] if write else [])
        out.append([sys.executable, "-m", module] + args)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.validate.all", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--report", action="store_true",
                    help="only regenerate the tables from docs/data/ (seconds)")
    ap.add_argument("--quick", action="store_true", help="every step in its --quick form")
    ap.add_argument("--write", action="store_true",
                    help="store the records in docs/data/ and regenerate the tables in docs/")
    a = ap.parse_args(argv)
    if a.quick and a.write:
        ap.error("--quick checks that the scripts run; their figures are no result to --write")
    failed = []
    for cmd in commands(a.report, a.quick, a.write):
        print("$ " + " ".join(["python"] + cmd[1:]), flush=True)
        if subprocess.run(cmd, cwd=ROOT).returncode != 0:
            failed.append(cmd[2])
    if failed:
        print("not passed or not up to date: " + ", ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
