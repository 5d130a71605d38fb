"""A compiled rollout records the same trajectory whether its horizon runs as one chunk
(each info column made from one block) or as many short chunks (written row block by
row block): statuses, every info column (key order, dtype, values) and the states."""

import numpy as np
import pytest

from hocbf import QPStatus, rollout
from hocbf.core.compiled import find_compiler
from hocbf.paper.scenarios.registry import get_scenario
from hocbf.sim import rollout as rollout_module
from hocbf.sim import rollout_run

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def run(name, method, duration):
    sc = get_scenario(name)
    return rollout(
        sc.arm.system, sc.controller(), sc.safety_filter(method), x0=sc.x0, dt=sc.dt,
        duration=duration, compile="jit",
    )  # fmt: skip


@pytest.mark.parametrize(
    ("name", "method", "duration", "visits"),
    [
        ("case1", "proposed", 0.3, {"OPTIMAL"}),
        ("case2", "proposed", 8.0, {"OPTIMAL", "NOT_ACTIVE", "OVERLAP"}),
        ("stress_moving_start", "no_feasibility_constraint", 4.0, {"OPTIMAL", "INFEASIBLE"}),
    ],
)
def test_one_chunk_and_many_short_chunks_record_the_same_trajectory(
    monkeypatch, name, method, duration, visits
):
    whole = run(name, method, duration)
    monkeypatch.setattr(rollout_run, "MAX_CHUNK", 7)
    monkeypatch.setattr(rollout_run, "FIRST_CHUNK", 7)
    parts = run(name, method, duration)
    assert {s.name for s in whole.status} == visits
    assert whole.metadata["rollout"]["python_steps"] == 0
    assert parts.metadata["rollout"] == {
        **whole.metadata["rollout"],
        "build_s": parts.metadata["rollout"]["build_s"],
    }
    for field in ("t", "x", "u", "u_nom"):
        np.testing.assert_array_equal(getattr(whole, field), getattr(parts, field))
    assert [s.name for s in whole.status] == [s.name for s in parts.status]
    assert list(whole.info) == list(parts.info)
    for key, column in whole.info.items():
        if key == "solve_s":
            continue
        other = parts.info[key]
        assert (column.dtype, column.shape) == (other.dtype, other.shape), key
        if column.dtype == object:
            assert column.tolist() == other.tolist(), key
        else:
            np.testing.assert_array_equal(column, other, err_msg=key)
    infeasible = whole.count(QPStatus.INFEASIBLE)
    assert infeasible == whole.metadata["rollout"]["compiled_fallbacks"]


def test_a_cached_loop_checks_each_new_controller_once(monkeypatch):
    # simulate's check of the controller's output size runs for every controller that
    # reaches a cached loop, except the one it was built (and checked) with
    sc = get_scenario("case1")
    flt = sc.safety_filter("proposed")
    calls = []
    real = rollout_module._check_controller
    monkeypatch.setattr(
        rollout_module, "_check_controller", lambda *a: calls.append(a[1]) or real(*a)
    )
    first, second = sc.controller(), sc.controller()  # equal gains: one cached loop
    for ctrl in (first, first, second, second, first):
        rollout(sc.arm.system, ctrl, flt, x0=sc.x0, dt=sc.dt, duration=0.01, compile="jit")
    assert calls == [first, second, second]
