"""The smooth box term (core/smooth_box.py): never above eq. (18)'s b_F, within eps * sum r
below it, and smooth where eq. (18) kinks (finite differences)."""

import casadi as ca
import numpy as np
import pytest

from hocbf import HOCBF, EnergyBarrier, FeasibilityGuaranteedFilter, InputBounds, Linear
from hocbf.core.feasibility import FeasibilityConstraint, FeasibilityForm
from hocbf.core.smooth_box import smooth_abs
from hocbf.models import PlanarArm3, disc_obstacle, double_integrator

EPS = 0.05
ARM = PlanarArm3()


def b_F_fns(feas_kinked, feas_smooth):
    src = feas_kinked.source
    args = [src.system.x, src.delta, feas_kinked.lower, feas_kinked.upper]
    f0 = ca.Function("k", args, [feas_kinked.b_F_expr])
    s_args = [src.system.x, src.delta, feas_smooth.lower, feas_smooth.upper]
    f1 = ca.Function("s", s_args, [feas_smooth.b_F_expr])
    return f0, f1


def test_smooth_abs_is_a_lower_bound_within_eps():
    s = np.linspace(-3, 3, 10001)
    v = np.array(smooth_abs(ca.DM(s), EPS)).ravel()
    assert np.all(v <= np.abs(s)) and np.all(v >= np.abs(s) - EPS)


@pytest.mark.parametrize("system", ["double_integrator", "arm_energy"])
def test_smooth_b_F_never_above_eq18_and_within_eps_sum_r(system):
    rng = np.random.default_rng(0)
    if system == "double_integrator":
        sys = double_integrator(2)
        src = HOCBF(sys, disc_obstacle((0.0, 0.0), 0.5), [Linear(2.0), Linear(3.0)])
        xs = rng.uniform(-2, 2, (5000, 4))
    else:
        bar = HOCBF(ARM.system, ARM.obstacle_barrier((-1.0, 2.0), 0.1), [Linear(14.0), Linear(4.0)])
        src = EnergyBarrier(bar, 1.0).energy
        xs = np.hstack([rng.uniform(-1, 1.5, (5000, 3)), rng.uniform(-2, 2, (5000, 3))])
    f0, f1 = b_F_fns(FeasibilityConstraint(src), FeasibilityConstraint(src, smooth_eps=EPS))
    q = src.system.n_controls
    m = src.relative_degree
    for x in xs[:2000]:
        lo = -rng.uniform(0.1, 3, q)
        hi = rng.uniform(0.1, 3, q)
        k, s = float(f0(x, np.ones(m), lo, hi)), float(f1(x, np.ones(m), lo, hi))
        assert s <= k + 1e-12
        assert s >= k - EPS * np.sum((hi - lo) / 2) - 1e-12


def test_smooth_b_F_has_no_kink_where_a_joint_speed_changes_sign():
    bar = HOCBF(ARM.system, ARM.obstacle_barrier((-1.0, 2.0), 0.1), [Linear(14.0), Linear(4.0)])
    src = EnergyBarrier(bar, 1.0).energy  # its row a = -qd: eq. (18) kinks at qd_i = 0
    f0, f1 = b_F_fns(FeasibilityConstraint(src), FeasibilityConstraint(src, smooth_eps=EPS))
    lo, hi = -np.ones(3), np.ones(3)

    def slope_jump(f, h):  # one-sided slopes along qd_1 at qd_1 = 0
        x = lambda s: np.array([0.4, 0.1, 0.5, s, 0.3, -0.2])  # noqa: E731
        v = lambda s: float(f(x(s), [1.0], lo, hi))  # noqa: E731
        return abs((v(h) - v(0)) / h - (v(0) - v(-h)) / h)

    for h in (1e-3, 1e-4):
        assert slope_jump(f0, h) > 1.9  # |qd_1| u_max: slopes -1 and +1 (times u_max = 1)
        assert slope_jump(f1, h) < 2 * h / EPS  # second derivative of sabs at 0 is 1 / eps


@pytest.mark.parametrize("eps", [0.0, -1.0, float("inf"), "a", True])
def test_bad_eps_is_rejected(eps):
    sys = double_integrator(1)
    src = HOCBF(sys, lambda x: x[0] + 1.0, [Linear(1.0), Linear(1.0)])
    with pytest.raises((ValueError, TypeError), match="smooth_eps"):
        FeasibilityConstraint(src, smooth_eps=eps)


def test_smooth_eps_with_eq54_is_rejected():
    sys = double_integrator(1)
    src = HOCBF(sys, lambda x: x[0] + 1.0, [Linear(1.0), Linear(1.0)])
    with pytest.raises(ValueError, match="eq18"):
        FeasibilityConstraint(src, FeasibilityForm.EQ54, smooth_eps=0.1)


def test_filter_with_smooth_b_F_reports_the_smooth_value():
    sys = double_integrator(2)
    bar = HOCBF(sys, disc_obstacle((0.0, 0.0), 0.5), [Linear(2.0), Linear(3.0)])
    bounds = InputBounds([-1.0] * 2, [1.0] * 2)
    flt = FeasibilityGuaranteedFilter(sys, bar, bounds, smooth_eps=EPS, compile="vm")
    plain = FeasibilityGuaranteedFilter(sys, bar, bounds, compile="vm")
    x = np.array([1.0, 0.0, -0.5, 0.2])  # a = 2 (p - c) = (2, 0): only a_1 is rounded
    gap = 2.0 - (np.sqrt(4.0 + EPS**2) - EPS)  # r_1 (|a_1| - sabs(a_1)), r_1 = 1
    assert flt.b_F(0.0, x) == pytest.approx(plain.b_F(0.0, x) - gap, abs=1e-12)
