"""PNG figures of a run directory and of single solver states (matplotlib, Agg).

:func:`plot_run` reads ``timeseries.csv`` and ``shapes/shape_NNNNN.csv`` of a run and
writes into ``<rundir>/plots/``:

``deformation.png``
    deformation D(t) and orientation phi(t) of every particle (two stacked axes);
``shapes.png``
    particle outlines at about six evenly spaced output times, with the least-squares
    ellipse of the last one dashed (equal aspect);
``trajectories.png``
    centre x(t) and y(t) of every particle, only for two or more particles;
``couette.png``
    for runs without particles: the L2 error against the start-up Couette solution
    (log scale) and the kinetic energy against time;
``lissajous.png``
    for oscillatory runs: the shear stress against strain and strain rate
    (:func:`almansi.io.oscillatory.plot_lissajous`);
``rheology.png``
    when the time series has the rheology columns: eta_eff and N1 with their running
    averages and error band (:func:`plot_rheology`).

:func:`plot_snapshot` draws the velocity magnitude of one state with pressure contours
and particle outlines; :func:`plot_sweep` draws D and phi (and the effective viscosity
and N1 where the points have them) against the swept parameter from a sweep's
``sweep.csv``.  Figures are built on :class:`matplotlib.figure.Figure` with the
Agg canvas, so no display and no pyplot state are involved.
"""
from __future__ import annotations

import pathlib

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.tri import Triangulation

from almansi.io.results import SHAPES, read_shapes, shape_files  # noqa: F401 (re-exported)
from almansi.io.rundir import read_timeseries
from almansi.geometry.shape import fit_ellipse

PLOTS = "plots"
#: the four straight sub-triangles of a P2 triangle (local node indices)
P2_SUBTRIANGLES = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]], dtype=np.int64)


# ---------------------------------------------------------------------- reading

def particle_count(ts: dict) -> int:
    """Number of particles in a timeseries (columns ``p{k}_D``)."""
    n = 0
    while f"p{n}_D" in ts:
        n += 1
    return n


def evenly_spaced(n: int, k: int = 6) -> list[int]:
    """Up to ``k`` evenly spaced indices of ``range(n)``, first and last included."""
    if n <= 0:
        return []
    return sorted(set(np.rint(np.linspace(0, n - 1, min(k, n))).astype(int).tolist()))


# ---------------------------------------------------------------------- figures

def _save(fig: Figure, path: pathlib.Path) -> pathlib.Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def _closed(p: np.ndarray) -> np.ndarray:
    """A polygon ``(n, 2)`` with its first point repeated at the end, ``(n + 1, 2)``."""
    return np.vstack([p, p[:1]])


def _ellipse_points(fit, n: int = 200) -> np.ndarray:
    """Points ``(n, 2)`` on a fitted ellipse."""
    s = np.linspace(0.0, 2 * np.pi, n)
    c, sn = np.cos(np.radians(fit.phi)), np.sin(np.radians(fit.phi))
    x, y = fit.a * np.cos(s), fit.b * np.sin(s)
    return np.stack([fit.center[0] + c * x - sn * y, fit.center[1] + sn * x + c * y], axis=1)


def _two_panels(ts: dict, n_p: int, top: tuple, bottom: tuple,
                out: pathlib.Path) -> pathlib.Path:
    """Two stacked axes against time, one line per particle; ``top``/``bottom`` are
    (column suffix, axis label)."""
    fig = Figure(figsize=(7, 6))
    axes = fig.subplots(2, 1, sharex=True)
    t = ts["time"]
    # a line through one point draws nothing (a run whose output interval is longer
    # than t_end has a single row): mark the points then
    marker = "o" if t.size == 1 else None
    for ax, (col, label) in zip(axes, (top, bottom)):
        for k in range(n_p):
            ax.plot(t, ts[f"p{k}_{col}"], marker=marker, label=f"particle {k}")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[1].set_xlabel("t")
    axes[0].legend(loc="best", fontsize="small")
    fig.tight_layout()
    return _save(fig, out)


def _deformation(ts: dict, n_p: int, out: pathlib.Path) -> pathlib.Path:
    return _two_panels(ts, n_p, ("D", "D = (a - b) / (a + b)"), ("phi", "phi [deg]"), out)


def _shapes(files: list[pathlib.Path], out: pathlib.Path) -> pathlib.Path:
    fig = Figure(figsize=(7, 6))
    ax = fig.subplots()
    picks = evenly_spaced(len(files))
    cmap = colormaps["viridis"]
    last = None
    for j, i in enumerate(picks):
        t, loops = read_shapes(files[i])
        color = cmap(j / max(1, len(picks) - 1))
        for n, (k, p) in enumerate(sorted(loops.items())):
            q = _closed(p)
            ax.plot(q[:, 0], q[:, 1], color=color, lw=1.2,
                    label=f"t = {t:.4g}" if n == 0 else None)
        last = loops
    for n, (k, p) in enumerate(sorted((last or {}).items())):
        if p.shape[0] >= 5:
            e = _ellipse_points(fit_ellipse(p))
            ax.plot(e[:, 0], e[:, 1], "k--", lw=1.0,
                    label="fitted ellipse (last)" if n == 0 else None)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return _save(fig, out)


def _trajectories(ts: dict, n_p: int, out: pathlib.Path) -> pathlib.Path:
    """x(t) unwrapped (continuous across the periodic ends) where the run has it, y(t)."""
    xcol = ("x_unwrapped", "x (unwrapped)") if "p0_x_unwrapped" in ts else ("x", "x")
    return _two_panels(ts, n_p, xcol, ("y", "y"), out)


def _couette(ts: dict, out: pathlib.Path) -> pathlib.Path:
    fig = Figure(figsize=(7, 6))
    ax_e, ax_k = fig.subplots(2, 1, sharex=True)
    t = ts["time"]
    if "couette_error_l2" in ts:
        err = np.asarray(ts["couette_error_l2"], float)
        pos = err > 0
        ax_e.semilogy(t[pos], err[pos], marker=".")
    ax_e.set_ylabel("L2 error vs Couette start-up")
    if "kinetic_energy" in ts:
        ax_k.plot(t, ts["kinetic_energy"], marker=".")
    ax_k.set_ylabel("kinetic energy")
    ax_k.set_xlabel("t")
    for ax in (ax_e, ax_k):
        ax.grid(True, alpha=0.3, which="both")
    fig.tight_layout()
    return _save(fig, out)


def plot_run(rundir_path, case=None) -> list[pathlib.Path]:
    """Write the PNG figures of a run directory into ``<rundir>/plots/``.

    Parameters
    ----------
    rundir_path : str or os.PathLike
        The run directory (with ``timeseries.csv`` and, for particles, ``shapes/``).
    case : almansi.config.Case, optional
        The run's case, for the figures that need its settings (the Lissajous plot of
        an oscillatory run, the start of the rheology averages); default: read from the
        run's ``case.resolved.toml`` when there is one.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order deformation, shapes, trajectories, couette,
        lissajous, rheology (those that apply: lissajous for an oscillatory run,
        rheology when the time series has the rheology columns).
    """
    rd = pathlib.Path(rundir_path)
    if case is None:
        case = run_case(rd)
    ts = read_timeseries(rd)
    n_p = particle_count(ts)
    out = rd / PLOTS
    out.mkdir(exist_ok=True)
    written = []
    if n_p:
        written.append(_deformation(ts, n_p, out / "deformation.png"))
        files = shape_files(rd)
        if files:
            written.append(_shapes(files, out / "shapes.png"))
        if n_p >= 2:
            written.append(_trajectories(ts, n_p, out / "trajectories.png"))
    else:
        written.append(_couette(ts, out / "couette.png"))
    if case is not None and case.channel.wall_motion == "oscillatory":
        from almansi.io.oscillatory import plot_lissajous
        written.append(plot_lissajous(rd, case.channel))
    written.append(plot_rheology(rd, case.output.rheology_from if case is not None else None))
    return [f for f in written if f is not None]


def run_case(rundir_path):
    """The case of a run directory (its ``case.resolved.toml``), or None when it has
    none or it cannot be read (a run directory of an older version)."""
    import warnings

    from almansi.config import CaseError, load_case
    from almansi.io.rundir import RESOLVED_CASE
    path = pathlib.Path(rundir_path) / RESOLVED_CASE
    if not path.is_file():
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # its warnings were given when it ran
            return load_case(path)
    except CaseError:
        return None


def plot_snapshot(path, stepper, state) -> pathlib.Path:
    """Velocity magnitude with pressure contours and particle outlines of one state.

    Parameters
    ----------
    path : str or os.PathLike
        The PNG to write.
    stepper : almansi.stepping.stepper.Stepper
    state : almansi.stepping.stepper.State

    Returns
    -------
    pathlib.Path
    """
    from almansi.io.vtk import fields_for_output

    path = pathlib.Path(path)
    mesh = stepper.mesh_at(state)
    out, pd, _ = fields_for_output(stepper, state)
    sub = out.cells[:, P2_SUBTRIANGLES].reshape(-1, 3)             # (4 n_t, 3)
    tri = Triangulation(out.nodes[:, 0], out.nodes[:, 1], sub)
    speed = np.linalg.norm(pd["velocity"][:, :2], axis=1)          # (n,)
    fig = Figure(figsize=(9, 9 * mesh.H / mesh.L * 0.8 + 1.5))
    ax = fig.subplots()
    pc = ax.tripcolor(tri, speed, shading="gouraud", cmap="viridis")
    fig.colorbar(pc, ax=ax, label="|u|", shrink=0.8)
    p = pd["pressure"]
    if np.ptp(p) > 0:
        ax.tricontour(tri, p, levels=12, colors="w", linewidths=0.6)
    for s in mesh.surfaces:
        q = _closed(mesh.vertices[s])
        ax.plot(q[:, 0], q[:, 1], "r-", lw=1.2)
    ax.set_aspect("equal")
    ends = mesh.cut_x(np.array([0.0, mesh.H]) if mesh.cut is None else mesh.cut[:, 1])
    ax.set_xlim(float(ends.min()), float(ends.max()) + mesh.L)
    ax.set_ylim(0.0, mesh.H)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"t = {state.t:.4g}: |u| (colour), pressure (white contours)")
    fig.tight_layout()
    return _save(fig, path)


def _numeric(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if np.isfinite(v) else None


def plot_sweep(csv_path, out) -> pathlib.Path | None:
    """D and phi of every particle, and the effective viscosity and N1 where the points
    have them, against the swept parameter, from a ``sweep.csv``.

    With one swept parameter there is one line per particle; with several, the first
    numeric one is the abscissa and each combination of the others is a line (for
    ``flow.Ca`` x an area fraction: one line per area fraction).  For a sweep over
    ``flow.Ca`` the line D = Ca is drawn too.  The viscosity (column
    ``rheology_viscosity``, with the error bar ``rheology_viscosity_err``) and N1
    (``rheology_N1``, ``rheology_N1_err``) get an axis each when some completed point
    has them.  Only completed points are drawn.

    Parameters
    ----------
    csv_path : str or os.PathLike
        The ``sweep.csv`` of a sweep.
    out : str or os.PathLike
        The PNG to write.

    Returns
    -------
    pathlib.Path or None
        ``out``, or None when there is nothing to draw (no numeric parameter, or no
        completed point).
    """
    from almansi.io.results import read_csv

    fig = sweep_figure(*read_csv(csv_path))
    return None if fig is None else _save(fig, pathlib.Path(out))


#: the sweep.csv columns of the rheology panels of :func:`plot_sweep`: value, error, label
SWEEP_RHEOLOGY_PANELS = (("rheology_viscosity", "rheology_viscosity_err", "eta_eff"),
                         ("rheology_N1", "rheology_N1_err", "N1"))


def _column(members: list[dict], col: str | None) -> np.ndarray:
    """The numbers of column ``col`` of the rows (nan where a row has none)."""
    vals = [_numeric(r.get(col) or "") if col else None for r in members]
    return np.array([np.nan if v is None else v for v in vals], dtype=float)


def sweep_figure(header: list[str], rows: list[dict]) -> Figure | None:
    """The figure of :func:`plot_sweep` for a sweep table (``header``, ``rows`` as
    :func:`almansi.io.results.read_csv` returns them), or None when there is nothing to
    draw.  Its axes, top to bottom: D, phi, then eta_eff and N1 where the points have
    them."""
    keys = header[:header.index("status")]
    rows = [r for r in rows if r["status"] == "completed"]
    xkey = next((k for k in keys if rows and all(_numeric(r[k]) is not None for r in rows)), None)
    if xkey is None:
        return None
    others = [k for k in keys if k != xkey]
    n_p = 0
    while f"p{n_p}_D" in header:
        n_p += 1
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    groups = {g: sorted(m, key=lambda r: float(r[xkey])) for g, m in groups.items()}
    rheology = [(col, err, label) for col, err, label in SWEEP_RHEOLOGY_PANELS
                if col in header and np.isfinite(_column(rows, col)).any()]
    fig = Figure(figsize=(7, 6 + 2.5 * len(rheology)))
    axes = fig.subplots(2 + len(rheology), 1, sharex=True)
    for (col, label), ax in zip((("D", "D = (a - b) / (a + b)"), ("phi", "phi [deg]")), axes):
        for g, members in groups.items():
            x = _column(members, xkey)
            for k in range(n_p):
                y = _column(members, f"p{k}_{col}")
                tag = ", ".join(f"{o} = {v}" for o, v in zip(others, g))
                name = (f"particle {k}" if n_p > 1 else "") + (f" ({tag})" if tag else "")
                ax.plot(x, y, marker="o", label=name.strip() or "computed")
        ax.set_ylabel(label)
    for (col, err, label), ax in zip(rheology, axes[2:]):
        for g, members in groups.items():
            x, y = _column(members, xkey), _column(members, col)
            yerr = _column(members, err if err in header else None)
            has = np.isfinite(y)
            tag = ", ".join(f"{o} = {v}" for o, v in zip(others, g))
            ax.errorbar(x[has], y[has], yerr=np.nan_to_num(yerr[has]), marker="o",
                        capsize=3, label=tag or None)
        ax.set_ylabel(label)
        if len(groups) > 1:
            ax.legend(loc="best", fontsize="small")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if xkey == "flow.Ca":
        xs = np.array(sorted(float(r[xkey]) for r in rows))
        axes[0].plot(xs, xs, "k--", lw=1.0, label="D = Ca")
    axes[-1].set_xlabel(xkey)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


def plot_rheology(rundir_path, t_from: float | None = None) -> pathlib.Path | None:
    """``plots/rheology.png`` of a run: eta_eff(t) with its running average from
    ``t_from`` and the batch-means band (one standard error) around it, and N1(t) with
    its running average (:mod:`almansi.io.rheology`).

    Parameters
    ----------
    rundir_path : str or os.PathLike
        The run directory (its ``timeseries.csv`` with the rheology columns).
    t_from : float, optional
        Start of the averages (default: detected, as for the summary).

    Returns
    -------
    pathlib.Path or None
        The file written; None when the time series has no rheology columns.
    """
    from almansi.io.rheology import mser_start, running_average

    rd = pathlib.Path(rundir_path)
    ts = read_timeseries(rd)
    if "eta_eff" not in ts or not len(ts["time"]):
        return None
    t = np.asarray(ts["time"], float)
    if t_from is None:
        t_from = mser_start(t, ts["eta_eff"])[0]
    fig = Figure(figsize=(7, 6))
    ax_e, ax_n = fig.subplots(2, 1, sharex=True)
    for ax, col, label in ((ax_e, "eta_eff", "eta_eff"), (ax_n, "N1", "N1")):
        x = np.asarray(ts[col], float)
        ax.plot(t, x, color="0.6", lw=0.8, marker="." if t.size == 1 else None,
                label=label)
        ta, mean, err = running_average(t, x, t_from)
        start = ta[0] if ta.size else t_from
        ax.plot(ta, mean, color="C0", lw=1.5, label=f"running average from t = {start:.3g}")
        ok = np.isfinite(err)
        ax.fill_between(ta[ok], (mean - err)[ok], (mean + err)[ok], color="C0", alpha=0.25,
                        label="+- one standard error (batch means)")
        ax.axvline(t_from, color="0.3", ls=":", lw=0.8)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    ax_e.legend(fontsize=8, loc="best")
    ax_n.set_xlabel("t")
    fig.tight_layout()
    out = rd / PLOTS
    out.mkdir(exist_ok=True)
    return _save(fig, out / "rheology.png")
