"""Class-K functions agree symbolically and numerically and reject bad gains."""

import math

import casadi as ca
import numpy as np
import pytest

from hocbf import Linear, Power
from hocbf.core.class_k import check_class_k
from hocbf.errors import ArgumentTypeError, ClassKError, HocbfError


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


@pytest.mark.parametrize("make", [Linear, lambda g: Power(g, 2.0), lambda e: Power(1.0, e)])
@pytest.mark.parametrize("value", [None, "2", True, 1j, [2.0]])
def test_non_real_parameters_raise_type_error_naming_the_argument(make, value):
    with pytest.raises(ArgumentTypeError, match=r"(gain|exponent) must be a real number > 0"):
        make(value)


@pytest.mark.parametrize(
    "alpha", [Linear(2.0), Power(1.0, 0.5), Power(2.0, 3.0), lambda s: 3 * s, ca.tanh]
)
def test_check_class_k_accepts_class_k_functions(alpha):
    check_class_k(alpha, "alpha")  # no error


@pytest.mark.parametrize(
    "alpha, error, message",
    [
        (lambda s: -s, ClassKError, r"alpha_F must be strictly increasing"),
        (2.0, ArgumentTypeError, r"alpha_F must be an extended class-K function .* got 2.0"),
        (None, ArgumentTypeError, r"got None"),
        (lambda s: s**2, ClassKError, r"strictly increasing"),
        (lambda s: s + 1, ClassKError, r"alpha\(0\) = 0"),
        (lambda s: 1 / s, ClassKError, r"alpha_F\(0\) raised ZeroDivisionError"),
        (lambda s: "x", ArgumentTypeError, r"must be a real number"),
        (lambda s: s * np.inf, ClassKError, r"must be finite"),
        (lambda s: math.tanh(s), ClassKError, r"numbers and on CasADi symbols"),
        (lambda s: np.array([s, s]), ClassKError, r"must be a scalar"),
    ],
)
def test_check_class_k_rejects_with_the_argument_named(alpha, error, message):
    with pytest.raises(error, match=message):
        check_class_k(alpha, "alpha_F")


def test_check_class_k_errors_are_hocbf_value_and_type_errors():
    assert issubclass(ClassKError, ValueError) and issubclass(ClassKError, HocbfError)
    assert issubclass(ArgumentTypeError, TypeError)
