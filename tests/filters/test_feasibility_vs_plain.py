"""On a wall approached at speed, QP (20) stays feasible and safe where QP (13) does not."""

import numpy as np

import hocbf
from hocbf.models import double_integrator


def run(make_filter):
    system = double_integrator(1)
    wall = hocbf.HOCBF(system, lambda x: 1.0 - x[0], [hocbf.Linear(3.0), hocbf.Linear(3.0)])
    flt = make_filter(system, wall, hocbf.InputBounds([-1.0], [1.0]))
    traj = hocbf.simulate(system, lambda t, x: [0.5], flt, x0=[0.0, 1.3], dt=1e-3, duration=3.0)
    return traj.count(hocbf.QPStatus.INFEASIBLE), float(np.min(1.0 - traj.x[:, 0]))


def test_plain_filter_goes_infeasible_and_crosses_the_wall():
    infeasible, min_b = run(hocbf.HOCBFFilter)
    assert infeasible > 1000 and min_b < -0.05


def test_feasibility_guaranteed_filter_stays_feasible_and_safe():
    infeasible, min_b = run(lambda s, w, b: hocbf.FeasibilityGuaranteedFilter(s, w, b, k_F0=1.0))
    assert infeasible == 0 and min_b > 0
