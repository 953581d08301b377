"""The case: frozen dataclasses holding every key of a case file, its default and its rule.

A case file has the sections ``[run]`` (an accuracy request,
:mod:`almansi.config.accuracy`), ``[flow]``, ``[channel]``, ``[[particles]]`` (or
``[suspension]``), ``[mesh]``, ``[time]``, ``[output]``, ``[solver]``, ``[machine]``,
``[experimental]`` and ``[start]`` (a run that starts from another run's state).  Every
key is optional except a particle's ``center``; the defaults are the dataclass field
defaults below and nowhere else.  Each field's metadata holds its
rule (bounds, the kind of named choice of :mod:`almansi.config.registry`) and a one-line
``help``, from which ``docs/case-reference.md`` is generated
(:mod:`almansi.config.reference`).

The channel is periodic in x with period ``channel.L`` (x in [0, L)); its walls lie at
y = 0 and y = H and move at -H/2 and +H/2 times the shear rate of ``channel.wall_motion``
(:mod:`almansi.config.motion`; steady: ``wall_speed``).

:func:`check_case` holds the checks that involve several keys (time step against end
time, particles against walls and each other, the particle-free channel); reading,
typing and per-key rules are in :mod:`almansi.config.toml_io`.
"""
from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass, field

from almansi.errors import CaseError

#: File name looked for when a case path is a directory.
CASE_FILE = "case.toml"

#: Largest capillary number a case may ask for, and why.
CA_MAX = 2.0
CA_REASON = ("the stress tests reach steady states up to Ca = 1 at paper resolution and "
             "complete Ca = 1.5 at 64 surface nodes; Ca = 2 stops at t = 0.24 "
             "(docs/stability.md)")
#: Tightest and loosest ``run.accuracy``, and why.
ACCURACY_MIN = 1e-4
ACCURACY_MAX = 0.1
ACCURACY_REASON = ("the error model is fitted against converged values that are themselves "
                   "good to about 1e-4 (almansi/config/accuracy.py)")
#: Most surface nodes a particle may have (also with the start-up refinement), and why.
SURFACE_NODES_MAX = 4000
SURFACE_NODES_REASON = ("4000 nodes already mesh a unit particle into about 126,000 "
                        "triangles (the paper's resolution is 150 nodes); far more stalls "
                        "in meshing and in the linear solves")


def _rule(help: str, ge=None, gt=None, le=None, choice=None, nonempty=False, reason=None):
    """Field metadata: the one-line meaning of a key and its allowed values.

    ``choice`` names a kind of :data:`almansi.config.registry.CHOICES`; ``reason`` says
    why the upper bound ``le`` is there (it is part of the error message).
    """
    return {"help": help, "ge": ge, "gt": gt, "le": le, "choice": choice,
            "nonempty": nonempty, "reason": reason}


@dataclass(frozen=True)
class FlowConfig:
    """``[flow]``: the dimensionless numbers of the flow and the solid's law."""

    Re: float = field(default=0.125, metadata=_rule(
        "Reynolds number rho gamma d^2 / mu (0: Stokes flow, no inertia terms).", ge=0.0))
    Ca: float = field(default=0.2, metadata=_rule(
        "Capillary number mu gamma / eta_s of every particle without its own Ca.",
        gt=0.0, le=CA_MAX, reason=CA_REASON))
    law: str = field(default="almansi", metadata=_rule(
        "Constitutive law of the solid.", choice="constitutive law"))
    viscosity_ratio: float = field(default=0.0, metadata=_rule(
        "Viscosity of the solid over the fluid's: the particle's stress is -p I + tau_s + "
        "viscosity_ratio (grad v + grad v^T), a Kelvin-Voigt solid (0: purely elastic, "
        "the paper's particle). Set it for particles that dissipate inside (cells, "
        "capsules with a viscous interior, gels); the stresslet and the suspension "
        "stress include the solid's viscous stress.", ge=0.0))


@dataclass(frozen=True)
class ChannelConfig:
    """``[channel]``: the periodic channel and how its walls move."""

    H: float = field(default=8.0, metadata=_rule(
        "Channel height: the walls lie at y = 0 and y = H.", gt=0.0))
    L: float = field(default=16.0, metadata=_rule("Period of the channel in x.", gt=0.0))
    wall_speed: float = field(default=1.0, metadata=_rule(
        "Wall shear rate of steady and stop motion: the walls move at -wall_speed H/2 and "
        "+wall_speed H/2 (not with oscillatory motion)."))
    wall_motion: str = field(default="steady", metadata=_rule(
        "steady: the walls shear at wall_speed for ever; stop: they stop impulsively at "
        "stop_time (a stop_time alone means stop); oscillatory: the shear rate is "
        "strain_amplitude frequency cos(frequency t) (almansi/config/motion.py).",
        choice="wall motion"))
    stop_time: float | None = field(default=None, metadata=_rule(
        "The walls stop impulsively at this time (recovery runs); only with stop motion, "
        "which it implies.", gt=0.0))
    strain_amplitude: float | None = field(default=None, metadata=_rule(
        "Oscillatory motion (required there, refused otherwise): the strain is "
        "strain_amplitude sin(frequency t).", gt=0.0))
    frequency: float | None = field(default=None, metadata=_rule(
        "Oscillatory motion (required there, refused otherwise): angular frequency omega; "
        "steps are at most 1/40 of its period, outputs at most 1/8.", gt=0.0))
    initial_flow: str = field(default="rest", metadata=_rule(
        "rest: the walls start impulsively at t = 0; shear: fluid and unstressed particles "
        "start in the developed shear flow, which at large Re saves the viscous start-up "
        "time of about Re H^2 / pi^2.  Only with circles (start.shape): a tank-treading "
        "start is in the developed shear.", choice="initial flow"))
    particle_free: bool = field(default=False, metadata=_rule(
        "true: a channel flow without particles (plane Couette start-up, checked against "
        "the exact solution); a case without [[particles]] must say so."))

    def __post_init__(self):
        # a stop_time alone (the recovery cases) keeps meaning that the walls stop
        if self.stop_time is not None and self.wall_motion == "steady":
            object.__setattr__(self, "wall_motion", "stop")


@dataclass(frozen=True)
class ParticleConfig:
    """One ``[[particles]]`` entry (any number of them)."""

    center: tuple[float, float] = field(metadata=_rule(
        "Center [x, y] of the undeformed circle (required); 0 <= x < L."))
    diameter: float = field(default=1.0, metadata=_rule("Diameter of the circle.", gt=0.0))
    Ca: float | None = field(default=None, metadata=_rule(
        "The particle's own capillary number; unset: flow.Ca.",
        gt=0.0, le=CA_MAX, reason=CA_REASON))


@dataclass(frozen=True)
class SuspensionConfig:
    """``[suspension]``: random non-overlapping particles instead of ``[[particles]]``.

    The case read from the file holds the placed particles (``Case.particles``, written
    to ``case.resolved.toml``); :mod:`almansi.config.suspension` places them.
    """

    count: int | None = field(default=None, metadata=_rule(
        "Number of particles (unset: the length of diameters).", ge=1))
    area_fraction: float | None = field(default=None, metadata=_rule(
        "Particle area / channel area; channel.L follows from it, count and H (then leave "
        "channel.L out); unset: the fraction follows from channel.L.", gt=0.0, le=0.9))
    seed: int = field(default=0, metadata=_rule(
        "Seed of the random placement (numpy.random.default_rng): the same seed, the same "
        "particles.", ge=0))
    diameter: float | None = field(default=None, metadata=_rule(
        "Diameter of every particle; unset: that of [[particles]].", gt=0.0))
    diameters: tuple[float, ...] | None = field(default=None, metadata=_rule(
        "Polydisperse: the diameter of each particle (count of them).", gt=0.0))
    diameter_range: tuple[float, float] | None = field(default=None, metadata=_rule(
        "Polydisperse: [dmin, dmax], diameters drawn uniformly from it.", gt=0.0))
    min_gap: float = field(default=0.25, metadata=_rule(
        "Least gap between two particles (in diameters of the smaller) and to a wall (in "
        "the particle's); at least mesh.min_gap.", gt=0.0))


@dataclass(frozen=True)
class MeshConfig:
    """``[mesh]``: surface resolution, element sizes and when to remesh."""

    surface_nodes: int = field(default=100, metadata=_rule(
        "Nodes on each particle surface (150 is the paper's resolution).",
        ge=16, le=SURFACE_NODES_MAX, reason=SURFACE_NODES_REASON))
    far_size: float = field(default=0.5, metadata=_rule(
        "Element size far from the particles.", gt=0.0))
    grading: float = field(default=0.25, metadata=_rule(
        "Growth of the element size with the distance from a surface.", gt=0.0))
    wall_size: float | None = field(default=None, metadata=_rule(
        "Element size at the walls; unset: the mesher chooses.", gt=0.0))
    surface_relax: float = field(default=0.25, metadata=_rule(
        "Time over which surface nodes slide back to equal spacing (0: they only move "
        "normally).", ge=0.0))
    remesh_min_angle: float = field(default=15.0, metadata=_rule(
        "Remesh when the smallest angle falls below this (degrees; 0: not checked).", ge=0.0))
    remesh_radius_ratio: float = field(default=0.2, metadata=_rule(
        "Remesh when a triangle's radius ratio falls below this (0: not checked).", ge=0.0))
    remesh_area_change: float = field(default=8.0, metadata=_rule(
        "Remesh when a triangle's area has grown or shrunk by more than this factor since "
        "the mesh was made (0: not checked); the fields are projected.", ge=0.0))
    gap_elements: float = field(default=4.0, metadata=_rule(
        "Least number of elements across a narrow gap between particles or to a wall "
        "(0: no gap refinement).", ge=0.0))
    surface_max_turn: float = field(default=10.0, metadata=_rule(
        "Refine surface nodes, down to an eighth of the base spacing, where the polygon "
        "turns by more than this at a node (degrees; at least 1.5 x 360 / surface_nodes; "
        "0: off); lets Ca = 0.65 reach tank-treading at 64 nodes and changes the steady D "
        "of the Ca sweep at 150 nodes by at most 0.06% (docs/stability.md).", ge=0.0))
    min_gap: float = field(default=0.01, metadata=_rule(
        "A gap thinner than this many diameters (of the smaller particle) is refused at "
        "load and stops a run, its state saved.", gt=0.0))
    curved_surfaces: bool = field(default=False, metadata=_rule(
        "Quadratic particle surfaces: edge midpoints on the cubic through four neighbouring "
        "vertices, isoparametric triangles along the surface (almansi/geometry/curved.py)."))
    startup_refine: float = field(default=1.0, metadata=_rule(
        "> 1: start with this many times surface_nodes and remesh onto surface_nodes at "
        "startup_time; the start-up's surface error stays in the solid's stress for ever "
        "(docs/stability.md).", ge=1.0))
    startup_time: float = field(default=5.0, metadata=_rule(
        "Time of the remesh that ends a refined start-up (with startup_refine > 1).", gt=0.0))


@dataclass(frozen=True)
class TimeConfig:
    """``[time]``: end time, step control and the steady-state stop."""

    t_end: float = field(default=10.0, metadata=_rule("End time of the run.", gt=0.0))
    dt: float = field(default=0.01, metadata=_rule(
        "Time step (with adaptive = true: the first step).", gt=0.0))
    scheme: str = field(default="bdf2", metadata=_rule(
        "Time-integration scheme.", choice="time scheme"))
    adaptive: bool = field(default=True, metadata=_rule(
        "Step size from a local error estimate held below tol, within [dt_min, dt_max]."))
    tol: float = field(default=1e-3, metadata=_rule(
        "Relative local error per step (with adaptive = true).", gt=0.0))
    dt_min: float = field(default=1e-6, metadata=_rule(
        "Smallest step; a step that must be smaller stops the run.", gt=0.0))
    dt_max: float = field(default=0.25, metadata=_rule("Largest step.", gt=0.0))
    steady_tol: float = field(default=0.0, metadata=_rule(
        "> 0: stop before t_end once every particle's D and inclination have varied by at "
        "most this (relative) over the last steady_window of output.", ge=0.0))
    steady_window: float = field(default=5.0, metadata=_rule(
        "Time units of output the steady stop looks back over (after a refined start-up "
        "has ended).", gt=0.0))
    steady_measure: str = field(default="range", metadata=_rule(
        "What steady_tol bounds: range: the range of D and phi over the window; mean: the "
        "change of their window means over the last quarter window (a lasting oscillation "
        "then averages out; the window should span its period, about 6.5 time units).",
        choice="steady measure"))


@dataclass(frozen=True)
class OutputConfig:
    """``[output]``: where the run writes and how often."""

    directory: str = field(default="run", metadata=_rule(
        "Run directory, relative to the case file's folder.", nonempty=True))
    interval: float = field(default=0.5, metadata=_rule(
        "Output interval of the time series, shapes and probes.", gt=0.0))
    fields_interval: float = field(default=2.0, metadata=_rule(
        "Output interval of the ParaView fields (0: none).", ge=0.0))
    plots: bool = field(default=True, metadata=_rule("Draw the plots at the end of the run."))
    probes: tuple[tuple[float, float], ...] = field(default=(), metadata=_rule(
        "Fixed points [[x, y], ...] whose v, p and tau go to probes.csv at every output."))
    checkpoint_interval: float = field(default=120.0, metadata=_rule(
        "Least wall-clock seconds between two writes of checkpoint.npz, made at output "
        "times (0: at every output time).", ge=0.0))
    rheology_from: float | None = field(default=None, metadata=_rule(
        "Time from which the rheology averages of summary.json are taken; unset: the end "
        "of the start-up by the MSER-5 rule on eta_eff, or half the run if it finds none "
        "(almansi/io/rheology.py).", ge=0.0))


@dataclass(frozen=True)
class RunConfig:
    """``[run]``: what is asked of the run as a whole."""

    accuracy: float | None = field(default=None, metadata=_rule(
        "Relative accuracy asked of the steady D and phi; almansi then chooses the mesh "
        "(surface_nodes, far_size, grading), time.tol, the steady stop and, if unset, "
        "time.t_end from its error model and reports the accuracy it estimates in "
        "summary.json (almansi/config/accuracy.py); set those keys yourself only to the "
        "values it chooses.", ge=ACCURACY_MIN, le=ACCURACY_MAX, reason=ACCURACY_REASON))
    choose: bool = field(default=True, compare=False, metadata=_rule(
        "With accuracy: true: it chooses those keys; false: they are taken as written and "
        "summary.json only estimates the accuracy they reach (case.resolved.toml writes "
        "false, so that a run resumes with the settings it ran whatever the model is now)."))


#: The default Newton tolerance: ``NEWTON_TOL_FRACTION`` x ``time.tol``, at most
#: ``NEWTON_TOL_MAX``.  Solving a step's nonlinear system much more accurately than
#: the step itself buys nothing: at paper resolution, to t = 12, 1e-5 (the default at
#: tol 1e-3) keeps D(t) within 3e-5 of the 1e-6 run after the start (5e-5 in it),
#: inside the +-2e-4 that D itself still swings at that mesh, with 2.50 Newton
#: iterations per step against 3.41 (tools/bench/bench_newton_tol.py).  The cap keeps the
#: iteration error from joining the time error at loose tolerances.
NEWTON_TOL_FRACTION = 0.01
NEWTON_TOL_MAX = 1e-5

#: Curvature refinement of the surface nodes acts where the polygon turns by more than
#: ``mesh.surface_max_turn`` per node, and by more than this many times the turn of the
#: initial circle (:meth:`Case.surface_turn_limit`): 10 degrees from 54 surface nodes up,
#: 22.5 degrees at 24.
SURFACE_TURN_CIRCLE = 1.5


@dataclass(frozen=True)
class SolverConfig:
    """``[solver]``: the Newton iteration and the discretization of the solid stress."""

    newton_tol: float | None = field(default=None, metadata=_rule(
        "Bound on the Newton update relative to 1 + max |U|; unset: 0.01 x time.tol, at "
        "most 1e-5, well below the local time error the step control allows.", gt=0.0))
    newton_max_iter: int = field(default=12, metadata=_rule(
        "Newton iterations before a step is rejected.", ge=1))
    stress_jump_penalty: float = field(default=0.1, metadata=_rule(
        "Coefficient of the gradient-jump penalty (CIP) of the stress transport "
        "(almansi/physics/kernels/stress_jumps.py).", ge=0.0))
    stress_trace: str = field(default="constrained", metadata=_rule(
        "constrained: tau_xx + tau_yy from det B = 1, so B stays positive definite "
        "(almansi/physics/kernels/solid.py; docs/notes/2026-12-17-constrained-trace-default.md); "
        "transported: the trace transported like the deviator, the paper's form, only "
        "to reproduce records made with it (it stops on an inadmissible stress at "
        "Ca >= 0.8, Re >= 50 and in thin wall films).", choice="stress trace"))
    geometry: str = field(default="predicted", metadata=_rule(
        "predicted: the flow is solved on vertices extrapolated from the previous levels, "
        "then moved by the converged velocity; implicit: vertices updated inside Newton "
        "(slower; almansi/stepping/stepper.py).", choice="geometry mode"))


@dataclass(frozen=True)
class MachineConfig:
    """``[machine]``: how the computer solves, apart from what is solved."""

    linear_solver: str = field(default="superlu", metadata=_rule(
        "Sparse direct solver of the Newton systems (pardiso: pip install "
        "'almansi[pardiso]').", choice="linear solver"))
    factor_precision: str = field(default="single", metadata=_rule(
        "Precision of the SuperLU factors of the modified Newton iteration (single: half "
        "the memory traffic; residuals, and so the solution, always double; a factor too "
        "inaccurate is redone in double; PARDISO always factors in double).",
        choice="factor precision"))


@dataclass(frozen=True)
class ExperimentalConfig:
    """``[experimental]``: options under study; a value other than the default warns."""

    surface_normals: str = field(default="upwind", metadata=_rule(
        "Normal along which a surface node follows the material: upwind (cubic through the "
        "node, its neighbours and one more upstream) or centered (perpendicular to the "
        "chord between its neighbours; blows up at Ca = 0.5).", choice="surface normal"))
    supg: float = field(default=0.0, metadata=_rule(
        "SUPG coefficient of the stress transport (0: Galerkin); untested, its Jacobian "
        "is inexact.", ge=0.0))
    surface_term: bool = field(default=False, metadata=_rule(
        "Skew surface term of the stress transport (almansi/physics/kernels/surface.py); "
        "consistent to first order only; not with mesh.curved_surfaces."))


@dataclass(frozen=True)
class StartConfig:
    """``[start]``: what the run starts from (default: rest, at t = 0)."""

    from_run: str | None = field(default=None, metadata=_rule(
        "Run directory (relative to the case file's folder) whose checkpoint.npz is the "
        "initial state: its mesh, vertices, velocity, pressure and solid stress, the stress "
        "rescaled by its Ca / this case's Ca so that B is kept; time starts again at 0.  "
        "Use it to reach a steady state near one already computed (another Ca, Re or wall "
        "speed; sweeps: continuation = true); the same channel, particles, law and mesh "
        "resolution are required (almansi/simulation/transfer.py).", nonempty=True))
    shape: str = field(default="auto", metadata=_rule(
        "auto: tank_treading where it applies (steady walls, also with a stop; no "
        "start.from_run; every ellipse clear of the walls and of the others by "
        "mesh.min_gap), else circle (run.log says which and why).  tank_treading: each "
        "particle starts in the exact steady state of its disc in unbounded shear at its Ca "
        "(an ellipse with D = Ca/sqrt(1+Ca^2), cos 2 phi = D, and its uniform B; "
        "almansi.physics.exact.tank_treading), the fluid in the developed linear shear "
        "flow and, at Re > 0, the velocity and pressure in equilibrium with the particles' "
        "stress (a Stokes step): the run has only the confinement's and the neighbours' "
        "correction to make, and the solid's memory error, which D carries as a lasting "
        "oscillation, is smaller than from a circle (docs/notes/2026-12-18-tank-treading-"
        "start.md, docs/notes/2026-12-25-start-memory.md).  circle: unstressed circles in "
        "channel.initial_flow: use it to study the start-up from rest itself (the paper's "
        "runs) and for oscillatory walls.", choice="start shape"))


#: Why each experimental option is one, for the warning it gives when it is changed.
EXPERIMENTAL_WHY = {
    "surface_normals": "the centered normals are known to blow up at Ca = 0.5",
    "supg": "SUPG is untested and its Jacobian is inexact",
    "surface_term": "the surface term is consistent to first order only",
}

#: Keys that have moved: old dotted key -> new dotted key.
MOVED_KEYS = {
    "solver.linear": "machine.linear_solver",
    "solver.factor_precision": "machine.factor_precision",
    "mesh.surface_normals": "experimental.surface_normals",
    "solver.supg": "experimental.supg",
    "solver.surface_term": "experimental.surface_term",
}


@dataclass(frozen=True)
class Case:
    """A validated case.

    ``source`` and ``base_dir`` locate it; ``overrides`` are the ``--set`` items it was
    built with (already applied to its values); ``set_keys`` are those of the keys a
    ``run.accuracy`` chooses that were set, not chosen.  None of the four is compared.
    """

    run: RunConfig = field(default_factory=RunConfig)
    flow: FlowConfig = field(default_factory=FlowConfig)
    channel: ChannelConfig = field(default_factory=ChannelConfig)
    particles: tuple[ParticleConfig, ...] = ()
    mesh: MeshConfig = field(default_factory=MeshConfig)
    time: TimeConfig = field(default_factory=TimeConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    machine: MachineConfig = field(default_factory=MachineConfig)
    experimental: ExperimentalConfig = field(default_factory=ExperimentalConfig)
    start: StartConfig = field(default_factory=StartConfig)
    #: how ``particles`` were placed, if by a ``[suspension]`` (not compared)
    suspension: SuspensionConfig | None = field(default=None, compare=False)
    source: str = field(default="<dict>", compare=False)
    base_dir: pathlib.Path = field(default_factory=pathlib.Path.cwd, compare=False)
    overrides: tuple[str, ...] = field(default=(), compare=False)
    #: the keys a ``run.accuracy`` chooses that the file or its overrides set themselves
    #: (``almansi.config.accuracy.OWN``; not compared)
    set_keys: tuple[str, ...] = field(default=(), compare=False)

    def particle_ca(self, i: int) -> float:
        """Capillary number of particle ``i`` (its own, else ``flow.Ca``)."""
        ca = self.particles[i].Ca
        return self.flow.Ca if ca is None else ca

    def newton_tolerance(self) -> float:
        """``solver.newton_tol``, else ``NEWTON_TOL_FRACTION`` x ``time.tol`` capped at
        ``NEWTON_TOL_MAX``."""
        tol = self.solver.newton_tol
        if tol is None:
            return min(NEWTON_TOL_MAX, NEWTON_TOL_FRACTION * self.time.tol)
        return tol

    def surface_turn_limit(self) -> float:
        """The turn per surface node (degrees) above which surface nodes are refined:
        ``mesh.surface_max_turn``, but at least ``SURFACE_TURN_CIRCLE`` x the turn of the
        initial circle (360 / ``mesh.surface_nodes``), so that a coarse surface is refined
        only where the particle bends well beyond the resolution asked for; 0: off."""
        m = self.mesh
        if m.surface_max_turn <= 0:
            return 0.0
        return max(m.surface_max_turn, SURFACE_TURN_CIRCLE * 360.0 / m.surface_nodes)

    def output_path(self) -> pathlib.Path:
        """``output.directory`` resolved against the case file's folder."""
        return self.base_dir / self.output.directory

    def experimental_changes(self) -> list[str]:
        """One sentence per ``[experimental]`` option set to another value than its
        default, saying why it is experimental (empty when none is)."""
        default = ExperimentalConfig()
        out = []
        for name, why in EXPERIMENTAL_WHY.items():
            value = getattr(self.experimental, name)
            if value != getattr(default, name):
                out.append(f"experimental.{name} = {value!r} (default "
                           f"{getattr(default, name)!r}): {why}")
        return out


#: The single-table sections, by name, in file order; ``particles`` is the array of
#: tables and comes after ``channel``.
SECTIONS = {"run": RunConfig, "flow": FlowConfig, "channel": ChannelConfig, "mesh": MeshConfig,
            "time": TimeConfig, "output": OutputConfig, "solver": SolverConfig,
            "machine": MachineConfig, "experimental": ExperimentalConfig,
            "suspension": SuspensionConfig, "start": StartConfig}
SECTION_ORDER = ("run", "flow", "channel", "particles", "suspension", "mesh", "time", "output",
                 "solver", "machine", "experimental", "start")
