"""BufferedMap: a mapped Function on NumPy row blocks equals CasADi's own call."""

import threading

import casadi as ca
import numpy as np
import pytest

from hocbf.core.compiled import BufferedMap


def _function() -> ca.Function:
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    return ca.Function("f", [x, p], [ca.vertcat(ca.sin(x[0]) * p[0], x[1] + x[2] * p[1]), x.T @ x])


def test_rows_equal_the_mapped_call():
    fn, n = _function(), 50
    rng = np.random.default_rng(0)
    X, P = rng.normal(size=(n, 3)), rng.normal(size=(n, 2))
    got = BufferedMap(fn, n)(X, P)
    want = [np.asarray(v).T for v in fn.map(n)(X.T, P.T)]
    assert [g.shape for g in got] == [(n, 2), (n, 1)]
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)


def test_a_single_row_is_broadcast_to_every_point():
    fn, n = _function(), 7
    X = np.random.default_rng(1).normal(size=(n, 3))
    p = np.array([2.0, -1.0])
    np.testing.assert_array_equal(
        BufferedMap(fn, n)(X, p)[0], BufferedMap(fn, n)(X, np.tile(p, (n, 1)))[0]
    )


def test_results_are_copies_and_threads_do_not_mix():
    fn, n = _function(), 200
    mapped = BufferedMap(fn, n)
    inputs = [np.full((n, 3), float(k)) for k in range(8)]
    results = [None] * 8

    def run(k):
        for _ in range(20):
            results[k] = mapped(inputs[k], np.ones(2))[1]

    threads = [threading.Thread(target=run, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(8):
        np.testing.assert_array_equal(results[k], np.full((n, 1), 3.0 * k * k))


def test_wrong_number_of_blocks_is_an_error():
    with pytest.raises(ValueError):
        BufferedMap(_function(), 3)(np.zeros((3, 3)))
