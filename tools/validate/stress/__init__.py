"""Numerical-stability stress tests: cases pushed towards the limits of the method, each
judged only on how it ends -- steady (or periodic), or stopped with a clear message --
never with a NaN written as a result.

Each test is a subcommand; it prints PASS or FAIL with its figures and stores them in
``docs/data/stress_<name>.json`` with ``--write``; ``report`` regenerates docs/stability.md
from whatever is stored (keeping what follows its notes marker; with ``--write`` only:
without it, it prints whether the page is up to date), ``all`` runs every test and, with
``--write``, the report.  Run from the repository root.

    python -m tools.validate.stress ca       [--nodes 64]   # Ca = 0.02 ... 1.0 to t = 30
    python -m tools.validate.stress re       [--nodes 64]   # Re = 50, 100 to t = 30
    python -m tools.validate.stress dt       [--nodes 64]   # first step 1x, 3x, 10x; adaptive or not
    python -m tools.validate.stress gap      [--nodes 64]   # a particle at a wall, two driven together
    python -m tools.validate.stress long     [--nodes 64]   # 200 shear times of tank-treading
    python -m tools.validate.stress perturb  [--nodes 64]   # randomly moved interior mesh vertices
    python -m tools.validate.stress all      [--nodes 64]
    python -m tools.validate.stress report

``--set KEY=VALUE`` (repeatable, as for ``python -m almansi``) changes every case of a
test, e.g. ``--set mesh.surface_max_turn=10``; with it ``--tag NAME`` is required.  A
tagged record goes to ``docs/data/stress_<test>_<NAME>.json``, beside the untagged one
that the report shows (``--tag`` alone: the default settings, e.g. at another
``--nodes``).

``--wall-cap SECONDS`` stops each run after that much wall-clock time (the row says
so; a stopped run is clean but not completed, so the tests that ask for completion fail
on it); ``--from-runs`` judges the run directories already in ``--workdir`` instead of
running them (figures from kept runs, also from ones stopped from outside: those count
as stopped at their last output).

``--nodes N`` sets the surface nodes of each particle, the element sizes scaled with it as
in almansi.validation.paper.mesh_keys; ``--workdir DIR`` keeps the run directories
(default: a new temporary folder); ``--quick`` shortens every end time and, unless ``--nodes`` is given,
runs at 32 surface nodes, to check that a test runs end to end in a minute or two (its
figures are then no result; it cannot be combined with ``--write``).

Unless a test says otherwise: one particle of diameter d = 1 at (8, 4), H = 8, L = 16,
Re = 0.125, Ca = 0.2, walls started from rest, adaptive BDF2 with the default tolerances.

How a run ended, as every criterion uses it (almansi.validation.criteria):

* clean: no NaN or inf in ``timeseries.csv``, the shape files or the particle figures of
  ``summary.json``, and the run either completed or stopped with a SolverFailure: summary
  status "failed", a message, and ``last_good_state.npz`` saved (an exception of any
  other kind is a crash);
* steady: completed, and D varied by less than 1e-3 of its mean over the last 5 time
  units;
* periodic: completed, not steady, and the second half of the run holds at least three
  maxima of D whose values agree within 1% of D and whose spacings agree within 10%.

The tests, what each measures and its criterion:

``ca``
    Ca = 0.02, 0.1, 0.2, 0.3, 0.5, 0.65, 0.8, 1.0, each to t = 30: outcome, D, phi, the
    D range over the last 5 time units.  Reports the largest Ca that is steady and what
    the larger ones do.  PASS: every run clean (none writes a NaN), at least one Ca
    steady, and every Ca up to the largest steady one steady; beyond it a run may end
    in any clean way (completed unsteady, or stopped with a SolverFailure and its
    message).  ``--workers N`` runs N of the cases at a time.
``re``
    Re = 50 and 100 at Ca = 0.2, starting in the developed shear flow, to t = 100.  The
    channel flow settles by viscous diffusion with a time constant of 1.5-1.8 Re
    (docs/notes/2026-12-16-re50-relaxation.md), so D is fitted over t >= 30 with
    D_inf + A exp(-(t - 30) / tau) and the test judges what is left.  PASS: every run
    clean and completed, and that residual varies by less than 1% of D_inf over every
    5 time units (almansi.validation.criteria.re_verdict).  ``--workers 2`` runs both
    at once.  (Records made before 2026-12-25 ran to t = 30 under a steady-or-periodic
    criterion; those made while the transported trace of the stress was the default
    ran it first and ``solver.stress_trace = "constrained"`` where it failed; their
    rows say which.)
``dt``
    First step time.dt = 0.01, 0.03, 0.1 (1x, 3x, 10x the default), adaptive on and off,
    to t = 10: the steady D (its mean over the last 6 time units, about half a
    tank-treading period, over which a slow residual oscillation of D averages out),
    steps, rejected steps.  PASS: every run clean; every adaptive run completes with D
    within 0.5% of the 0.01 adaptive run's; every fixed-step run either does so too or
    stops with a SolverFailure.
``gap``
    Close approaches, Ca = 0.2, both starting at a gap of 0.015 d: ``pair``, two
    particles side by side on the centre line (centres (7.4925, 4) and (8.5075, 4)), which
    the shear turns as a doublet into its compressional quadrant, to t = 5; ``wall``, one
    particle 0.015 d above the bottom wall of a channel H = 2, L = 8, to t = 2.  (Two
    particles that the shear drives onto each other from afar keep a much wider gap --
    about 0.18 d for a height offset of 0.3 d -- and a particle at the wall of the H = 8
    channel passes the wall's mesh vertices at 3.7 d per time unit, which makes the
    run remesh every other step: hence these two.)  On the first mesh and after every
    step: the thinnest gap (almansi.geometry.gaps.thinnest_gaps; the surface polygons of the first
    mesh start somewhat thinner than asked, 0.0143 d at 64 nodes, since they keep the
    circle's area), whether the surfaces overlap each other or cross a wall, and, while
    the gap is below 0.1 d, the number of triangles that the shortest line across it
    crosses (the measure of tests/test_gaps.py) and the gap over the largest of their
    sizes.  PASS, for each configuration: the gap comes down to 0.02 d
    or less; no overlap; the run is clean and either completes with at least 4
    triangles across the gap at every step, or stops with the mesh.min_gap message and
    its last good state saved.  (Records made while the transported trace was the
    default ran it first and the constrained trace where it failed, and say whether the
    transported trace alone passed.)  ``--configs wall`` reruns one
    configuration and keeps the stored rows of the other.
``long``
    Ca = 0.2 to t = 200 (tank-treading): over the last 150 time units, the drift of D
    (difference of its means over the first and the last 10 time units of that window,
    relative to D) and of the area (the same for the area error, relative to the initial
    area).  PASS: completed, clean, both drifts below 0.1%.
``perturb``
    Every interior vertex of the initial mesh moved to a random point within 10% of its
    shortest edge (seed 0; particle surface, wall and periodic-side vertices kept:
    almansi.geometry.meshgen.perturb_interior), to t = 10, against the same case on the mesh as
    made.  The run is driven through Simulation(case, problem), which takes the
    perturbed mesh in place of the case's own, one output interval at a time as
    almansi.simulation.engine.run would.  PASS: both complete with finite figures; D and phi
    (means over the last 6 time units) differ by less than 0.5%.
"""
