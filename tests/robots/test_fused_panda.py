"""The Panda's QP (55) (the bench's row): the fused C step equals the step, DAQP and the
verdict called one at a time, on 2,000 seeded states (tests/filters/test_fused_step.py)."""

import sys
from pathlib import Path

import numpy as np
import pytest

import hocbf
from hocbf.core.compiled import find_compiler
from hocbf.robots import Point, sphere_barriers

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")


def test_panda_fused_equals_one_call_at_a_time(panda, monkeypatch):
    sys.path.insert(0, str(Path(__file__).parents[1] / "filters"))
    from test_fused_step import pair, same_results

    lo, hi = panda.bounds.at(0.0)
    bounds = hocbf.InputBounds(0.4 * lo, 0.4 * hi)
    (h,) = sphere_barriers(panda, [Point("panda_tcp")], np.array([0.45, 0.0, 0.45]), 0.08)
    row = hocbf.HOCBF(panda.system, h, [hocbf.Linear(10.0), hocbf.Linear(10.0)], name="tool")
    energy = hocbf.EnergyBarrier(row, alpha_e=20.0, closed_form=True)
    make = lambda: hocbf.FeasibilityGuaranteedFilter(  # noqa: E731
        panda.system, energy, bounds, k_F0=1.0, compile="jit"
    )
    fused, plain = pair(make, monkeypatch)
    rng = np.random.default_rng(0)
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.8])
    states = [(np.r_[q0 + rng.uniform(-0.3, 0.3, 7), rng.uniform(-0.5, 0.5, 7)],
               rng.uniform(-5, 5, 7)) for _ in range(2000)]  # fmt: skip
    # near the sphere and fast: Remark 2 and infeasible QPs too
    states += [(np.r_[q0 + rng.uniform(-1.0, 1.0, 7), rng.uniform(-3, 3, 7)],
                rng.uniform(-80, 80, 7)) for _ in range(500)]  # fmt: skip
    seen = same_results(fused, plain, states)
    assert hocbf.QPStatus.OPTIMAL in seen
