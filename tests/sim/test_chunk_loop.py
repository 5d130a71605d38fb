"""The compiled chunk loop stops at the first step the rollout cannot trust."""

import numpy as np
import pytest

from hocbf import QPStatus, simulate
from hocbf.core.compiled import CompileMode, find_compiler
from hocbf.paper.scenarios.registry import get_scenario
from hocbf.sim import chunk_loop
from hocbf.sim.compiled_step import Verdict, compile_step

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def _first_infeasible_chunk():
    sc = get_scenario("stress_moving_start")  # infeasible QPs from about 0.2 s
    flt, ctrl = sc.safety_filter("no_feasibility_constraint"), sc.controller()
    slow = simulate(sc.arm.system, ctrl, flt, x0=sc.x0, dt=sc.dt, duration=0.3)
    first = next(i for i, s in enumerate(slow.status) if s is not QPStatus.OPTIMAL)
    assert slow.status[first] is QPStatus.INFEASIBLE
    step = compile_step(sc.arm.system, ctrl, flt, sc.dt, CompileMode.VM)
    W = step.schedule(np.arange(first + 20) * sc.dt, None, flt._settings.copy())
    z0 = np.asarray(ctrl.initial_state(), dtype=float)
    step.compile(CompileMode.JIT, (sc.x0, z0, W[0]))
    assert step.jit
    return sc, step, W, z0, slow, first


def test_loop_stops_at_a_daqp_failure_and_reports_it_unverified_like_the_vm(monkeypatch):
    # without its fallback in C the loop hands a certified-infeasible step to Python
    monkeypatch.setattr(chunk_loop, "FALLBACK_IN_C", False)
    sc, step, W, z0, slow, first = _first_infeasible_chunk()
    (X, _, OUT), _ = step.chunk(len(W))(sc.x0, z0, W)
    (X_vm, _, OUT_vm), _ = step.chunk(len(W), vm=True)(sc.x0[None], z0[None], W)
    verdict = step.layout.take("verdict", OUT)[:, 0]
    verdict_vm = step.layout.take("verdict", OUT_vm)[:, 0]
    assert len(X) == first + 1  # nothing computed beyond the untrusted step
    assert verdict[-1] == verdict_vm[first] == Verdict.UNVERIFIED_QP
    assert not verdict[:-1].any() and not verdict_vm[:first].any()
    np.testing.assert_array_equal(X[:first], X_vm[:first])
    np.testing.assert_allclose(X[:first], slow.x[1 : first + 1], atol=1e-12)


def test_loop_goes_on_after_a_certified_infeasible_step_with_simulates_fallback():
    sc, step, W, z0, slow, first = _first_infeasible_chunk()
    (X, _, OUT), _ = step.chunk(len(W))(sc.x0, z0, W)
    verdict = step.layout.take("verdict", OUT)[:, 0]
    assert len(X) == len(W)  # the chunk did not stop there
    assert verdict[first] == Verdict.FALLBACK and not verdict[:first].any()
    np.testing.assert_allclose(X[: first + 1], slow.x[1 : first + 2], atol=1e-12)
    s_lv, worst = step.layout.take("least_violation", OUT)[first]
    assert worst == pytest.approx(slow.info["worst_violation"][first], abs=1e-12)
    assert worst <= s_lv + 1e-6 * max(1.0, s_lv)


def test_batch_threads_share_one_library_and_take_turns_on_python_steps(monkeypatch):
    from hocbf import rollout, rollout_batch

    # no fallback in C: the certified-infeasible steps run in Python
    monkeypatch.setattr(chunk_loop, "FALLBACK_IN_C", False)
    sc = get_scenario("stress_moving_start")  # every run has certified-infeasible steps
    flt, ctrl = sc.safety_filter("no_feasibility_constraint"), sc.controller()
    x0s = sc.x0 * np.array([[1.0] * 6, [1, 1, 1, 1.05, 1.05, 1.05], [1, 1, 1, 1.02, 1, 1]])
    kwargs = dict(dt=sc.dt, duration=0.5)
    batch = rollout_batch(sc.arm.system, ctrl, flt, x0s, threads=3, **kwargs)
    for x0, traj in zip(x0s, batch, strict=True):
        single = rollout(sc.arm.system, ctrl, flt, x0=x0, **kwargs)
        np.testing.assert_array_equal(traj.x, single.x)
        assert list(traj.status) == list(single.status)
        assert traj.metadata["rollout"]["python_steps"] > 0 and traj.metadata["rollout"]["jit"]
