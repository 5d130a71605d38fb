"""FilterResult.info is decoded on first access, from copies of that step's data."""

import numpy as np

from hocbf import (
    HOCBF,
    FeasibilityGuaranteedFilter,
    HOCBFFilter,
    InputBounds,
    Linear,
    QPStatus,
    SlackHOCBFFilter,
)
from hocbf.filters.result import FilterResult
from hocbf.models import disc_obstacle, double_integrator

SYSTEM = double_integrator(2)
BARRIER = HOCBF(SYSTEM, disc_obstacle((1.0, 0.0), 0.4), [Linear(2.0), Linear(3.0)])
BOUNDS = InputBounds([-2, -2], [2, 2])
STATES = [
    (np.array([0.2, 0.1, 1.0, 0.0]), np.array([1.0, 0.0])),  # heading at the disc: active
    (np.array([-3.0, 2.0, 0.0, 0.0]), np.array([0.5, -0.5])),  # far away
    (np.array([0.0, 0.0, 3.0, 0.0]), np.array([2.0, 0.0])),  # too fast: infeasible QP (13)
]


def _filters():
    return [
        HOCBFFilter(SYSTEM, BARRIER, BOUNDS),
        FeasibilityGuaranteedFilter(SYSTEM, BARRIER, BOUNDS, k_F0=1.0),
        SlackHOCBFFilter(SYSTEM, BARRIER, BOUNDS),  # post diagnostics (the slack)
    ]


def test_info_read_late_equals_info_read_at_once():
    for flt in _filters():
        late = [flt.solve(0.0, x, u) for x, u in STATES]
        late_infos = [result.info for result in late]  # read only after every step ran
        for (x, u), info in zip(STATES, late_infos, strict=True):
            now = flt.solve(0.0, x, u).info
            assert info.keys() == now.keys()
            for key, value in now.items():
                assert _same(info[key], value), (type(flt).__name__, key)


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind == "f":
        return np.array_equal(a, b, equal_nan=True)
    return a.shape == b.shape and bool((a == b).all())


def test_the_three_states_reach_different_outcomes():
    # the first test only means something if the steps' info differ
    flt = HOCBFFilter(SYSTEM, BARRIER, BOUNDS)
    results = [flt.solve(0.0, x, u) for x, u in STATES]
    assert results[0].status is QPStatus.OPTIMAL and results[2].status is QPStatus.INFEASIBLE
    assert results[0].info["b"] != results[1].info["b"]


def test_info_is_a_dict_decoded_once():
    calls = []
    result = FilterResult.deferred(np.zeros(2), QPStatus.OPTIMAL, lambda: calls.append(1) or {})
    assert calls == []
    assert result.info is result.info and isinstance(result.info, dict)
    assert calls == [1]
    assert FilterResult(np.zeros(2), QPStatus.OPTIMAL).info == {}
