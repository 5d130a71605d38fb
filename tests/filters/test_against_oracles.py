"""Each filter's one symbolic step against an independent NumPy oracle, step by step."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import feasibility_qp, plain_qp

import hocbf
from hocbf.filters.driver import interpret
from hocbf.filters.result import OnInfeasible
from hocbf.models import PlanarArm3, disc_obstacle, double_integrator
from hocbf.qp import QPStatus, solve_qp

DI = double_integrator(2)
DISCS = [((1.0, 0.0), 0.4), ((-0.5, 1.2), 0.3)]
BARRIERS = [
    hocbf.HOCBF(DI, disc_obstacle(c, r), [hocbf.Linear(2.0), hocbf.Linear(3.0)], f"disc{i}")
    for i, (c, r) in enumerate(DISCS)
]
BOX = hocbf.InputBounds([-2.0, -2.0], [2.0, 2.0])
vec = st.lists(st.floats(-3, 3), min_size=2, max_size=2).map(np.array)


def solved(qp, policy=OnInfeasible.FALLBACK):
    z, status = interpret(qp, solve_qp(qp, "daqp"), policy, {})
    return z, status


def assert_step(res, qp):
    z, status = solved(qp)
    assert res.status is status
    np.testing.assert_allclose(res.u, z[: len(res.u)], atol=1e-9)


@pytest.mark.parametrize("compile", ["vm", "auto"])
@pytest.mark.parametrize("adapt", [True, False])
def test_feasibility_filter_equals_the_oracle_on_the_double_integrator(compile, adapt):
    flt = hocbf.FeasibilityGuaranteedFilter(
        DI, BARRIERS[0], BOX, k_F0=0.5, adapt_k_F=adapt, compile=compile
    )
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(300):
        x = np.concatenate([rng.uniform(-1, 2, 2), rng.uniform(-2, 2, 2)])
        u_nom = rng.uniform(-3, 3, 2)
        res = flt.solve(0.0, x, u_nom)
        qp, want = feasibility_qp(flt, 0.0, x, u_nom)
        assert_step(res, qp)
        assert res.info["k_F_rule"] == want["k_F_rule"]
        assert res.info["remark2"] == want["remark2"]
        np.testing.assert_allclose(res.info["b_F"], want["b_F"], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(res.info["k_F"], want["k_F"], rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(res.info["delta"], want["delta"])
        seen.add((res.status, want["k_F_rule"], want["remark2"]))
    rules = {rule for _, rule, _ in seen}
    if adapt:  # the sample reaches every rule of (22), Remark 2 and infeasible steps
        assert {"reference", "sign_conflict", "box"} <= rules
        assert {fired for _, _, fired in seen} == {True, False}
    else:
        assert rules == {"fixed"}


def test_arm_energy_filter_equals_the_oracle():
    arm = PlanarArm3()
    bar = hocbf.HOCBF(
        arm.system, arm.obstacle_barrier((-1.0, 2.0), 0.1), [hocbf.Linear(14.0), hocbf.Linear(4.0)]
    )
    box = hocbf.InputBounds([-5.0] * 3, [5.0] * 3)
    flt = hocbf.FeasibilityGuaranteedFilter(arm.system, hocbf.EnergyBarrier(bar, 1.0), box, 1.85)
    rng = np.random.default_rng(2)
    for _ in range(200):
        q = np.array([0.45, 0, 0.6]) + rng.uniform(-0.6, 0.6, 3)
        x = np.concatenate([q, rng.uniform(-2, 2, 3)])
        u_nom = rng.uniform(-8, 8, 3)
        res = flt.solve(0.0, x, u_nom)
        qp, want = feasibility_qp(flt, 0.0, x, u_nom)
        assert_step(res, qp)
        assert res.info["k_F_rule"] == want["k_F_rule"]


def test_time_varying_bounds_are_read_at_every_step():
    bounds = hocbf.InputBounds.time_varying(
        lambda t: ([-1 - t] * 2, [1 + t] * 2), lambda t: ([-1.0] * 2, [1.0] * 2)
    )
    flt = hocbf.FeasibilityGuaranteedFilter(DI, BARRIERS[0], bounds)
    plain = hocbf.HOCBFFilter(DI, BARRIERS, bounds)
    x = np.array([0.3, 0.0, 1.75, 0.0])
    u_nom = np.array([3.0, 3.0])
    for t in (0.0, 0.5, 2.0):
        assert_step(flt.solve(t, x, u_nom), feasibility_qp(flt, t, x, u_nom)[0])
        assert_step(plain.solve(t, x, u_nom), plain_qp(BARRIERS, bounds, t, x, u_nom))


PLAIN = hocbf.HOCBFFilter(DI, BARRIERS, BOX)


@settings(max_examples=150, deadline=None)
@given(p=vec, v=vec, u_nom=vec)
def test_plain_filter_equals_the_oracle(p, v, u_nom):
    x = np.concatenate([p, v])
    res = PLAIN.solve(0.0, x, u_nom)
    assert_step(res, plain_qp(BARRIERS, BOX, 0.0, x, u_nom))
    np.testing.assert_allclose(res.info["b"], [b.value(x) for b in BARRIERS], rtol=1e-12)


def test_weighted_cost_equals_the_oracle():
    W = np.array([[4.0, 0.5], [0.5, 1.0]])
    flt = hocbf.HOCBFFilter(DI, BARRIERS, BOX, weight=W)
    rng = np.random.default_rng(7)
    for _ in range(100):
        x = np.concatenate([rng.uniform(-1, 2, 2), rng.uniform(-2, 2, 2)])
        u_nom = rng.uniform(-3, 3, 2)
        assert_step(flt.solve(0.0, x, u_nom), plain_qp(BARRIERS, BOX, 0.0, x, u_nom, weight=W))


def test_infinite_box_and_infeasible_steps_are_verified():
    free = hocbf.HOCBFFilter(DI, BARRIERS, hocbf.InputBounds([-np.inf] * 2, [np.inf] * 2))
    x = np.array([0.3, 0.0, 1.75, 0.0])
    assert_step(
        free.solve(0.0, x, [0.0, 0.0]), plain_qp(BARRIERS, free.bounds, 0.0, x, np.zeros(2))
    )
    boxed = hocbf.HOCBFFilter(DI, BARRIERS[0], BOX)
    res = boxed.solve(0.0, x, [0.0, 0.0])
    assert res.status is QPStatus.INFEASIBLE and res.info["fallback"]
    assert_step(res, plain_qp(BARRIERS[:1], BOX, 0.0, x, np.zeros(2)))


def test_returned_arrays_are_not_overwritten_by_the_next_step():
    flt = hocbf.FeasibilityGuaranteedFilter(DI, BARRIERS[0], BOX)
    first = flt.solve(0.0, np.array([0.0, 0.05, 1.0, 0.0]), [0.0, 0.0])
    kept = (first.u.copy(), first.info["psi"].copy(), first.info["b"].copy())
    flt.solve(0.0, np.array([-1.0, 1.0, -1.0, 0.5]), [1.0, -1.0])
    for now, then in zip((first.u, first.info["psi"], first.info["b"]), kept, strict=True):
        np.testing.assert_array_equal(now, then)


def test_bad_inputs_raise_clear_errors():
    flt = hocbf.FeasibilityGuaranteedFilter(DI, BARRIERS[0], BOX)
    with pytest.raises(hocbf.DimensionError, match=r"x must have shape \(4,\)"):
        flt.solve(0.0, np.zeros(3), [0.0, 0.0])
    with pytest.raises(hocbf.DimensionError, match=r"u_nom must have shape \(2,\)"):
        PLAIN.solve(0.0, np.zeros(4), [0.0])
    for bad in ([np.nan, 0.0], [np.inf, -np.inf]):
        with pytest.raises(ValueError, match="u_nom must be finite"):
            flt.solve(0.0, np.zeros(4) + 2, bad)
        with pytest.raises(ValueError, match="x must be finite"):
            PLAIN.solve(0.0, [np.nan, 0, 0, 0], [0.0, 0.0])
    a = flt.solve(0.0, [2.0, 2.0, 0.0, 0.0], [[0.1], [0.2]])  # lists and columns accepted
    np.testing.assert_allclose(a.u, [0.1, 0.2], atol=1e-9)


def test_other_solvers_solve_the_same_qp():
    x = np.array([0.0, 0.05, 1.0, 0.0])
    a = hocbf.FeasibilityGuaranteedFilter(DI, BARRIERS[0], BOX, solver="quadprog")
    b = hocbf.FeasibilityGuaranteedFilter(DI, BARRIERS[0], BOX)
    ra, rb = a.solve(0.0, x, [0.0, 0.0]), b.solve(0.0, x, [0.0, 0.0])
    assert ra.status is rb.status is QPStatus.OPTIMAL
    np.testing.assert_allclose(ra.u, rb.u, atol=1e-8)


def test_type2_overlap_matches_a_joint_qp_built_by_the_oracle():
    filters = [hocbf.FeasibilityGuaranteedFilter(DI, bar, BOX, k_F0=1.0) for bar in BARRIERS]
    flt = hocbf.Type2Filter(filters, activation=[50.0, 50.0])
    x, u_nom = np.array([0.2, 0.6, 0.3, 0.1]), np.array([1.0, -0.5])
    res = flt.solve(0.0, x, u_nom)
    assert res.status is QPStatus.OVERLAP
    qps = [feasibility_qp(f, 0.0, x, u_nom)[0] for f in filters]
    joint = hocbf.QP(qps[0].H, qps[0].q, np.vstack([p.A for p in qps]),
                     np.concatenate([p.c for p in qps]), qps[0].lower, qps[0].upper)  # fmt: skip
    z, status = solved(joint)
    assert res.info["qp_status"] is status
    np.testing.assert_allclose(res.u, z, atol=1e-9)


def test_compiled_says_whether_the_step_runs_as_c_code():
    from hocbf.core.compiled import find_compiler
    from hocbf.paper.scenarios.registry import get_scenario

    sc = get_scenario("case1")
    vm = dataclasses.replace(sc, compile="vm")
    assert not vm.safety_filter("proposed").compiled
    assert sc.safety_filter("proposed").compiled == (find_compiler() is not None)
