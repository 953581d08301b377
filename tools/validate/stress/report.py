"""docs/stability.md from the stored records docs/data/stress_*.json: a summary table,
then one section per test (its command, criterion, table of rows and the messages of the
runs that stopped); everything from the notes marker on is kept as written."""
from __future__ import annotations

import json
import math
import pathlib

from almansi.validation import criteria
from tools.validate.stress.common import COMMAND, DATA, DT_DEFAULT, TESTS, record_path

#: the command prefix of records made before the tools were a package, and what runs now
LEGACY_COMMAND = "python tools/stress.py"

TITLES = {"ca": "Large capillary numbers", "re": "Large Reynolds numbers",
          "dt": "Large first steps, adaptive and fixed", "gap": "Close approaches",
          "long": "Long tank-treading run", "perturb": "Perturbed initial mesh"}

#: what a title adds for a test shown with tagged records beside it
TAG_TITLES = {("ca", ""): ", default settings at paper resolution",
              ("ca", "nodes64"): ", default settings at 64 surface nodes",
              ("ca", "curved_equilibrated"): ", curved surfaces (`mesh.curved_surfaces`) "
                                             "with the default start at paper resolution",
              ("ca", "startup2"): ", refined start-up (`mesh.startup_refine = 2`) from "
                                  "a circle, the defaults of 2026-12-16",
              ("ca", "startup2_tol4"): ", refined start-up and `time.tol = 1e-4` from a "
                                       "circle, the defaults of 2026-12-16"}

#: per test: the table columns (heading, key, format)
COLUMNS = {
    "ca": [("Ca", "Ca", "g"), ("outcome", "outcome", ""), ("t", "final_time", ".4g"),
           ("D", "D", ".4f"), ("phi (deg)", "phi", ".2f"), ("D range (rel.)", "D_range_rel", ".1e"),
           ("period of D", "period", ".3g"), ("max area error", "max_area_error", ".1e"),
           ("steps", "steps", ""), ("rejected", "rejected", ""), ("remeshes", "remeshes", ""),
           ("wall (s)", "wall_seconds", ".0f"), ("ok", "ok", "")],
    "re": [("Re", "Re", "g"), ("trace", "stress_trace", ""), ("outcome", "outcome", ""),
           ("t", "final_time", ".4g"), ("D", "D", ".4f"), ("phi (deg)", "phi", ".2f"),
           ("D range (rel.)", "D_range_rel", ".1e"), ("D_inf", "D_inf", ".4f"),
           ("tau_D", "tau_D", ".3g"), ("residual range (rel.)", "residual_range", ".1e"),
           ("steps", "steps", ""), ("rejected", "rejected", ""), ("remeshes", "remeshes", ""),
           ("wall (s)", "wall_seconds", ".0f"), ("ok", "ok", "")],
    "dt": [("first dt", "dt", "g"), ("adaptive", "adaptive", ""), ("status", "status", ""),
           ("t", "final_time", ".4g"), ("D", "D", ".5f"), ("vs reference", "D_rel_diff", ".2%"),
           ("steps", "steps", ""), ("rejected", "rejected", ""),
           ("wall (s)", "wall_seconds", ".0f"), ("ok", "ok", "")],
    "gap": [("configuration", "config", ""), ("trace", "stress_trace", ""),
            ("status", "status", ""),
            ("t", "final_time", ".4g"), ("t_end", "t_end", "g"),
            ("initial gap (d)", "initial_gap", ".4f"), ("thinnest gap (d)", "thinnest_gap", ".4f"),
            ("at t", "thinnest_at", ".3g"), ("in the shapes (d)", "shapes_thinnest_gap", ".4f"),
            ("gap at stop (d)", "gap_at_stop", ".4f"),
            ("fewest triangles across", "fewest_triangles_across", ""),
            ("gap / element size", "gap_over_element_size", ".2f"),
            ("overlap", "overlap", ""), ("steps", "steps", ""), ("remeshes", "remeshes", ""),
            ("wall (s)", "wall_seconds", ".0f"), ("stored", "stored", ""), ("ok", "ok", "")],
    "long": [("status", "status", ""), ("t", "final_time", ".4g"), ("D", "D", ".5f"),
             ("phi (deg)", "phi", ".3f"), ("D drift", "D_drift", ".3%"),
             ("area drift", "area_drift", ".3%"), ("D range (rel.)", "D_range_rel", ".2%"),
             ("max area error", "max_area_error", ".1e"), ("steps", "steps", ""),
             ("remeshes", "remeshes", ""), ("wall (s)", "wall_seconds", ".0f"),
             ("ok", "ok", "")],
    "perturb": [("largest shift / shortest edge", "fraction", "g"),
                ("vertices moved", "moved_vertices", ""), ("status", "status", ""),
                ("min angle (deg)", "min_angle", ".1f"),
                ("min radius ratio", "min_radius_ratio", ".3f"), ("D", "D", ".5f"),
                ("phi (deg)", "phi", ".3f"), ("D change", "D_rel_diff", ".3%"),
                ("phi change", "phi_rel_diff", ".3%"), ("steps", "steps", ""),
                ("remeshes", "remeshes", ""), ("first remesh at t", "first_remesh", ".3g"),
                ("wall (s)", "wall_seconds", ".0f")],
}


def cell(v, fmt: str) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if fmt and isinstance(v, (int, float)):
        return format(v, fmt)
    return str(v).replace("|", "/") or "-"


def table(rows: list, columns) -> list[str]:
    lines = ["| " + " | ".join(h for h, _, _ in columns) + " |",
             "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(cell(r.get(k), f) for _, k, f in columns) + " |")
    return lines


def section(rec: dict) -> list[str]:
    m = rec["mesh"]
    lines = [f"## {rec['test']}: {TITLES[rec['test']]}"
             + TAG_TITLES.get((rec["test"], rec.get("tag", "")), ""), "",
             f"`{command(rec)}` ({rec['nodes']} surface nodes, far size "
             f"{m['far_size']:g}, grading {m['grading']:g}"
             + (f"; t_end {rec['t_end']:g}" if "t_end" in rec else "")
             + (f"; {rec['stress_trace']} stress trace" if "stress_trace" in rec else "")
             + f"; almansi {rec['almansi_version']}, {rec['date']}): "
             f"**{'PASS' if rec['passed'] else 'FAIL'}**", ""]
    if rec["quick"]:
        lines += ["*Run with --quick (shortened end times): a check of the test, not a "
                  "result.*", ""]
    lines += [f"Criterion: {rec['criterion']}.", ""] + table(rec["rows"], COLUMNS[rec["test"]])
    stopped = [r for r in rec["rows"] if r.get("message")]
    if stopped:
        lines += ["", "Messages of the runs that stopped:", ""]
        for r in stopped:
            what = {"ca": lambda r: f"Ca = {r['Ca']:g}",
                    "re": lambda r: f"Re = {r['Re']:g}, {r['stress_trace']} trace",
                    "dt": lambda r: f"dt = {r['dt']:g}, "
                                    f"{'adaptive' if r['adaptive'] else 'fixed'}",
                    "gap": lambda r: f"{r['config']}, "
                                     f"{r.get('stress_trace', 'transported')} trace",
                    "long": lambda r: "long run",
                    "perturb": lambda r: f"shift {r['fraction']:g}"}[rec["test"]](r)
            lines.append(f"- {what}: {r['message']}")
    if rec["test"] == "ca":
        lines += ["", f"Largest Ca with a steady state: {rec['largest_steady_ca']}."]
    if rec["test"] == "gap" and "passed_with_default_trace" in rec:
        lines += ["", "With the transported trace alone (the default then): "
                  f"**{'PASS' if rec['passed_with_default_trace'] else 'FAIL'}**."]
    if any(r.get("stored") for r in rec["rows"]):
        lines += ["", "Rows marked stored were kept from an earlier run of the same "
                  "resolution (`--configs` reran the others)."]
    if rec["test"] == "dt":
        lines += ["", f"Reference: D = {rec['D_ref']:.5f} (first dt = {DT_DEFAULT:g}, "
                  "adaptive)."]
    return lines + [""]


#: docs/stability.md keeps everything from this line on when it is rewritten
NOTES = "<!-- notes: kept by python -m tools.validate.stress report -->"
LEGACY_NOTES = "<!-- notes: kept by tools/stress.py report -->"

#: tagged records the report shows beside the untagged ones
REPORTED_TAGS = {"ca": ("nodes64", "curved_equilibrated", "startup2", "startup2_tol4")}


def command(rec: dict) -> str:
    """The command that makes a record, as it runs now."""
    return rec["command"].replace(LEGACY_COMMAND, COMMAND)


def rejudge(rec: dict) -> dict:
    """A stored record judged by the current criterion (the ca rule was restated after
    some records were made; the rows hold all it needs)."""
    if rec["test"] == "ca" and not rec["quick"]:
        rec["passed"], rec["largest_steady_ca"] = criteria.ca_verdict(rec["rows"])
        rec["criterion"] = criteria.CA_CRITERION.format(w=criteria.STEADY_WINDOW,
                                                        tol=criteria.STEADY_TOL)
    return rec


def records(data: pathlib.Path = DATA) -> list[dict]:
    """The stored records the page shows, in the order of the tests."""
    return [rejudge(json.loads(f.read_text())) for name in TESTS
            for tag in ("",) + REPORTED_TAGS.get(name, ())
            if (f := record_path(name, tag, data)).exists()]


def render(old: str, data: pathlib.Path = DATA) -> str:
    """The text of docs/stability.md from the records in ``data``, keeping the notes of
    the page's ``old`` text."""
    recs = records(data)
    lines = ["# Numerical stability: stress tests", "",
             f"Written by `{COMMAND} report --write` from docs/data/stress_*.json; "
             "what each test measures and its criterion are in the docstring of "
             "tools/validate/stress/__init__.py (the verdicts: almansi.validation.criteria). A run is "
             "*clean* when none of its outputs holds a NaN or inf "
             "and it either completed or stopped with a SolverFailure (summary status "
             "\"failed\", a message, last_good_state.npz); *steady* when D varied by less "
             f"than {criteria.STEADY_TOL:g} of its mean over the last "
             f"{criteria.STEADY_WINDOW:g} time units.", ""]
    if recs:
        lines += ["| test | command | result |", "|---|---|---|"]
        lines += [f"| {r['test']} | `{command(r)}` | {'PASS' if r['passed'] else 'FAIL'}"
                  + ("" if r.get("passed_with_default_trace", r["passed"]) == r["passed"]
                     else " (with the constrained trace where the default fails; "
                          "the default alone: FAIL)") + " |"
                  for r in recs]
        lines += [""]
    else:
        lines += ["No stored results yet.", ""]
    for r in recs:
        lines += section(r)
    # what a person wrote below the notes marker is kept across regenerations
    notes = ""
    for marker in (NOTES, LEGACY_NOTES):
        if marker in old:
            notes = NOTES + old[old.index(marker) + len(marker):]
            break
    return "\n".join(lines).rstrip("\n") + "\n" + ("\n" + notes if notes else "")
