"""The gap test: close approaches -- two particles side by side on the centre line, one
particle at the bottom wall -- both from a gap of 0.015 d, watched after every step
(criterion: almansi.validation.criteria.gap_ok)."""
from __future__ import annotations

import json
import math
import pathlib
import re

import numpy as np

from almansi.config import case_from_dict
from almansi.geometry.gaps import polygon_overlap, thinnest_gaps
from almansi.geometry.meshgen import case_mesh
from almansi.io.results import read_shapes, shape_files
from almansi.validation import criteria
from almansi.validation.paper import with_keys
from tools.validate.stress.common import (base_case, trace_of, record, record_path, run_case, show,
                                          workdir)

GAP_WATCH = 0.1         # below this gap (diameters) the triangles across it are counted
GAP_START = 0.015       # the initial gap of both configurations (diameters)


def nearest_on_polygon(p: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """The point of closed polygon ``Q`` nearest to ``p``."""
    a, b = Q, np.roll(Q, -1, axis=0)
    ab = b - a
    s = np.clip(np.einsum("md,md->m", p - a, ab) / np.einsum("md,md->m", ab, ab), 0.0, 1.0)
    foot = a + s[:, None] * ab
    return foot[int(np.argmin(np.linalg.norm(foot - p, axis=1)))]


def triangles_across(mesh, p: np.ndarray, q: np.ndarray, samples: int = 801) -> dict:
    """The triangles that segment p -> q crosses: how many, whether all are fluid, and the
    gap over the largest of their sizes (equilateral triangle of the same area)."""
    s = np.linspace(0.0, 1.0, samples)[1:-1]
    pts = p + s[:, None] * (q - p)
    pts[:, 0] = mesh.x0 + np.mod(pts[:, 0] - mesh.x0, mesh.L)
    v = mesh.vertices[mesh.triangles]                               # (n_t, 3, 2)
    lo, hi = pts.min(0), pts.max(0)
    cand = np.flatnonzero(np.all(v.max(1) >= lo - 1e-12, 1) & np.all(v.min(1) <= hi + 1e-12, 1))
    w = v[cand]
    p0, e1, e2 = w[:, 0], w[:, 1] - w[:, 0], w[:, 2] - w[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    r = pts[:, None, :] - p0[None]                                  # (m, n_c, 2)
    l1 = (r[..., 0] * e2[:, 1] - r[..., 1] * e2[:, 0]) / det
    l2 = (e1[:, 0] * r[..., 1] - e1[:, 1] * r[..., 0]) / det
    inside = np.minimum(np.minimum(1 - l1 - l2, l1), l2)            # (m, n_c)
    k = np.argmax(inside, axis=1)
    found = inside[np.arange(len(pts)), k] >= -1e-12
    tri = np.unique(cand[k[found]])
    size = np.sqrt(4 / np.sqrt(3) * 0.5 * np.abs(det[np.isin(cand, tri)]))
    return dict(triangles=int(tri.size), fluid=bool(found.all() and np.all(mesh.region[tri] == 0)),
                gap_over_size=float(np.linalg.norm(q - p) / size.max()) if tri.size else 0.0)


def overlap(P: np.ndarray, Q: np.ndarray, L: float) -> bool:
    """Whether a vertex of either polygon lies inside the other (or its images)."""
    return polygon_overlap(P, Q, L) or polygon_overlap(Q, P, L)


class GapWatch:
    """``on_step`` observer of a run: after every accepted step (and on the first mesh,
    given to :meth:`observe`), the thinnest gap of each pair (particle-particle,
    particle-wall), overlaps, and the triangles across every gap thinner than GAP_WATCH
    diameters."""

    def __init__(self, diameters):
        self.d = np.asarray(diameters, float)
        self.step = -1
        self.thinnest = math.inf            # in diameters
        self.thinnest_at = math.nan
        self.thinnest_pair = ""
        self.fewest = None                  # (triangles, gap, time, pair) at the worst step
        self.fewest_ratio = math.inf        # gap over the largest triangle size there
        self.overlap = ""
        self.initial = None                 # the thinnest gap of the first mesh seen

    def __call__(self, sim) -> None:
        if sim.state.step == self.step:     # a rejected step: nothing new
            return
        self.step = sim.state.step
        self.observe(sim.stepper.mesh_at(sim.state), sim.state.t)

    def observe(self, mesh, t: float) -> None:
        """Measure the gaps of ``mesh`` (the mesh at time ``t``)."""
        polys = [mesh.vertices[s] for s in mesh.surfaces]
        gaps = thinnest_gaps(polys, mesh.L, mesh.H)
        if self.initial is None:
            self.initial = min(g.width / self._d(g) for g in gaps)
        for k, P in enumerate(polys):
            if P[:, 1].min() <= 0.0 or P[:, 1].max() >= mesh.H:
                self.overlap = self.overlap or f"particle {k} crosses a wall at t = {t:.6g}"
        for g in gaps:
            d = self._d(g)
            pair = f"{g.a}-{'wall' if g.b < 0 else g.b}"
            if g.b >= 0 and g.width < 0.5 * d and overlap(polys[g.a], polys[g.b], mesh.L):
                self.overlap = self.overlap or f"particles {g.a} and {g.b} overlap at t = {t:.6g}"
            w = g.width / d
            if w < self.thinnest:
                self.thinnest, self.thinnest_at, self.thinnest_pair = w, t, pair
            if w < GAP_WATCH:
                self._count(mesh, polys, g, w, t, pair)

    def _d(self, g) -> float:
        """The diameter a gap is measured in: of its particle, or the smaller of two."""
        return self.d[g.a] if g.b < 0 else min(self.d[g.a], self.d[g.b])

    def _count(self, mesh, polys, g, w, t, pair) -> None:
        p = np.asarray(g.point, float)
        if g.b < 0:
            q = np.array([p[0], 0.0 if g.b == -1 else mesh.H])
        else:
            cands = [nearest_on_polygon(p, polys[g.b] + [s * mesh.L, 0.0]) for s in (-1, 0, 1)]
            q = min(cands, key=lambda c: np.linalg.norm(c - p))
        c = triangles_across(mesh, p, q)
        if not c["fluid"]:
            self.overlap = self.overlap or f"the line across gap {pair} leaves the fluid " \
                                           f"at t = {t:.6g}"
        if self.fewest is None or c["triangles"] < self.fewest[0]:
            self.fewest = (c["triangles"], w, t, pair)
        self.fewest_ratio = min(self.fewest_ratio, c["gap_over_size"])

    def figures(self) -> dict:
        f = self.fewest or (None, math.nan, math.nan, "")
        return dict(initial_gap=self.initial, thinnest_gap=self.thinnest,
                    thinnest_at=self.thinnest_at,
                    thinnest_pair=self.thinnest_pair, fewest_triangles_across=f[0],
                    fewest_at_gap=f[1], fewest_at=f[2],
                    gap_over_element_size=self.fewest_ratio
                    if math.isfinite(self.fewest_ratio) else math.nan, overlap=self.overlap)


def shapes_thinnest(out: pathlib.Path, L: float, H: float, d: float = 1.0) -> float:
    """The thinnest gap (diameters) over the stored shapes of a run (nan: none stored)."""
    best = math.nan
    for f in shape_files(out):
        _, loops = read_shapes(f)
        polys = [loops[k] for k in sorted(loops)]
        best = np.nanmin([best, min(g.width for g in thinnest_gaps(polys, L, H)) / d])
    return float(best)


def gap_cases(nodes: int, T: dict) -> dict:
    """The close-approach configurations of the gap test (module docstring)."""
    c = 0.5 + 0.5 * GAP_START
    pair = with_keys(base_case(nodes, T["gap_pair"], interval=0.1),
                     particles=[{"center": [8.0 - c, 4.0], "diameter": 1.0},
                                {"center": [8.0 + c, 4.0], "diameter": 1.0}])
    wall = with_keys(base_case(nodes, T["gap_wall"], interval=0.1),
                     channel={"H": 2.0, "L": 8.0},
                     particles=[{"center": [4.0, 0.5 + GAP_START], "diameter": 1.0}])
    return {"pair": pair, "wall": wall}


def gap_row(a, label: str, d: dict, out: pathlib.Path, trace: str) -> dict:
    """Run one close-approach configuration (``trace``: the stress trace it runs with,
    for the row's label)."""
    watch = GapWatch([p["diameter"] for p in d["particles"]])
    watch.observe(case_mesh(case_from_dict(d)), 0.0)    # the first mesh of the run
    o = run_case(a, d, out, f"{label} {trace}", on_step=watch)
    row = dict(config=label, stress_trace=trace, particles=[p["center"] for p in d["particles"]],
               H=d["channel"]["H"], L=d["channel"]["L"]) | watch.figures() | o.figures()
    m = re.search(r"are ([0-9.eE+-]+) diameters apart", o.message)
    row["gap_at_stop"] = float(m.group(1)) if m else math.nan
    row["shapes_thinnest_gap"] = shapes_thinnest(out, d["channel"]["L"], d["channel"]["H"])
    reached = min(row["thinnest_gap"], row["gap_at_stop"]
                  if math.isfinite(row["gap_at_stop"]) else math.inf)
    row["reached"] = reached
    row["ok"] = criteria.gap_ok(reached, row["overlap"], o.clean, o.status, o.message,
                                o.last_good_saved, row["fewest_triangles_across"])
    show(row, ("config", "stress_trace", "status", "final_time", "thinnest_gap", "thinnest_at",
               "gap_at_stop", "fewest_triangles_across", "fewest_at_gap",
               "gap_over_element_size", "overlap", "steps", "rejected", "remeshes",
               "wall_seconds", "message"))
    return row


def check(a) -> dict:
    """Each configuration with the default settings.  ``--configs`` reruns some
    configurations only; the rows of the others come from the stored record of the same
    resolution.  (The records made while the transported trace was the default ran it
    first and the constrained trace where it failed; their rows say which.)"""
    cases = gap_cases(a.nodes, a.times)
    chosen = a.configs or list(cases)
    stored = record_path("gap", a.tag)
    old = json.loads(stored.read_text()) if stored.exists() and a.configs else None
    if old is not None and (old.get("nodes") != a.nodes or old.get("quick") != a.quick):
        raise SystemExit(f"--configs: the stored gap record is of {old.get('nodes')} nodes "
                         f"(quick {old.get('quick')}); run all configurations")
    trace = trace_of(a)
    rows = []
    for label, d in cases.items():
        if label not in chosen:
            kept = [r | {"stored": True} for r in old["rows"] if r["config"] == label
                    and r.get("stress_trace", "transported") == trace]
            if not kept:
                raise SystemExit(f"--configs: no stored row of '{label}' with the "
                                 f"{trace} trace")
            rows += kept
            continue
        rows.append(gap_row(a, label, d, workdir(a, "gap") / label, trace))
    return record("gap", a, f"each configuration reaches a gap <= {criteria.GAP_REACH:g} d, never "
                  f"overlaps, runs clean, and either completes with >= {criteria.GAP_ELEMENTS} "
                  "triangles across the gap at every step or stops with the mesh.min_gap "
                  "message and last_good_state.npz", all(r["ok"] for r in rows), rows)
