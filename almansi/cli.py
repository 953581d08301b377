"""Command line: ``python -m almansi PATH [options]`` runs one case.

Exit status: 0 success, 2 invalid case or unusable run directory (one line on stderr,
nothing written), 3 solver failure, 130 interrupted.
"""
from __future__ import annotations

import argparse
import pathlib
import sys

from . import __version__
from .case import CaseError, case_to_toml, load_case
from .rundir import RunDirectory

EXAMPLE = """\
example:
  python -m almansi cases/single --set flow.Re=0.5 --set particles.0.diameter=1.2
  python -m almansi cases/single/case.toml --dry-run
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m almansi``.

    Returns
    -------
    argparse.ArgumentParser
    """
    parser = argparse.ArgumentParser(
        prog="almansi",
        description="Run an almansi case: soft elastic particles in a periodic shear channel.",
        epilog=EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("path", metavar="PATH",
                        help="case.toml file, or a directory holding one")
    parser.add_argument("--out", metavar="DIR",
                        help="run directory (default: output.directory of the case, "
                             "relative to the case file's folder)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="SECTION.KEY=VALUE",
                        help="override a case value (TOML syntax, e.g. flow.Re=0.5); repeatable")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the resolved case as TOML and exit without running")
    parser.add_argument("--force", action="store_true",
                        help="reuse a non-empty run directory, replacing earlier outputs")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.add_argument("--version", action="version", version=f"almansi {__version__}")
    return parser


def _fail(message: str, status: int) -> int:
    print(f"almansi: error: {' '.join(str(message).splitlines())}", file=sys.stderr)
    return status


def _is_solver_failure(exc: BaseException) -> bool:
    return any(cls.__name__ == "SolverFailure" for cls in type(exc).__mro__)


def main(argv=None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status.
    """
    args = build_parser().parse_args(argv)
    try:
        case = load_case(args.path, overrides=args.overrides)
    except CaseError as exc:
        return _fail(exc, 2)
    if args.dry_run:
        sys.stdout.write(case_to_toml(case))
        return 0

    out = pathlib.Path(args.out) if args.out else case.output_path()
    try:
        rundir = RunDirectory.create(out, force=args.force)
    except CaseError as exc:
        return _fail(exc, 2)

    try:
        from .simulation import run
    except ImportError as exc:
        rundir.discard()
        return _fail(f"the solver cannot be loaded: {exc}", 1)
    try:
        run(case, rundir, quiet=args.quiet)
    except KeyboardInterrupt:
        print(f"almansi: interrupted; partial results in {rundir.path}", file=sys.stderr)
        return 130
    except CaseError as exc:
        return _fail(exc, 2)
    except Exception as exc:
        if _is_solver_failure(exc):
            return _fail(f"solver failure: {exc} (partial results in {rundir.path})", 3)
        raise
    print(f"almansi: run directory {rundir.path}")
    return 0
