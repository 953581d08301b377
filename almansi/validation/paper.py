"""The paper's cases and meshes, defined once, and the target values the validation
compares against.

Paper resolution: one particle of diameter d = 1 at the centre of a channel H = 8,
L = 16, 150 surface nodes, far-field element size 0.25, grading 0.2 (about 12,000
triangles).  At another surface-node count n the element sizes scale with the surface
spacing, as :func:`mesh_keys` does: far size ``min(0.5, 0.25 * 150 / n)``, grading 0.2.

The single-particle case (:func:`single_case_table`): Re = 0.125, Ca = 0.2, walls
started from rest, adaptive BDF2 with time.tol = 1e-3, first step 0.01, to t = 12.
"""
from __future__ import annotations

import copy
import dataclasses
import math

from almansi.config import Case, case_from_dict


@dataclasses.dataclass(frozen=True)
class Resolution:
    """The channel, the particle and the mesh sizes of the paper's single-particle runs."""

    diameter: float = 1.0
    surface_nodes: int = 150
    far_size: float = 0.25
    grading: float = 0.2
    H: float = 8.0
    L: float = 16.0

    @property
    def center(self) -> tuple[float, float]:
        """The centre of the channel, where the single particle starts."""
        return (0.5 * self.L, 0.5 * self.H)


PAPER = Resolution()

#: the largest far-field element size :func:`mesh_keys` gives, however coarse the surface
FAR_SIZE_CAP = 0.5


def mesh_keys(nodes: int = PAPER.surface_nodes) -> dict:
    """The ``[mesh]`` keys of the paper's mesh with ``nodes`` surface nodes per particle.

    Parameters
    ----------
    nodes : int
        Surface nodes per particle; 150 gives the paper's resolution.

    Returns
    -------
    dict
        ``surface_nodes``, ``far_size`` (the paper's 0.25 scaled by 150 / nodes, at most
        0.5) and ``grading`` (0.2).
    """
    scale = PAPER.surface_nodes / nodes
    return {"surface_nodes": nodes, "far_size": min(FAR_SIZE_CAP, PAPER.far_size * scale),
            "grading": PAPER.grading}


def paper_mesh(surface_nodes: int = PAPER.surface_nodes, far_size: float = PAPER.far_size,
               grading: float = PAPER.grading):
    """The paper-size mesh: one circle of ``surface_nodes`` nodes at the channel centre.

    Returns
    -------
    almansi.geometry.mesh.Mesh
    """
    from almansi.geometry.meshgen import ParticleShape, channel_mesh
    shape = ParticleShape.circle(PAPER.center, PAPER.diameter, surface_nodes)
    return channel_mesh(PAPER.L, PAPER.H, [shape], far_size=far_size, grading=grading,
                        wall_size=None, gap_elements=4.0)


def with_keys(d: dict, **sections) -> dict:
    """A copy of case table ``d`` with keys of some sections replaced.

    A dict value updates that section's keys; any other value (the ``particles`` list)
    replaces the section.
    """
    out = copy.deepcopy(d)
    for sec, vals in sections.items():
        if isinstance(vals, dict):
            out.setdefault(sec, {}).update(vals)
        else:
            out[sec] = copy.deepcopy(vals)
    return out


def single_case_table(**sections) -> dict:
    """The paper's single-particle case at paper resolution as a case table, with
    sections changed as :func:`with_keys` does (``flow={"Ca": 0.1}``).

    A changed ``mesh.surface_nodes`` keeps the paper's element sizes; use
    ``mesh=mesh_keys(n)`` to scale them.
    """
    d = {"flow": {"Re": 0.125, "Ca": 0.2},
         "channel": {"H": PAPER.H, "L": PAPER.L},
         "particles": [{"center": list(PAPER.center), "diameter": PAPER.diameter}],
         "mesh": {"surface_nodes": PAPER.surface_nodes, "far_size": PAPER.far_size,
                  "grading": PAPER.grading},
         "time": {"t_end": 12.0, "dt": 0.01, "tol": 1e-3},
         "start": {"shape": "circle"}}           # the paper starts from rest
    return with_keys(d, **sections)


def make_case(**sections) -> Case:
    """The case of :func:`single_case_table` (same arguments), validated."""
    return case_from_dict(single_case_table(**sections), source="<validation>")


def scaled_case_table(nodes: int, t_end: float, interval: float = 0.5) -> dict:
    """The single particle (Re = 0.125, Ca = 0.2, default time tolerances) at ``nodes``
    surface nodes with the element sizes of :func:`mesh_keys`, to ``t_end``, a row of
    output every ``interval``, no fields or plots: the case of the stress tests."""
    return {"flow": {"Re": 0.125, "Ca": 0.2}, "channel": {"H": PAPER.H, "L": PAPER.L},
            "particles": [{"center": list(PAPER.center), "diameter": PAPER.diameter}],
            "mesh": mesh_keys(nodes), "time": {"t_end": t_end, "dt": 0.01},
            "output": {"interval": interval, "fields_interval": 0.0, "plots": False}}


def two_particle_table(nodes: int, t_end: float, tol: float = 1e-3) -> dict:
    """The paper's two-particle run (section 3.5): H = 4, L = 8, Re = 0.1, Ca = 0.25,
    centres (3, 2.5) and (5, 1.5)."""
    return {"flow": {"Re": 0.1, "Ca": 0.25}, "channel": {"H": 4.0, "L": 8.0},
            "particles": [{"center": [3.0, 2.5]}, {"center": [5.0, 1.5]}],
            "mesh": mesh_keys(nodes), "time": {"t_end": t_end, "dt": 0.01, "tol": tol},
            "output": {"interval": 0.25, "fields_interval": 0.0, "plots": False,
                       "checkpoint_interval": 0.0}}


# ---------------------------------------------------------------------- targets
@dataclasses.dataclass(frozen=True)
class Target:
    """A value the paper gives (or its validation reads from a figure), and how close a
    result must come.

    ``kind`` is ``"below"`` (|value| < ``bound``), ``"abs"`` (|value - ``expected``| <=
    ``bound``) or ``"rel"`` (|value / ``expected`` - 1| <= ``bound``); ``text`` is how the
    report states it.
    """

    quantity: str
    kind: str
    bound: float
    expected: float = 0.0
    text: str = ""

    def met(self, value: float) -> bool:
        """Whether ``value`` meets the target (never for a NaN)."""
        if not math.isfinite(value):
            return False
        if self.kind == "below":
            return abs(value) < self.bound
        if self.kind == "abs":
            return abs(value - self.expected) <= self.bound
        if self.kind == "rel":
            return abs(value / self.expected - 1) <= self.bound
        raise ValueError(f"unknown target kind {self.kind!r}")


TARGETS = {t.quantity: t for t in (
    # Table 1: Ca = 0.004, Re = 0.125, the solid side of the surface
    Target("table1_trace", "below", 0.03, text="< 0.03"),
    Target("table1_tau_xy", "rel", 0.05, 2.0, text="2 +- 5%"),
    Target("table1_pressure", "below", 0.1, text="< 0.1"),
    # recovery after the walls stop at t = 8
    Target("recovery_D", "below", 0.005, text="< 0.005"),
    Target("recovery_radius", "below", 0.01, text="< 1%"),
    # elastic waves: the spectral peak against c / (2 b)
    Target("waves_frequency_ratio", "rel", 0.1, 1.0, text="within 10%"),
    # two particles at t = 60
    Target("two_y", "abs", 0.05, 2.0, text="2 +/- 0.05"),
    Target("two_x_separation", "abs", 0.1, 4.0, text="4 +/- 0.1"),
    Target("two_D_vs_single", "below", 0.02, text="< 2%"),
    # six particles
    Target("six_area_error", "below", 5e-3, text="< 5e-3"),
)}

