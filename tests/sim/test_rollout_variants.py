"""The compiled rollout runs the issue-14 variants as simulate does."""

import dataclasses

import numpy as np
import pytest

from hocbf import rollout, simulate
from hocbf.paper.scenarios.registry import get_scenario


@pytest.mark.parametrize(
    "method", ["proposed_exact_k_F", "proposed_row_b_F", "proposed_smooth_b_F"]
)
def test_variant_rollout_matches_simulate(method):
    sc = dataclasses.replace(get_scenario("stress_moving_start"), compile="vm")
    kwargs = dict(x0=sc.x0, dt=sc.dt, duration=0.4)
    fast = rollout(sc.arm.system, sc.controller(), sc.safety_filter(method), compile="vm", **kwargs)
    slow = simulate(sc.arm.system, sc.controller(), sc.safety_filter(method), **kwargs)
    assert np.abs(fast.x - slow.x).max() <= 1e-8
    assert [s.name for s in fast.status] == [s.name for s in slow.status]
    assert list(fast.info["k_F_rule"]) == list(slow.info["k_F_rule"])
    np.testing.assert_array_equal(fast.info["weakened"], slow.info["weakened"])
    np.testing.assert_allclose(fast.info["k_F"], slow.info["k_F"], rtol=1e-7, atol=1e-9)
