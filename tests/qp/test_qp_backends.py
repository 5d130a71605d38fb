"""Every installed backend, through solve_qp, on problems whose answers are known by hand."""

import os
import subprocess
import sys

import numpy as np
import pytest

from hocbf.errors import SolverNotInstalledError
from hocbf.qp import (
    PRIMAL_TOL,
    QP,
    SOLVERS,
    QPStatus,
    UnknownSolverError,
    available_solvers,
    backends,
    solve_qp,
)

INSTALLED = available_solvers()
per_backend = pytest.mark.parametrize("solver", INSTALLED)


def _box2(lower, upper):
    return np.array(lower, dtype=float), np.array(upper, dtype=float)


@per_backend
def test_projection_onto_half_space_and_box_matches_hand_solution(solver):
    # min 1/2 |u - (1, 0)|^2  s.t.  u1 + u2 >= 1,  u in [-1, 0.5] x [-1, 2].
    # KKT by hand: u1 = 0.5 (upper bound, multiplier 1), u2 = 0.5 (row, multiplier 0.5).
    lower, upper = _box2([-1, -1], [0.5, 2])
    qp = QP.checked(np.eye(2), [-1.0, 0.0], [[1.0, 1.0]], [1.0], lower, upper)
    sol = solve_qp(qp, solver)
    assert sol.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(sol.u, [0.5, 0.5], atol=1e-5)


@per_backend
def test_interior_optimum_with_coupled_cost_is_the_unconstrained_minimiser(solver):
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    q = np.array([1.0, -1.0])
    qp = QP.checked(H, q, [[1.0, 0.0]], [-10.0], [-5.0, -5.0], [5.0, 5.0])
    sol = solve_qp(qp, solver)
    assert sol.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(sol.u, np.linalg.solve(H, -q), atol=1e-5)


@per_backend
def test_infeasible_row_and_box_is_certified_infeasible(solver):
    # u1 + u2 >= 3 cannot hold in [-1, 1]^2 (at most 2).
    qp = QP.checked(np.eye(2), [0.0, 0.0], [[1.0, 1.0]], [3.0], [-1, -1], [1, 1])
    sol = solve_qp(qp, solver)
    assert sol.status is QPStatus.INFEASIBLE
    assert sol.u is None


@per_backend
def test_single_point_feasible_set_is_solved_at_that_point(solver):
    # u1 + u2 >= 2 in [-1, 1]^2 leaves only (1, 1): three constraints active in 2-D.
    # Observed: the active-set solvers (daqp, quadprog) land on it exactly; OSQP (with
    # polishing) to ~1e-13 and Clarabel (interior point, no interior here) to ~1e-10,
    # both well inside PRIMAL_TOL, so every backend is OPTIMAL.
    qp = QP.checked(np.eye(2), [0.0, 0.0], [[1.0, 1.0]], [2.0], [-1, -1], [1, 1])
    sol = solve_qp(qp, solver)
    assert sol.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(sol.u, [1.0, 1.0], atol=1e-6)


@per_backend
def test_slightly_infeasible_set_is_never_reported_infeasible(solver):
    # u1 + u2 >= 2 + 1e-7 misses the box by 1e-7 < PRIMAL_TOL: feasible within tolerance.
    # Observed: daqp returns (1 + 5e-8, 1 + 5e-8) -> OPTIMAL; quadprog and osqp say
    # infeasible and clarabel stops with NumericalError -> FAILED. INFEASIBLE would be
    # wrong, since the certificate finds a point within tolerance.
    qp = QP.checked(np.eye(2), [0.0, 0.0], [[1.0, 1.0]], [2.0 + 1e-7], [-1, -1], [1, 1])
    sol = solve_qp(qp, solver)
    assert sol.status in (QPStatus.OPTIMAL, QPStatus.FAILED)
    if sol.status is QPStatus.OPTIMAL:
        assert sol.residual <= PRIMAL_TOL


@per_backend
def test_infeasible_by_ten_times_tolerance_is_certified_infeasible(solver):
    qp = QP.checked(np.eye(2), [0.0, 0.0], [[1.0, 1.0]], [2.0 + 1e-5], [-1, -1], [1, 1])
    assert solve_qp(qp, solver).status is QPStatus.INFEASIBLE


@per_backend
def test_no_rows_and_no_bounds_gives_the_unconstrained_minimiser(solver):
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    q = np.array([1.0, -1.0])
    sol = solve_qp(QP.checked(H, q), solver)
    assert sol.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(sol.u, np.linalg.solve(H, -q), atol=1e-5)


@per_backend
def test_no_rows_with_half_infinite_box_clips_only_the_bounded_coordinate(solver):
    # min 1/2 |u|^2 - 3 u1 + 3 u2 over u1 in [-1, 1], u2 free: u = (1, -3).
    qp = QP.checked(np.eye(2), [-3.0, 3.0], lower=[-1.0, -np.inf], upper=[1.0, np.inf])
    sol = solve_qp(qp, solver)
    assert sol.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(sol.u, [1.0, -3.0], atol=1e-5)


@per_backend
def test_several_rows_with_one_redundant_give_the_hand_solution(solver):
    # min 1/2 |u|^2  s.t.  u1 >= 1, u2 >= 2, u1 + u2 >= 0 (inactive): u = (1, 2).
    A = [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
    qp = QP.checked(np.eye(2), [0.0, 0.0], A, [1.0, 2.0, 0.0], [-5, -5], [5, 5])
    sol = solve_qp(qp, solver)
    assert sol.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(sol.u, [1.0, 2.0], atol=1e-5)


@per_backend
def test_three_variables_two_rows_match_quadratic_kkt_solution(solver):
    # Both rows active and the box inactive: u solves the KKT system
    # [H -A'; A 0] [u; lam] = [-q; c], checked to have lam >= 0 below.
    H = np.diag([2.0, 1.0, 1.5])
    q = np.array([1.0, -0.5, 2.0])
    A = np.array([[1.0, 1.0, 0.0], [0.0, -1.0, 2.0]])
    c = np.array([1.0, 1.0])
    kkt = np.block([[H, -A.T], [A, np.zeros((2, 2))]])
    u_lam = np.linalg.solve(kkt, np.concatenate((-q, c)))
    assert np.all(u_lam[3:] > 0)
    qp = QP.checked(H, q, A, c, -10 * np.ones(3), 10 * np.ones(3))
    sol = solve_qp(qp, solver)
    assert sol.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(sol.u, u_lam[:3], atol=1e-5)


@per_backend
def test_solution_names_its_solver(solver):
    qp = QP.checked(np.eye(1), [0.0])
    assert solve_qp(qp, solver).solver == solver


@pytest.mark.skipif("quadprog" not in INSTALLED, reason="quadprog is the reference")
def test_daqp_with_infinite_bounds_agrees_with_quadprog_on_random_problems():
    # DAQP is given +-inf as is (no mapping to 1e30); quadprog gets only finite sides.
    rng = np.random.default_rng(7)
    for _ in range(200):
        n, k = int(rng.integers(1, 5)), int(rng.integers(0, 4))
        M = rng.normal(size=(n, n))
        lower = np.where(rng.random(n) < 0.4, -np.inf, -rng.uniform(0.5, 2, n))
        upper = np.where(rng.random(n) < 0.4, np.inf, rng.uniform(0.5, 2, n))
        H = M @ M.T + 0.1 * np.eye(n)
        A, c = rng.normal(size=(k, n)), rng.normal(size=k)
        qp = QP.checked(H, 3 * rng.normal(size=n), A, c, lower, upper)
        ours, ref = solve_qp(qp, "daqp"), solve_qp(qp, "quadprog")
        assert ours.status is ref.status
        if ref.status is QPStatus.OPTIMAL:
            np.testing.assert_allclose(ours.u, ref.u, atol=1e-6)


def test_unknown_solver_name_lists_the_valid_names():
    qp = QP.checked(np.eye(1), [0.0])
    with pytest.raises(UnknownSolverError) as info:
        solve_qp(qp, "gurobi")
    assert isinstance(info.value, ValueError)
    assert "unknown solver 'gurobi'; valid names are daqp, quadprog, osqp, clarabel" in str(
        info.value
    )


def test_missing_optional_backend_raises_with_pip_hint(monkeypatch):
    # A None entry in sys.modules makes `import quadprog` raise ImportError.
    monkeypatch.setitem(sys.modules, "quadprog", None)
    qp = QP.checked(np.eye(1), [0.0])
    with pytest.raises(SolverNotInstalledError) as info:
        solve_qp(qp, "quadprog")
    assert isinstance(info.value, ImportError)
    assert str(info.value).startswith(
        "solver 'quadprog' needs the optional package quadprog: pip install 'hocbf[quadprog]'"
    )


def test_available_solvers_leaves_out_a_missing_backend(monkeypatch):
    monkeypatch.setitem(sys.modules, "osqp", None)
    assert "osqp" not in available_solvers()
    assert "daqp" in available_solvers()


def test_available_solvers_is_a_subset_of_the_known_names_in_order():
    assert [name for name in SOLVERS if name in INSTALLED] == INSTALLED


def test_importing_the_qp_layer_imports_no_optional_backend():
    code = (
        "import sys, hocbf.qp; "
        "print(sorted(m for m in ('quadprog', 'osqp', 'clarabel') if m in sys.modules))"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"


def test_daqp_adapter_flags_infeasible_without_a_point():
    qp = QP.checked(np.eye(1), [0.0], [[1.0]], [2.0], [-1.0], [1.0])
    raw = backends.solve_daqp(qp)
    assert (raw.u, raw.flag) == (None, backends.RawFlag.INFEASIBLE)
