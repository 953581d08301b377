"""Tests of the linear solvers (almansi.solve.interface, .superlu, .pardiso) and the
fill-reducing orderings (almansi.solve.ordering) on generated saddle-point systems."""
import builtins

import numpy as np
import pytest
import scipy.sparse as sp
import builders

from almansi.solve import interface
from almansi.solve import ordering as orderings
from almansi.solve.interface import LinearSolverError, make_solver
from almansi.solve.ordering import nested_dissection
from almansi.config.registry import LINEAR_SOLVERS, UnknownName


def _diff(m, h):
    """(m-1) x m forward difference."""
    return sp.diags([-np.ones(m - 1), np.ones(m - 1)], [0, 1], shape=(m - 1, m)) / h


def _lap1(m, h):
    return sp.diags([-np.ones(m - 1), 2 * np.ones(m), -np.ones(m - 1)], [-1, 0, 1]) / h**2


def _conv1(m, h):
    return sp.diags([-np.ones(m - 1), np.ones(m - 1)], [-1, 1], shape=(m, m)) / (2 * h)


def stokes_mac(m, convection=3.0, pinned=True, seed=0, scale=1.0):
    """Staggered-grid (MAC) Oseen system on the unit square, m x m pressure cells.

    [[A, B^T], [B, 0]]: A = -Laplacian + convection for each velocity component
    (non-symmetric values), B the discrete divergence; boundary-face velocities get
    identity rows (kept in the pattern as stored zeros), one pressure row is pinned.
    ``scale`` multiplies the convection values only (same pattern).
    """
    h = 1.0 / m
    I = sp.identity
    # u on vertical faces: (m+1) x-positions, m y-positions; index = j*(m+1) + i
    Au = sp.kron(I(m), _lap1(m + 1, h)) + sp.kron(_lap1(m, h), I(m + 1)) \
        + convection * scale * sp.kron(I(m), _conv1(m + 1, h))
    Av = sp.kron(I(m + 1), _lap1(m, h)) + sp.kron(_lap1(m + 1, h), I(m)) \
        + convection * scale * sp.kron(_conv1(m + 1, h), I(m))
    Bx = sp.kron(I(m), _diff(m + 1, h))          # m*m x (m+1)*m
    By = sp.kron(_diff(m + 1, h), I(m))          # m*m x m*(m+1)
    rng = np.random.default_rng(seed)
    A = sp.block_diag([Au, Av]).tocsr()
    A = A + sp.diags(rng.uniform(0.0, 0.1, A.shape[0]))     # keeps values generic
    B = sp.hstack([Bx, By]).tocsr()
    K = sp.bmat([[A, B.T], [B, None]], format="csr")
    n = K.shape[0]
    nu = (m + 1) * m
    iu = np.arange(nu)
    bnd_u = iu[(iu % (m + 1) == 0) | (iu % (m + 1) == m)]
    iv = np.arange(nu)
    bnd_v = nu + iv[(iv // m == 0) | (iv // m == m)]
    rows = np.concatenate([bnd_u, bnd_v] + ([[2 * nu]] if pinned else []))
    # add an explicit diagonal everywhere (zero on the pressure block), then replace rows
    K = (K + sp.csr_matrix((np.full(n, 1e-300), (np.arange(n), np.arange(n))),
                           shape=(n, n))).tocsr()
    K.sort_indices()
    K.data[np.abs(K.data) < 1e-200] = 0.0
    rowid = np.repeat(np.arange(n), np.diff(K.indptr))
    mask = np.isin(rowid, rows)
    K.data[mask] = 0.0
    K.data[mask & (K.indices == rowid)] = 1.0
    return K


@pytest.fixture(scope="module")
def system():
    return stokes_mac(24)


def _rel(A, x, b):
    return np.linalg.norm(A @ x - b) / np.linalg.norm(b)


def test_generated_system_is_a_saddle_point(system):
    A = system
    assert abs(A - A.T).max() > 1e-3                     # non-symmetric values
    d = A.diagonal()
    assert np.count_nonzero(d == 0) >= 24 * 24 - 1        # zero pressure diagonal
    S = sp.csr_matrix((np.ones(A.nnz), A.indices, A.indptr), shape=A.shape)
    assert (S != S.T).nnz == 0                            # structurally symmetric


def test_registry_names_match_case_file_choices():
    assert tuple(interface.linear_solvers.names()) == LINEAR_SOLVERS


@pytest.mark.parametrize("ordering", ["auto", "nd", "colamd", "rcm", "natural"])
def test_superlu_solves_saddle_point(system, ordering):
    A = system
    solver = make_solver("superlu", precision="double", ordering=ordering)
    lu = solver.factor(A)
    rng = np.random.default_rng(1)
    b = rng.standard_normal(A.shape[0])
    x = lu.solve(b)
    assert x.shape == b.shape
    assert _rel(A, x, b) < 1e-9
    x_ref = sp.linalg.spsolve(A.tocsc(), b)
    assert np.allclose(x, x_ref, rtol=1e-7, atol=1e-9 * np.abs(x_ref).max())
    B = rng.standard_normal((A.shape[0], 3))
    X = lu.solve(B)
    assert X.shape == B.shape
    for k in range(3):
        assert _rel(A, X[:, k], B[:, k]) < 1e-9
    assert lu.n_solve == 2 and lu.n_factor == 1
    assert lu.nnz_factor > A.nnz // 2
    assert lu.factor_seconds > 0 and lu.solve_seconds > 0


def test_nd_ordering_is_a_permutation_and_reduces_fill():
    A = stokes_mac(40)
    S = orderings.symmetric_structure(A)
    perm = nested_dissection(S)
    n = A.shape[0]
    assert perm.shape == (n,)
    assert np.array_equal(np.sort(perm), np.arange(n))
    fills = {}
    for ordering in ("nd", "natural"):
        lu = make_solver("superlu", precision="double", ordering=ordering).factor(A)
        fills[ordering] = lu.nnz_factor
        b = np.ones(n)
        assert _rel(A, lu.solve(b), b) < 1e-9
    assert fills["nd"] < 0.6 * fills["natural"]


def test_nd_ordering_disconnected_and_tiny_graphs():
    # two disconnected grids and isolated vertices
    g = sp.kron(sp.identity(2), sp.diags([1.0, 1.0], [-1, 1], shape=(30, 30))).tocsr()
    S = sp.block_diag([g, sp.csr_matrix((5, 5))]).tocsr()
    S = ((S + S.T) != 0).astype(np.int8).tocsr()
    for leaf in (1, 4, 64):
        perm = nested_dissection(S, leaf_size=leaf)
        assert np.array_equal(np.sort(perm), np.arange(S.shape[0]))
    assert nested_dissection(sp.csr_matrix((0, 0))).shape == (0,)
    assert np.array_equal(nested_dissection(sp.csr_matrix((1, 1))), [0])


def test_pymetis_ordering_is_optional(system, monkeypatch):
    real_import = builtins.__import__

    def no_pymetis(name, *args, **kwargs):
        if name == "pymetis":
            raise ImportError("no pymetis")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pymetis)
    perm, used = orderings.fill_reducing_ordering(system, "auto")
    assert used == "nd"
    assert np.array_equal(np.sort(perm), np.arange(system.shape[0]))
    with pytest.raises(LinearSolverError, match="pymetis"):
        orderings.fill_reducing_ordering(system, "metis")
    lu = make_solver("superlu", precision="double").factor(system)
    assert lu.ordering == "nd"


def test_refactor_same_pattern_new_values_and_ordering_reuse(system):
    A1 = system
    A2 = stokes_mac(24, scale=-2.5, seed=7)          # same pattern, other values
    assert np.array_equal(A1.indices, A2.indices) and np.array_equal(A1.indptr, A2.indptr)
    assert abs(A1 - A2).max() > 1e-3
    solver = make_solver("superlu", precision="double", ordering="nd")
    lu = solver.factor(A1)
    assert solver.n_orderings == 1 and lu.ordering_seconds > 0
    b = np.arange(A1.shape[0], dtype=float)
    x1 = lu.solve(b)
    assert _rel(A1, x1, b) < 1e-9
    lu.refactor(A2)
    x2 = lu.solve(b)
    assert _rel(A2, x2, b) < 1e-9
    assert not np.allclose(x1, x2)
    assert lu.n_factor == 2 and lu.n_refactor == 1 and lu.n_solve == 2
    # a fresh factorization on the same pattern reuses the cached ordering
    lu2 = solver.factor(A2.copy())
    assert solver.n_orderings == 1 and solver.cache_hits >= 1
    assert lu2.ordering_seconds == 0.0
    assert np.allclose(lu2.solve(b), x2, rtol=1e-8, atol=1e-10 * np.abs(x2).max())
    # a different pattern gets its own ordering
    A3 = stokes_mac(20)
    lu.refactor(A3)
    assert solver.n_orderings == 2
    b3 = np.ones(A3.shape[0])
    assert _rel(A3, lu.solve(b3), b3) < 1e-9


def test_bad_pivots_fall_back_and_are_remembered():
    # a zero pivoting threshold and no scaling on a tiny-diagonal matrix: the residual
    # check must catch the instability and refactor with partial pivoting
    n = 200
    rng = np.random.default_rng(3)
    A = sp.random(n, n, density=0.05, random_state=4, format="csr") \
        + sp.diags(1e-14 * rng.uniform(1, 2, n))
    A = (A + sp.diags(np.ones(n - 1), 1)).tocsr()   # keep it nonsingular
    solver = make_solver("superlu", precision="double", ordering="nd", diag_pivot_thresh=0.0,
                         scale=0)
    lu = solver.factor(A)
    b = rng.standard_normal(n)
    x = lu.solve(b)
    assert _rel(A, x, b) < 1e-8
    assert lu.ordering == "colamd" and lu.n_factor == 2
    lu_again = solver.factor(A)
    assert lu_again.ordering == "colamd"


def test_singular_matrix_raises(system):
    A = system.tolil()
    A[5, :] = 0.0
    A = A.tocsr()
    A.eliminate_zeros()
    with pytest.raises(LinearSolverError, match="singular"):
        lu = make_solver("superlu", precision="double").factor(A)
        lu.solve(np.ones(A.shape[0]))
    # numerically singular: pressure not pinned (constant pressure mode)
    K = stokes_mac(16, pinned=False)
    with pytest.raises(LinearSolverError, match="singular"):
        lu = make_solver("superlu", precision="double").factor(K)
        lu.solve(np.random.default_rng(0).standard_normal(K.shape[0]))


def test_bad_inputs(system):
    with pytest.raises(LinearSolverError):
        make_solver("superlu", precision="double").factor(sp.csr_matrix((3, 4)))
    with pytest.raises(LinearSolverError):
        make_solver("superlu", precision="double", ordering="amd")
    lu = make_solver("superlu", precision="double").factor(system)
    with pytest.raises(LinearSolverError):
        lu.solve(np.ones(3))
    # CSC and integer input are converted
    lu = make_solver("superlu", precision="double").factor(
        sp.identity(5, dtype=int, format="csc"))
    assert np.allclose(lu.solve(np.arange(5.0)), np.arange(5.0))


def test_unknown_name_lists_valid_names():
    with pytest.raises(UnknownName) as exc:
        make_solver("superlú")
    msg = str(exc.value)
    assert "superlu" in msg and "pardiso" in msg and "did you mean 'superlu'" in msg


def test_pardiso_missing_gives_install_hint(monkeypatch):
    real_import = builtins.__import__

    def no_pypardiso(name, *args, **kwargs):
        if name.startswith("pypardiso"):
            raise ImportError("No module named 'pypardiso'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pypardiso)
    with pytest.raises(LinearSolverError, match=r"pip install 'almansi\[pardiso\]'"):
        make_solver("pardiso")


def test_pardiso_backend(system):
    pytest.importorskip("pypardiso")
    A1 = system
    A2 = stokes_mac(24, scale=-2.5, seed=7)
    solver = make_solver("pardiso")
    lu = solver.factor(A1)
    b = np.random.default_rng(2).standard_normal(A1.shape[0])
    assert _rel(A1, lu.solve(b), b) < 1e-9
    B = np.stack([b, 2 * b], axis=1)
    X = lu.solve(B)
    assert X.shape == B.shape and _rel(A1, X[:, 1], B[:, 1]) < 1e-9
    lu.refactor(A2)
    assert _rel(A2, lu.solve(b), b) < 1e-9
    assert lu.n_factor == 2 and lu.n_refactor == 1 and lu.nnz_factor > 0
    lu2 = solver.factor(A2)
    assert solver.n_orderings == 1 and lu2.ordering_seconds == 0.0
    assert _rel(A2, lu2.solve(b), b) < 1e-9
    K = stokes_mac(16, pinned=False)
    with pytest.raises(LinearSolverError, match="singular"):
        solver.factor(K).solve(np.random.default_rng(0).standard_normal(K.shape[0]))


def _grid(m):
    """The 9-point graph of an m x m grid as a diagonally dominant matrix, and its points."""
    S, xy = builders.grid_graph(m)
    return (sp.identity(m * m) * 9.0 - S.astype(float)).tocsr(), xy


def _stokes_solid_jacobian(Re: float, nodes: int = 48):
    """The Newton matrix of a lone elastic particle one step into a developed shear
    flow, and the problem's ordering hints."""
    import tomllib

    from almansi.config import case_from_dict
    from almansi.simulation import Simulation
    from tiny import tiny_case

    d = tomllib.loads(tiny_case(0.02))
    d["flow"]["Re"] = Re
    d["mesh"]["surface_nodes"] = nodes
    d["channel"]["initial_flow"] = "shear"
    sim = Simulation(case_from_dict(d))
    sim.advance_to(0.01)
    st, prob = sim.state, sim.problem
    c = sim.stepper.coeffs(sim.dt, st.dt_prev)
    A, _ = prob.assemble(st.U, st.t, c[0], c[1] * st.U + c[2] * st.U_prev, vertices=st.X)
    return A, prob


def _factor_with(A, **hints):
    solver = make_solver("superlu", precision="double", ordering="metis")
    solver.set_coordinates(**hints)
    lu = solver.factor(A)
    off = int(np.count_nonzero(lu._lu.perm_r != np.arange(A.shape[0])))
    return lu, off


def test_ordering_hints_keep_stokes_solid_pivots_on_the_diagonal():
    """At Re = 0 a solid velocity's own row has no diagonal (no inertia, no viscosity):
    the hints (a node's velocity, stress and pressure kept together in METIS's quotient
    graph, stress before velocity before pressure in every chain) must keep the pivots
    on the diagonal where METIS on the plain graph does not; with inertia there are no
    groups and the ordering is METIS's own."""
    from almansi.solve import regularize

    A, prob = _stokes_solid_jacobian(0.0)
    hints = prob.ordering_hints()
    assert set(hints) == {"xy", "priority", "groups"}
    lu_h, off_h = _factor_with(A, **hints)
    lu_x, off_x = _factor_with(A, xy=hints["xy"])
    b = np.ones(A.shape[0])
    assert _rel(A, lu_h.solve(b), b) < 1e-8
    assert off_h < 0.3 * off_x                  # measured: 146 against 722
    pos, val = regularize.stokes_shift(prob)    # the matrix a run factors
    P = A.copy()
    P.data[pos] += val
    _, off_hp = _factor_with(P, **hints)
    _, off_xp = _factor_with(P, xy=hints["xy"])
    assert off_hp == 0 and off_xp > 20          # measured: 0 and 57
    A1, prob1 = _stokes_solid_jacobian(0.125)
    hints1 = prob1.ordering_hints()
    assert "groups" not in hints1
    lu_h1, _ = _factor_with(A1, **hints1)
    lu_x1, _ = _factor_with(A1, xy=hints1["xy"])
    assert lu_h1.nnz_factor == lu_x1.nnz_factor


def test_priority_orders_each_block_and_groups_stay_together():
    """With a priority the ordering is still a permutation, each block of the nested
    dissection lists its unknowns by increasing priority, and the unknowns of a group
    are eliminated next to each other within their block."""
    A, xy = _grid(24)
    n = A.shape[0]
    S = orderings.symmetric_structure(A)
    rng = np.random.default_rng(1)
    priority = rng.integers(0, 3, n)
    groups = np.arange(n) // 2                        # pairs of neighbouring points
    for order in (nested_dissection(S, priority=priority, groups=groups),):
        assert np.array_equal(np.sort(order), np.arange(n))
        pos = np.empty(n, int)
        pos[order] = np.arange(n)
        # members of a pair with equal priority are adjacent; otherwise the
        # lower priority comes first
        a, b = np.arange(0, n, 2), np.arange(1, n, 2)
        same = priority[a] == priority[b]
        assert np.all(np.abs(pos[a] - pos[b])[same] == 1)
        lo = np.where(priority[a] < priority[b], pos[a], pos[b])[~same]
        hi = np.where(priority[a] < priority[b], pos[b], pos[a])[~same]
        assert np.all(lo < hi)


def test_single_precision_factors_solve_to_their_accuracy():
    """On an almansi Newton matrix single-precision factors are kept and solve to far
    better than the 1e-2 they must reach."""
    A, prob = _stokes_solid_jacobian(0.125)
    b = np.random.default_rng(5).standard_normal(A.shape[0])
    s1 = make_solver("superlu", precision="single")
    s2 = make_solver("superlu", precision="double")
    for s in (s1, s2):
        s.set_coordinates(**prob.ordering_hints())
    lu1, lu2 = s1.factor(A), s2.factor(A)
    x1, x2 = lu1.solve(b), lu2.solve(b)
    assert lu1.precision == "single" and lu2.precision == "double"
    assert 0 < np.max(np.abs(x1 - x2)) <= 1e-4 * np.max(np.abs(x2))
    assert np.array_equal(lu1.solve(b), x1)        # every solve the same function of b


def _shifted_neumann(shift, n=40):
    A = sp.diags([np.full(n - 1, -1.0), np.full(n, 2.0), np.full(n - 1, -1.0)],
                 [-1, 0, 1]).tolil()
    A[0, 0] = 1.0 + shift
    A[n - 1, n - 1] = 1.0
    return A.tocsr(), np.linspace(-1.0, 1.0, n)


@pytest.mark.parametrize("shift", [1e-10, 1e-7])
def test_single_precision_falls_back_to_double_when_float32_is_not_enough(shift):
    """A Neumann Laplacian shifted at one end: singular once rounded to float32 (1e-10),
    or so ill-conditioned that the float32 solve is about 10% off (1e-7).  Either way
    the matrix is factored in double and solved accurately."""
    A, b = _shifted_neumann(shift)
    solver = make_solver("superlu", precision="single", ordering="natural", scale=0)
    lu = solver.factor(A)
    x = lu.solve(b)
    assert lu.precision == "double"
    assert _rel(A, x, b) < 1e-6
    with pytest.raises(LinearSolverError, match="precision"):
        make_solver("superlu", precision="half")


def test_single_precision_keeps_a_float32_error_below_its_threshold():
    """At a shift of 1e-6 the float32 solve is good to about 4e-3: above the former
    threshold (1e-3), below SINGLE_RTOL = 1e-2, so the single factors are kept (the
    error only slows the modified Newton iteration by that much)."""
    from almansi.solve.superlu import SINGLE_RTOL
    A, b = _shifted_neumann(1e-6)
    x_ref = make_solver("superlu", precision="double", ordering="natural",
                        scale=0).factor(A).solve(b)
    lu = make_solver("superlu", precision="single", ordering="natural", scale=0).factor(A)
    x = lu.solve(b)
    err = np.abs(x - x_ref).max() / np.abs(x_ref).max()
    assert SINGLE_RTOL == 1e-2
    assert lu.precision == "single"
    assert 1e-3 < err < SINGLE_RTOL
    strict = make_solver("superlu", precision="single", ordering="natural", scale=0,
                         single_rtol=1e-3).factor(A)
    strict.solve(b)
    assert strict.precision == "double"


def test_single_precision_newton_reaches_the_same_state():
    """The modified Newton iteration with single-precision factors converges to the state
    the double ones give (the residual is double either way): same steps, D to 1e-7."""
    import tomllib

    from almansi.config import case_from_dict
    from almansi.simulation import Simulation
    from tiny import tiny_case

    out = {}
    for prec in ("single", "double"):
        d = tomllib.loads(tiny_case(0.3))
        d["machine"] = {"factor_precision": prec}
        sim = Simulation(case_from_dict(d))
        assert sim.newton.linear.precision == prec
        sim.advance_to(0.3)
        out[prec] = (sim.state.step, sim.row(0.0)["p0_D"], sim.state.U)
    assert out["single"][0] == out["double"][0]
    assert abs(out["single"][1] - out["double"][1]) < 1e-7
    U1, U2 = out["single"][2], out["double"][2]
    assert np.max(np.abs(U1 - U2)) < 1e-5 * (1 + np.max(np.abs(U2)))
