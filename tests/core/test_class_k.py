"""Class-K functions agree symbolically and numerically and reject bad gains."""

import casadi as ca
import pytest

from hocbf import Linear, Power


@pytest.mark.parametrize("alpha", [Linear(2.5), Power(1.5, 3.0), Power(0.7, 0.5)])
def test_symbolic_and_numeric_values_agree(alpha):
    s = ca.SX.sym("s")
    fn = ca.Function("a", [s], [alpha(s)])
    for v in (-2.0, -0.3, 0.0, 0.4, 3.0):
        assert float(fn(v)) == pytest.approx(alpha(v), abs=1e-14)


def test_power_is_odd_and_matches_formula():
    assert Power(2.0, 3.0)(-2.0) == pytest.approx(-16.0)
    assert Power(2.0, 0.5)(4.0) == pytest.approx(4.0)


@pytest.mark.parametrize(
    "make",
    [
        lambda: Linear(0.0),
        lambda: Linear(-1),
        lambda: Power(1, 0),
        lambda: Power(-1, 2),
        lambda: Linear(float("nan")),
    ],
)
def test_nonpositive_parameters_rejected(make):
    with pytest.raises(ValueError, match="must be a finite number > 0"):
        make()


def test_derivative_matches_finite_difference():
    alpha = Power(1.3, 2.5)
    s, h = 0.7, 1e-6
    assert alpha.derivative(s) == pytest.approx((alpha(s + h) - alpha(s - h)) / (2 * h), rel=1e-7)
