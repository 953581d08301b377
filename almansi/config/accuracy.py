"""An accuracy request (``[run] accuracy``): the settings chosen from almansi's model of its
own error, and the accuracy a run estimates it reached.

The model, for the relative error of a particle's steady D and of its inclination phi
(phi relative to 90 degrees, as the steady stop measures it), both taken as the mean over
the last ``WINDOW`` time units of steady tank-treading::

    err = SAFETY * (c(Ca) * n**-p(Ca)  +  c_t(Ca) * tol)     a priori
        + change + K_S * range                                a posteriori

``n`` is ``mesh.surface_nodes`` (the element sizes following it as
:func:`almansi.validation.paper.mesh_keys` scales them: ``far_size`` 0.25 x 150 / n, at
most 0.5, ``grading`` 0.2), ``tol`` is ``time.tol``.  ``change`` is how much the window
means of D and phi moved over the last quarter window when the run ended, ``range`` their
range over the window: the lasting oscillation of D (the solid's memory error,
docs/notes/2026-12-16-memory-error.md) leaves a share ``K_S`` of its range in a window
mean.  ``c`` and ``p`` are fitted at each Ca of :data:`CA_FIT` (p by least squares on
log error, kept within [1, 2]: the lasting oscillation falls at second order, and a
steeper fit over a few noisy points would promise too much on finer meshes; c then the
smallest that bounds every point at that Ca); between them log err is interpolated
linearly in log Ca, beyond them the nearest is used.  ``c_t`` (:data:`C_T`, per Ca,
interpolated linearly in log Ca) is the largest shift of the means that another
tolerance makes against tol = 1e-3 on the same mesh and start, over tol + 1e-3: 0.025
at Ca = 0.2, where the step barely moves the steady state, 0.14-0.2 at Ca = 0.05 and
0.5.
The constants are fitted by ``python -m tools.studies.accuracy_model --fit`` on one
particle at Re = 0.125, H/d = 8, L/d = 16, Ca = 0.05, 0.2 and 0.5, 32-100 surface nodes
and tol 3e-4-1e-2, against the converged values of docs/data/ca_sweep_precise.csv, with
both starts: unstressed circles with the walls started from rest
(docs/data/accuracy_runs.json) and the tank-treading start that a request with steady
walls gets (docs/data/accuracy_runs_tt.json).  The mesh and time terms and the typical
range bound both; ``K_S`` is calibrated on the stops replayed on the circle runs (see
tools/studies/accuracy_model.py).  The fit and its residuals are in
docs/data/accuracy_model.json (tests/test_accuracy.py keeps the constants below equal
to it).  ``SAFETY`` is the largest ratio of measured to fitted
error over the fit's points (at least 1), so that the a priori part bounds every one of
them.

A request ``a`` is met by spending its parts so (:func:`choose`)::

    SAFETY * mesh term <= 0.6 a     the fewest surface nodes (a multiple of 4, 32-400)
    SAFETY * time term <= 0.1 a     the loosest time.tol (two figures, 1e-4 to 1e-3)
    change             <= 0.1 a     time.steady_tol, with time.steady_measure = "mean"
    K_S * range        <= 0.2 a     a tighter time.tol, then more nodes

The range is modelled for that, ``range = exp(R_LOG) n^R_N tol^R_TOL`` (least squares on
log range over the fit's runs: a typical range, 0.2-4% at 100-32 nodes; a loose
tolerance makes the lasting oscillation larger, 2% at 48-64 nodes and tol 1e-2 against
0.4% at 1e-3, though it barely moves the mean); the run measures its own.  No tolerance
looser than 1e-3 is chosen: at 1e-2 the oscillation is 2-5x larger and the early window
means drift (Ca = 0.05, 32 nodes: the mean stopped at t = 10.5 was 1.6e-3 off the mean
at t = 20, 5x its change at the stop), for 15% fewer steps.  Fewer than 32 nodes are never chosen: at Ca = 0.5, 24 nodes were both worse
and 4x dearer than 48 (docs/data/accuracy_runs_sample01.json).  With several particles
the largest mesh term of their capillary numbers counts.  Outside the fit's conditions (another Re,
confinement, several particles, more than 100 nodes, a refined start-up) the estimate is
an extrapolation, and summary.json says so (``how.extrapolated``).

The keys a request chooses (:data:`CHOSEN`) are its own: a case that sets one of them to
another value than the request would choose is refused (the message says which and
what), so that a case never silently runs other settings than its accuracy asks for; the
same value is accepted.  With ``run.choose = false`` they are taken as written and the
run only estimates the accuracy they reach; ``case.resolved.toml`` writes that, so that a
run directory resumes with the settings it ran even after the model is refitted.  ``time.t_end``, when unset, becomes ``T_END_CAP``, a cap: the run ends at its
steady state.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from almansi.errors import CaseError

# -------------------------------------------------------------------------- the model
#: Fitted constants (docs/data/accuracy_model.json).
CA_FIT = (0.05, 0.2, 0.5)
LOG_C = (1.6016, -0.5782, -0.3534)
P_FIT = (2.0, 1.6485, 1.6501)
C_T = (0.1971, 0.02477, 0.1362)
SAFETY = 1.0
K_S = 0.02509
R_LOG = 3.9404
R_N = -1.939
R_TOL = 0.2559
#: Window of the steady means (time units): about one period of the lasting oscillation.
WINDOW = 6.5
#: Conditions of the fit: what the estimate is not an extrapolation in.
FIT_CA = (0.05, 0.5)
FIT_NODES = (32, 100)
FIT_TOL = (3e-4, 1e-2)
FIT_CONDITIONS = {"flow.Re": 0.125, "channel.H / diameter": 8.0,
                  "channel.L / diameter": 16.0, "particles": 1}

# -------------------------------------------------------------------------- the choice
MESH_SHARE, TIME_SHARE, STEADY_SHARE = 0.6, 0.1, 0.1
NODES_MIN, NODES_MAX, NODES_STEP = 32, 400, 4
TOL_MIN, TOL_MAX = 1e-4, 1e-3
T_END_CAP = 40.0
#: The paper's element sizes at 150 surface nodes, scaled as mesh_keys does.
PAPER_NODES, PAPER_FAR_SIZE, FAR_SIZE_CAP, GRADING = 150, 0.25, 0.5, 0.2

#: The keys a request chooses, as (section, key).
CHOSEN = (("mesh", "surface_nodes"), ("mesh", "far_size"), ("mesh", "grading"),
          ("time", "tol"), ("time", "steady_tol"), ("time", "steady_window"),
          ("time", "steady_measure"))


#: The keys whose being set (not chosen) a case records (``Case.set_keys``).
OWN = tuple(f"{s}.{k}" for s, k in CHOSEN) + ("time.t_end",)


def keys_set(d: dict) -> tuple[str, ...]:
    """Those of :data:`OWN` that the case table ``d`` sets."""
    out = []
    for dotted in OWN:
        sec, key = dotted.split(".")
        if isinstance(d.get(sec), dict) and key in d[sec]:
            out.append(dotted)
    return tuple(out)


def unset_chosen(d: dict, case) -> dict:
    """Remove from the table ``d`` written from ``case`` the keys of :data:`OWN` that the
    case did not set itself (defaults, or what its request chose), so that overrides of
    it (another Ca, another request) choose them again, and give ``run.choose`` back its
    value in the case (the written case says false); ``d`` is changed in place."""
    if case.run.accuracy is not None:
        d.setdefault("run", {})["choose"] = case.run.choose
    for dotted in OWN:
        if dotted not in case.set_keys:
            sec, key = dotted.split(".")
            if isinstance(d.get(sec), dict):
                d[sec].pop(key, None)
    return d


def mesh_term(nodes: int, ca: float) -> float:
    """The fitted mesh error c(Ca) n^-p(Ca) (without SAFETY)."""
    at_fit = np.array(LOG_C) - np.array(P_FIT) * math.log(nodes)
    return float(np.exp(np.interp(math.log(ca), np.log(CA_FIT), at_fit)))


def range_model(nodes: int, tol: float) -> float:
    """The modelled relative range of D and phi over a window, exp(R_LOG) n^R_N tol^R_TOL."""
    return math.exp(R_LOG) * nodes ** R_N * tol ** R_TOL


def time_term(tol: float, ca: float) -> float:
    """The fitted time-step error c_t(Ca) tol (without SAFETY)."""
    return float(np.interp(math.log(ca), np.log(CA_FIT), C_T)) * tol


@dataclasses.dataclass(frozen=True)
class Choice:
    """The settings a request chooses and the a priori error they are expected to give."""

    accuracy: float
    ca: float                 # the capillary number whose mesh term is largest
    surface_nodes: int
    far_size: float
    grading: float
    tol: float
    steady_tol: float
    steady_window: float

    def values(self) -> dict[tuple[str, str], object]:
        return {("mesh", "surface_nodes"): self.surface_nodes,
                ("mesh", "far_size"): self.far_size, ("mesh", "grading"): self.grading,
                ("time", "tol"): self.tol, ("time", "steady_tol"): self.steady_tol,
                ("time", "steady_window"): self.steady_window,
                ("time", "steady_measure"): "mean"}


def far_size(nodes: int) -> float:
    """The element size far from the particles that goes with ``nodes`` surface nodes
    (0.25 x 150 / nodes, at most 0.5; three figures, rounded down)."""
    size = min(FAR_SIZE_CAP, PAPER_FAR_SIZE * PAPER_NODES / nodes)
    k = math.floor(math.log10(size)) - 2
    return float(f"{math.floor(size / 10.0 ** k + 1e-9)}e{k}")


def choose(accuracy: float, cas) -> Choice:
    """The settings for a relative accuracy ``accuracy`` of the steady D and phi.

    Parameters
    ----------
    accuracy : float
        The request (``run.accuracy``).
    cas : iterable of float
        The capillary numbers of the particles.

    Returns
    -------
    Choice
    """
    cas = list(cas) or [0.2]
    target = MESH_SHARE * accuracy / SAFETY
    nodes = NODES_MIN
    while nodes < NODES_MAX and max(mesh_term(nodes, ca) for ca in cas) > target:
        nodes += NODES_STEP
    c_t = max(time_term(1.0, c) for c in cas)
    tol = round_down(TIME_SHARE * accuracy / (SAFETY * c_t)) if c_t > 0 else TOL_MAX
    tol = min(TOL_MAX, max(TOL_MIN, tol))
    # the lasting oscillation's share: a tighter tolerance, then more nodes
    residual = (1.0 - MESH_SHARE - TIME_SHARE - STEADY_SHARE) * accuracy
    while K_S * range_model(nodes, tol) > residual:
        if R_TOL > 0 and tol > TOL_MIN:
            tol = max(TOL_MIN, round_down(
                (residual / (K_S * range_model(nodes, 1.0))) ** (1.0 / R_TOL)))
            if K_S * range_model(nodes, tol) <= residual * (1 + 1e-9):
                break
        if nodes >= NODES_MAX:
            break
        nodes += NODES_STEP
    ca = max(cas, key=lambda c: mesh_term(nodes, c))
    return Choice(accuracy=accuracy, ca=ca, surface_nodes=nodes, far_size=far_size(nodes),
                  grading=GRADING, tol=tol,
                  steady_tol=round_down(STEADY_SHARE * accuracy), steady_window=WINDOW)


def round_down(x: float) -> float:
    """``x`` (> 0) rounded down to two significant figures."""
    k = math.floor(math.log10(x)) - 1
    return float(f"{math.floor(x / 10.0 ** k * (1 + 1e-12))}e{k}")


def a_priori(nodes: int, tol: float, ca: float) -> dict:
    """The a priori terms at these settings, SAFETY included."""
    m, t = SAFETY * mesh_term(nodes, ca), SAFETY * time_term(tol, ca)
    return {"mesh": m, "time": t, "total": m + t}


# -------------------------------------------------------------------------- the case
def apply_accuracy(d: dict, sections: dict, source: str) -> dict:
    """The sections of a case with the settings its ``run.accuracy`` chooses.

    Parameters
    ----------
    d : dict
        The case table as read (with ``--set`` overrides applied): what the user set.
    sections : dict
        Section name -> built config (``particles`` -> tuple), as
        :func:`almansi.config.toml_io.case_from_dict` makes them.
    source : str
        For messages.

    Returns
    -------
    dict
        ``sections`` with ``mesh`` and ``time`` replaced.

    Raises
    ------
    CaseError
        If the case sets a key the request chooses to another value.
    """
    accuracy = sections["run"].accuracy
    if accuracy is None or not sections["run"].choose:
        return sections
    if not sections["particles"]:
        raise CaseError(f"{source}: run.accuracy: the case has no particles; the accuracy "
                        "is that of their steady D and phi")
    if sections["channel"].wall_motion != "steady":
        raise CaseError(f"{source}: run.accuracy: only with steady wall motion (got "
                        f"{sections['channel'].wall_motion!r}); the accuracy is that of a "
                        "steady state")
    cas = [p.Ca if p.Ca is not None else sections["flow"].Ca for p in sections["particles"]]
    choice = choose(accuracy, cas)
    new = {"mesh": {}, "time": {}}
    for (sec, key), value in choice.values().items():
        table = d.get(sec, {})
        if isinstance(table, dict) and key in table:
            given = getattr(sections[sec], key)
            same = (math.isclose(given, value, rel_tol=1e-12)
                    if isinstance(value, float) and isinstance(given, (int, float))
                    else given == value)
            if not same:
                raise CaseError(
                    f"{source}: {sec}.{key}: set to {given!r}, but run.accuracy = "
                    f"{accuracy:g} chooses {value!r} (almansi/config/accuracy.py); leave "
                    f"{sec}.{key} out, or leave run.accuracy out and choose the settings "
                    "yourself")
        new[sec][key] = value
    time_table = d.get("time", {})
    if not (isinstance(time_table, dict) and "t_end" in time_table):
        new["time"]["t_end"] = T_END_CAP
    out = dict(sections)
    out["mesh"] = dataclasses.replace(sections["mesh"], **new["mesh"])
    out["time"] = dataclasses.replace(sections["time"], **new["time"])
    return out


def chosen_note(case) -> list[str]:
    """Comment lines for ``case.resolved.toml``: what the request chose."""
    if case.run.accuracy is None:
        return []
    keys = ", ".join(f"{s}.{k} = {getattr(getattr(case, s), k)!r}" for s, k in CHOSEN)
    how = "chose" if case.run.choose else "was given"
    return [f"run.accuracy = {case.run.accuracy:g} {how} {keys} (almansi/config/accuracy.py); "
            "choose = false keeps them as written"]


def extrapolation(case) -> list[str]:
    """Why the model is extrapolated for this case (empty when inside the fit)."""
    why = []
    if case.flow.Re != FIT_CONDITIONS["flow.Re"]:
        why.append(f"flow.Re = {case.flow.Re:g} (fitted at 0.125)")
    if len(case.particles) != 1:
        why.append(f"{len(case.particles)} particles (fitted on one)")
    for i, p in enumerate(case.particles):
        ca = case.particle_ca(i)
        if not FIT_CA[0] <= ca <= FIT_CA[1]:
            why.append(f"Ca = {ca:g} outside {FIT_CA[0]:g}-{FIT_CA[1]:g}")
        for name, size in (("H", case.channel.H), ("L", case.channel.L)):
            want = FIT_CONDITIONS[f"channel.{name} / diameter"]
            if not math.isclose(size / p.diameter, want, rel_tol=1e-9):
                why.append(f"channel.{name} / diameter = {size / p.diameter:g} (fitted at "
                           f"{want:g})")
    n = case.mesh.surface_nodes
    if not FIT_NODES[0] <= n <= FIT_NODES[1]:
        why.append(f"{n} surface nodes outside {FIT_NODES[0]}-{FIT_NODES[1]}")
    if not FIT_TOL[0] <= case.time.tol <= FIT_TOL[1]:
        why.append(f"time.tol = {case.time.tol:g} outside {FIT_TOL[0]:g}-{FIT_TOL[1]:g}")
    if case.channel.wall_motion != "steady" or case.channel.initial_flow != "rest":
        why.append("walls not started impulsively from rest with steady motion")
    if case.mesh.startup_refine != 1.0:
        why.append("a refined start-up (the model is fitted without; it lowers the error)")
    return why


def accuracy_summary(case, stats, stopped_steady: bool) -> dict:
    """The ``accuracy`` object of summary.json.

    Parameters
    ----------
    case : Case
        With ``run.accuracy`` set.
    stats : dict or None
        The window statistics of the run's D and phi at its end
        (:func:`almansi.simulation.steady.mean_change`: ``D``, ``phi``, ``change``,
        ``range``, one value per particle), or None when the run is too short for them
        (less than 1.25 windows of output).
    stopped_steady : bool
        Whether the run ended at its steady stop.

    Returns
    -------
    dict
        ``requested``, ``estimated`` (the largest over particles and over D and phi),
        ``reached`` (estimated <= requested and a steady stop), ``settings`` (the keys
        chosen), ``how`` (the model, its terms per particle, where it was fitted and
        whether it is extrapolated here) and ``steady`` (per particle: the window means
        of D and phi with their estimated uncertainty).
    """
    a = case.run.accuracy
    window = case.time.steady_window
    particles, worst = [], 0.0
    for i in range(len(case.particles)):
        ca = case.particle_ca(i)
        prior = a_priori(case.mesh.surface_nodes, case.time.tol, ca)
        if stats is None:
            entry = {"Ca": ca, "a_priori": prior, "D": None, "phi": None,
                     "change": None, "range": None, "uncertainty": None,
                     "estimated": None}
            worst = math.inf
        else:
            change, rng = float(stats["change"][i]), float(stats["range"][i])
            unc = change + K_S * rng
            est = prior["total"] + unc
            worst = max(worst, est)
            entry = {"Ca": ca, "a_priori": prior, "D": float(stats["D"][i]),
                     "phi": float(stats["phi"][i]), "change": change, "range": rng,
                     "uncertainty": unc, "estimated": est}
        particles.append(entry)
    why = extrapolation(case)
    return {
        "requested": a,
        "estimated": None if not math.isfinite(worst) else worst,
        "reached": bool(stopped_steady and math.isfinite(worst) and worst <= a),
        "steady_stop": bool(stopped_steady),
        "settings": {f"{s}.{k}": getattr(getattr(case, s), k) for s, k in CHOSEN}
                    | {"time.t_end": case.time.t_end},
        "how": {
            "model": ("SAFETY (c(Ca) n^-p(Ca) + c_t(Ca) tol) a priori, + change + K_S "
                      "range of the window means (a posteriori); relative, phi relative "
                      "to 90 degrees"),
            "constants": {"CA_FIT": list(CA_FIT), "LOG_C": list(LOG_C),
                          "P_FIT": list(P_FIT), "C_T": list(C_T), "SAFETY": SAFETY,
                          "K_S": K_S, "R_LOG": R_LOG, "R_N": R_N, "R_TOL": R_TOL},
            "window": window,
            "fit": ("tools/studies/accuracy_model.py on docs/data/accuracy_runs.json "
                    "(one particle, Re 0.125, H/d 8, from rest, Ca 0.05-0.5, 32-100 "
                    "surface nodes) against docs/data/ca_sweep_precise.csv"),
            "extrapolated": why,
        },
        "particles": particles,
    }
