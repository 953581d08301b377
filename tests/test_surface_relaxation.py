"""The tangential relaxation of the surface nodes towards their target spacing
(almansi.geometry.ale.MeshMotion._spacing_velocity) on a surface refined at its tips."""
from __future__ import annotations

import pathlib
import types

import numpy as np
import pytest

from almansi.geometry import ale
from almansi.geometry.gaps import curvature_targets
from almansi.geometry.resample import resample_polygon

TAU = 0.25
MAX_TURN = 10.0


def refined_tip_surface(shift: int = 0):
    """A 6:1 ellipse (the tips of Ca = 1) on nodes that follow its tip targets, the first
    node at a tip, then the numbering rolled by ``shift``; and its base spacing."""
    th = np.linspace(0, 2 * np.pi, 6000, endpoint=False)
    fine = np.c_[1.25 * np.cos(th), 0.21 * np.sin(th)] + [8.0, 4.0]
    perim = float(np.sum(np.linalg.norm(np.roll(fine, -1, 0) - fine, axis=1)))
    base = perim / 64
    P = resample_polygon(fine, np.full(len(fine), base))
    for _ in range(3):
        P = resample_polygon(P, curvature_targets(P, base, MAX_TURN))
    return np.roll(P, shift, axis=0), base


def slide(P, base):
    """The relaxation's tangential velocity at the nodes ``(n,)``, the targets taken from
    the nodes as the mesh motion takes them."""
    motion = types.SimpleNamespace(relax_time=TAU)
    n = ale.vertex_normals(P)
    v = ale.MeshMotion._spacing_velocity(motion, P, n, curvature_targets(P, base, MAX_TURN))
    return np.sum(v * np.stack([-n[:, 1], n[:, 0]], 1), 1)


def test_the_surface_is_refined_at_its_tips():
    P, base = refined_tip_surface()
    h = curvature_targets(P, base, MAX_TURN)
    assert h.min() < 0.2 * base and h.max() == base
    assert 80 <= len(P) <= 100


@pytest.mark.parametrize("shift", [5, 17, 40])
def test_relaxation_does_not_depend_on_which_node_is_first(shift):
    """The node numbering is arbitrary: renumbered, the nodes slide the same way.  With
    the phase of the node set fixed by the mean offset in arc length (before
    2026-12-25) it was not, wherever the targets vary."""
    P, base = refined_tip_surface()
    v = slide(P, base)
    w = slide(np.roll(P, shift, axis=0), base)
    assert np.allclose(w, np.roll(v, shift), rtol=0, atol=1e-9 * np.abs(v).max())
    assert np.abs(v).max() > 0


SURFACE = pathlib.Path(__file__).parent / "data" / "ca1_64_surface_t3.txt"
BASE = 0.04908738521234052         # its base spacing (the file's header)


def stiffness(P, base) -> np.ndarray:
    """Eigenvalues of the linearized relaxation ``(n,)`` at the nodes ``P``: the
    tangential velocities against tangential displacements, the targets following."""
    n = ale.vertex_normals(P)
    t = np.stack([-n[:, 1], n[:, 0]], 1)
    v0, eps = slide(P, base), 1e-7
    J = np.empty((len(P), len(P)))
    for j in range(len(P)):
        Q = P.copy()
        Q[j] += eps * t[j]
        J[:, j] = (slide(Q, base) - v0) / eps
    return np.linalg.eigvals(J)


@pytest.mark.parametrize("shift", [0, 6, 30])
def test_relaxation_is_as_stiff_as_its_time_at_a_refined_tip(shift):
    """The nodes relax over TAU.  On the surface of Ca = 1 at 64 nodes on its way to the
    tank-treading state (node 0 at a tip), the fastest mode of the linearized relaxation
    decays at 1.11 / TAU wherever the numbering starts.  With the phase fixed by the mean
    offset in arc length it was 6.2 / TAU (2.7 with the numbering rolled by 6, 2.0 by
    30): the predicted geometry of the step carries the relaxation explicitly, so steps
    above (4/3) TAU / 6.2 = 0.053 grew that mode, and the step control rejected steps in
    bursts (28 of 49 steps over t = 3-4.5; 4 of 34 with the index phase)."""
    P = np.roll(np.loadtxt(SURFACE), shift, axis=0)
    assert curvature_targets(P, BASE, MAX_TURN).min() < 0.2 * BASE
    lam = stiffness(P, BASE)
    assert np.abs(lam).max() * TAU < 1.5
    assert lam.real.max() * TAU < 1e-2           # no growing mode
