"""QP construction: the checked path validates and copies, the plain path does neither."""

import numpy as np
import pytest

from hocbf.errors import BoundsError, DimensionError, HocbfError
from hocbf.qp import QP, QPError, QPSolution, QPStatus


def _valid(**overrides):
    """Arguments of a valid 2-variable, 1-row QP, with some replaced."""
    args = {
        "H": np.eye(2),
        "q": np.zeros(2),
        "A": np.array([[1.0, 1.0]]),
        "c": np.array([1.0]),
        "lower": -np.ones(2),
        "upper": np.ones(2),
    }
    args.update(overrides)
    return args


def test_checked_converts_integer_lists_to_float64():
    qp = QP.checked([[2, 0], [0, 1]], [1, 2], [[1, 0]], [3], [0, 0], [5, 5])
    for arr in (qp.H, qp.q, qp.A, qp.c, qp.lower, qp.upper):
        assert arr.dtype == np.float64
    np.testing.assert_array_equal(qp.H, [[2.0, 0.0], [0.0, 1.0]])


def test_checked_makes_fortran_ordered_rows_c_contiguous():
    qp = QP.checked(**_valid(A=np.asfortranarray([[1.0, 2.0], [3.0, 4.0]]), c=[0.0, 0.0]))
    assert qp.A.flags.c_contiguous


def test_checked_defaults_to_no_rows_and_an_unbounded_box():
    qp = QP.checked(np.eye(3), np.ones(3))
    assert qp.A.shape == (0, 3)
    assert qp.c.shape == (0,)
    np.testing.assert_array_equal(qp.lower, np.full(3, -np.inf))
    np.testing.assert_array_equal(qp.upper, np.full(3, np.inf))


def test_checked_copies_so_later_changes_to_inputs_do_not_leak_in():
    q = np.array([1.0, 2.0])
    qp = QP.checked(**_valid(q=q))
    q[0] = 99.0
    assert qp.q[0] == 1.0


def test_n_and_k_count_variables_and_rows():
    qp = QP.checked(**_valid(A=np.ones((3, 2)), c=np.zeros(3)))
    assert (qp.n, qp.k) == (2, 3)


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        ({"q": np.zeros(3)}, "q must have shape (n,) = (2,), got (3,)"),
        ({"A": np.ones((1, 3))}, "A must have shape (k, n) = (k, 2), got (1, 3)"),
        ({"A": np.ones(2)}, "A must have shape (k, n) = (k, 2), got (2,)"),
        ({"c": np.ones(2)}, "c must have shape (k,) = (1,), got (2,)"),
        ({"lower": np.zeros(1)}, "lower must have shape (n,) = (2,), got (1,)"),
        ({"upper": np.zeros((2, 1))}, "upper must have shape (n,) = (2,), got (2, 1)"),
        ({"H": np.ones((2, 3))}, "H must be a square (n, n) matrix with n >= 1, got (2, 3)"),
    ],
)
def test_wrong_shape_raises_dimension_error_naming_expected_and_received(overrides, expected):
    with pytest.raises(DimensionError) as info:
        QP.checked(**_valid(**overrides))
    assert str(info.value) == expected


def test_row_names_of_wrong_length_raise_dimension_error():
    with pytest.raises(DimensionError, match=r"one label per row of A \(1\), got 2"):
        QP.checked(**_valid(), row_names=("a", "b"))


def test_rows_without_right_hand_side_raise_dimension_error():
    with pytest.raises(DimensionError, match="A was given without c"):
        QP.checked(np.eye(2), np.zeros(2), A=np.ones((1, 2)))


def test_nan_in_cost_raises_qp_error_naming_array_and_index():
    with pytest.raises(QPError, match=r"q must be finite, got nan at index \(1,\)"):
        QP.checked(**_valid(q=[0.0, np.nan]))


def test_inf_in_rows_raises_qp_error():
    with pytest.raises(QPError, match=r"A must be finite, got inf at index \(0, 0\)"):
        QP.checked(**_valid(A=[[np.inf, 1.0]]))


def test_nan_in_bound_raises_bounds_error():
    with pytest.raises(BoundsError, match="lower must not contain NaN"):
        QP.checked(**_valid(lower=[np.nan, 0.0]))


def test_lower_above_upper_raises_bounds_error_naming_index_and_values():
    with pytest.raises(BoundsError, match=r"got lower\[1\] = 2.0 > upper\[1\] = 1.0"):
        QP.checked(**_valid(lower=[0.0, 2.0], upper=[1.0, 1.0]))


def test_lower_of_plus_infinity_raises_bounds_error():
    with pytest.raises(BoundsError, match="lower may not be \\+inf"):
        QP.checked(**_valid(lower=[np.inf, 0.0], upper=[np.inf, 1.0]))


def test_asymmetric_cost_raises_qp_error_with_the_asymmetry():
    with pytest.raises(QPError, match=r"H must be symmetric, got max \|H - H'\| = 1.000e\+00"):
        QP.checked(**_valid(H=[[1.0, 1.0], [0.0, 1.0]]))


def test_indefinite_cost_raises_qp_error_with_smallest_eigenvalue():
    with pytest.raises(QPError, match="positive definite, got smallest eigenvalue -1.000e\\+00"):
        QP.checked(**_valid(H=[[1.0, 0.0], [0.0, -1.0]]))


@pytest.mark.parametrize("error", [QPError, DimensionError, BoundsError])
def test_validation_errors_are_value_errors_of_the_library(error):
    assert issubclass(error, ValueError)
    assert issubclass(error, HocbfError)


def test_plain_constructor_checks_nothing():
    # Documented contract: the 1 kHz path trusts its caller; a bad QP is built silently.
    qp = QP(np.eye(2), np.zeros(5), np.ones((1, 7)), np.zeros(0), np.ones(2), -np.ones(2))
    assert qp.q.shape == (5,)


def test_row_label_uses_row_names_when_given():
    qp = QP.checked(**_valid(), row_names=("obstacle",))
    assert qp.row_label(0) == "row 0 ('obstacle')"


def test_solution_is_ok_only_when_optimal():
    ok = QPSolution(QPStatus.OPTIMAL, np.zeros(1), 0.0, "daqp", "fine")
    failed = QPSolution(QPStatus.FAILED, None, float("nan"), "daqp", "broken")
    assert (ok.ok, failed.ok) == (True, False)
