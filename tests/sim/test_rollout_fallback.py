"""Certified-infeasible steps in the compiled rollout: the C loop's least-violation
fallback against simulate's Python path (statuses, counts, reasons, x, u, violation), and
the steps it must still hand to Python (a failed check, the C fallback off, raise)."""

import casadi as ca
import numpy as np
import pytest

import hocbf
from hocbf import InfeasibleQPError, QPStatus
from hocbf.core.compiled import find_compiler
from hocbf.paper.scenarios.registry import get_scenario
from hocbf.sim import chunk_loop, compiled_step

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")

# case 1 started moving at |u| <= 1 N m: the HOCBF QP goes infeasible 59 times in 4 s
SCENARIO, METHOD = "stress_moving_start", "no_feasibility_constraint"


def run(loop, **kwargs):
    sc = get_scenario(SCENARIO)
    flt = sc.safety_filter(METHOD)  # a new filter: a loop compiled for this test
    return loop(sc.arm.system, sc.controller(), flt, x0=sc.x0, dt=sc.dt, duration=sc.duration,
                **kwargs)  # fmt: skip


@pytest.fixture(scope="module")
def reference():
    return run(hocbf.simulate)


def assert_same_run(traj, ref):
    assert list(traj.status) == list(ref.status)
    assert np.abs(traj.x - ref.x).max() <= 1e-8
    assert np.abs(traj.u - ref.u).max() <= 1e-8
    infeasible = np.array([s is QPStatus.INFEASIBLE for s in ref.status])
    assert infeasible.sum() == traj.count(QPStatus.INFEASIBLE) == ref.count(QPStatus.INFEASIBLE)
    for key in ("fallback", "qp_status"):
        assert list(traj.info[key][infeasible]) == list(ref.info[key][infeasible])
    assert list(traj.info["solver_reason"][infeasible]) == list(
        ref.info["solver_reason"][infeasible]
    )
    assert np.isnan(traj.info["residual"][infeasible]).all()
    worst = traj.info["worst_violation"] - ref.info["worst_violation"]
    assert np.abs(worst).max() <= 1e-9
    return int(infeasible.sum())


def test_certified_infeasible_steps_stay_in_c_and_equal_simulate(reference):
    traj = run(hocbf.rollout, compile="jit")
    n_infeasible = assert_same_run(traj, reference)
    meta = traj.metadata["rollout"]
    assert n_infeasible == 59
    assert meta["compiled_fallbacks"] == n_infeasible
    assert meta["python_steps"] == 0


def test_failed_relaxed_check_hands_the_step_to_python(reference, monkeypatch):
    # a relaxed point that violates by 1 more than it does fails the s <= s_lv + tol check
    real = compiled_step.violation_function

    def shifted(nz, k, symbols=ca.SX):
        fn = real(nz, k, symbols)
        args = [symbols.sym(f"a{i}", fn.sparsity_in(i)) for i in range(fn.n_in())]
        return ca.Function("shifted", args, [fn.call(args)[0] + 1.0])

    monkeypatch.setattr(compiled_step, "violation_function", shifted)
    traj = run(hocbf.rollout, compile="jit")
    assert_same_run(traj, reference)
    meta = traj.metadata["rollout"]
    assert meta["compiled_fallbacks"] == 0
    assert meta["python_reasons"]["unverified_qp"] >= 1
    assert meta["python_steps"] >= 59


def test_without_the_fallback_in_c_the_steps_go_to_python(reference, monkeypatch):
    monkeypatch.setattr(chunk_loop, "FALLBACK_IN_C", False)
    hocbf.sim.rollout._CACHE.clear()
    traj = run(hocbf.rollout, compile="jit")
    assert_same_run(traj, reference)
    assert traj.metadata["rollout"]["compiled_fallbacks"] == 0


def test_raise_policy_still_raises_at_simulates_step():
    with pytest.raises(InfeasibleQPError) as compiled:
        run(hocbf.rollout, compile="jit", on_infeasible="raise")
    with pytest.raises(InfeasibleQPError) as python:
        run(hocbf.simulate, on_infeasible="raise")
    assert str(compiled.value) == str(python.value)
