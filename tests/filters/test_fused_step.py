"""The fused step (filters/fused_step.py: step, DAQP and verdict in one C call) gives what
the step, DAQP and the verdict called one by one from Python give: every status, u and
info entry, on states that reach every branch (optimal, infeasible, not active, overlap,
non-finite data)."""

import numpy as np
import pytest

import hocbf.filters.driver as driver_module
from hocbf import (
    HOCBF,
    EnergyBarrier,
    FeasibilityGuaranteedFilter,
    HOCBFFilter,
    InputBounds,
    Linear,
    QPStatus,
    Type2Filter,
)
from hocbf.core.compiled import find_compiler
from hocbf.errors import NonFiniteInputError
from hocbf.models import PlanarArm3, disc_obstacle, double_integrator

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")
ARM = PlanarArm3()


def pair(make, monkeypatch):
    """(fused, one call at a time) filters built by ``make``, each with its driver."""
    fused = make()
    fused._driver  # noqa: B018 (built while FUSED holds)
    monkeypatch.setattr(driver_module, "FUSED", False)
    plain = make()
    plain._driver  # noqa: B018
    monkeypatch.setattr(driver_module, "FUSED", True)
    assert fused._driver._fused is not None and plain._driver._fused is None
    return fused, plain


def same_results(fused, plain, states):
    """Every status, u and info entry equal (bitwise); returns the statuses seen."""
    seen = set()
    for x, u_nom in states:
        a, b = fused.solve(0.0, x, u_nom), plain.solve(0.0, x, u_nom)
        assert a.status is b.status
        np.testing.assert_array_equal(a.u, b.u)
        assert a.info.keys() == b.info.keys()
        for key, value in a.info.items():
            if isinstance(value, str | QPStatus):
                assert value == b.info[key], key
            else:
                np.testing.assert_array_equal(value, b.info[key], err_msg=key)
        seen.add(a.status)
    return seen


def arm_filters():
    bar = HOCBF(ARM.system, ARM.obstacle_barrier((-1.0, 2.0), 0.1), [Linear(14.0), Linear(4.0)])
    bounds = InputBounds([-1.0] * 3, [1.0] * 3)  # tight: many states are infeasible
    return {
        "QP (55)": lambda: FeasibilityGuaranteedFilter(
            ARM.system, EnergyBarrier(bar, 1.0), bounds, k_F0=1.85, compile="jit"
        ),
        "QP (13)": lambda: HOCBFFilter(ARM.system, bar, bounds, compile="jit"),
    }


def arm_states(n, seed):
    rng = np.random.default_rng(seed)
    q = np.array([0.45, 0.0, 0.6]) + rng.uniform(-0.6, 0.6, (n, 3))
    x = np.hstack([q, rng.uniform(-1.5, 1.5, (n, 3))])
    return [(xi, ui) for xi, ui in zip(x, rng.uniform(-3, 3, (n, 3)), strict=True)]


@pytest.mark.parametrize("name", ["QP (55)", "QP (13)"])
def test_arm_fused_equals_one_call_at_a_time(name, monkeypatch):
    fused, plain = pair(arm_filters()[name], monkeypatch)
    seen = same_results(fused, plain, arm_states(2000, 3))
    assert QPStatus.OPTIMAL in seen and len(seen) > 1  # the untrusted branch ran too


def test_non_finite_data_is_never_optimal(monkeypatch):
    fused, plain = pair(arm_filters()["QP (55)"], monkeypatch)
    huge = [(np.full(6, 1e200), np.zeros(3)), (np.array([0.4, 0, 0.6, 1e300, 0, 0]), np.ones(3))]
    seen = same_results(fused, plain, huge)
    assert QPStatus.OPTIMAL not in seen
    for flt in (fused, plain):
        with pytest.raises(NonFiniteInputError):
            flt.solve(0.0, np.array([np.nan, 0, 0, 0, 0, 0]), np.zeros(3))
        with pytest.raises(NonFiniteInputError):
            flt.solve(0.0, np.zeros(6), np.array([0.0, np.inf, 0.0]))


def test_type2_not_active_and_overlap(monkeypatch):
    system = double_integrator(2)
    bounds = InputBounds([-2.0, -2.0], [2.0, 2.0])

    def make():
        parts = [FeasibilityGuaranteedFilter(
            system, HOCBF(system, disc_obstacle(c, 0.3), [Linear(2.0), Linear(2.0)], f"d{i}"),
            bounds, compile="jit") for i, c in enumerate([(1.0, 0.0), (1.6, 0.0)])]  # fmt: skip
        return Type2Filter(parts, activation=[0.5, 0.5])

    fused, plain = pair(make, monkeypatch)
    rng = np.random.default_rng(5)
    states = [(np.r_[rng.uniform(0.0, 2.6), rng.uniform(-0.6, 0.6), rng.uniform(-1, 1, 2)],
               rng.uniform(-3, 3, 2)) for _ in range(2000)]  # fmt: skip
    seen = same_results(fused, plain, states)
    assert {QPStatus.OVERLAP, QPStatus.NOT_ACTIVE, QPStatus.OPTIMAL} <= seen


def test_remark2_search_is_a_conditional_in_the_c_step():
    """The step's instruction count holds Remark 2's search once, as a lazy part, and its
    C (the export's and the cache's) calls it under a branch on the fired flag."""
    from hocbf.core.compiled import library_path

    step = arm_filters()["QP (55)"]().step
    assert len(step.lazy_parts) == 1 and 0 < step.n_lazy_instructions < step.n_instructions
    source = library_path(step.function, find_compiler())[1]
    assert source.count("if (arg[0] ? casadi_to_int(*arg[0]) : 0)") == 1  # CasADi's Switch
