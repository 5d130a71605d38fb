"""InfoTable: a chunk block written at once equals the same values written row by row
(kinds, dtypes, values), and a decoded block equals the per-step decode stacked."""

import casadi as ca
import numpy as np
import pytest

from hocbf.filters.diagnostics import Diagnostics
from hocbf.qp import QPStatus
from hocbf.sim.info_table import InfoTable

N = 6
BLOCKS = {
    "float": np.linspace(-1.0, 1.0, N),
    "float rows": np.arange(2.0 * N).reshape(N, 2),
    "int": np.arange(N),
    "bool": np.array([True, False] * (N // 2)),
    "bool rows": np.ones((N, 3), dtype=bool),
    "str": np.array(["a", "bcd", "", "ef", "g", "hi"]),
    "str objects": np.array(["x", "yz", "", "w", "v", "u"], dtype=object),
    "enum": np.array([QPStatus.OPTIMAL, QPStatus.INFEASIBLE] * (N // 2), dtype=object),
}


def by_steps(key, values):
    """The column simulate's path makes: one put per step."""
    table = InfoTable(N)
    for k in range(N):
        value = values[k]
        table.put(k, {key: value.item() if isinstance(value, np.generic) else value})
    return table.finish()[key]


def in_halves(key, values):
    """The column of a block split over two chunks (the per-row path)."""
    table = InfoTable(N)
    table.put_rows(key, 0, values[:2])
    table.put_rows(key, 2, values[2:])
    return table.finish()[key]


def assert_same_column(got, want):
    assert got.dtype == want.dtype and got.shape == want.shape
    assert got.tolist() == want.tolist()


@pytest.mark.parametrize("key", BLOCKS)
@pytest.mark.parametrize("fresh", [False, True])
def test_a_whole_run_block_is_the_column_the_row_by_row_paths_make(key, fresh):
    values = BLOCKS[key]
    table = InfoTable(N)
    table.put_rows(key, 0, values.copy(), fresh=fresh)
    got = table.finish()[key]
    assert_same_column(got, in_halves(key, values))
    if key not in ("int", "str objects"):  # put() takes Python values: same kinds
        assert_same_column(got, by_steps(key, values))


def test_a_block_not_marked_fresh_is_copied():
    values = BLOCKS["float"].copy()
    table = InfoTable(N)
    table.put_rows("b", 0, values)
    values[:] = 7.0
    assert table.finish()["b"].tolist() == BLOCKS["float"].tolist()


@pytest.mark.parametrize(
    "value", [False, True, 0.0, -0.0, 2.5, "compiled", QPStatus.OPTIMAL], ids=repr
)
def test_a_whole_run_fill_is_the_column_of_the_value_at_every_row(value):
    whole, parts = InfoTable(N), InfoTable(N)
    whole.fill_rows("k", 0, N, value)
    parts.fill_rows("k", 0, 3, value)
    parts.fill_rows("k", 3, N, value)
    got, want = whole.finish()["k"], parts.finish()["k"]
    assert_same_column(got, want)
    assert_same_column(got, by_steps("k", np.array([value] * N, dtype=object)))
    if isinstance(value, float):  # the sign of a zero survives
        assert np.signbit(got).tolist() == [np.signbit(value)] * N


def test_decoded_rows_equal_the_per_step_decode_stacked():
    rng = np.random.default_rng(4)
    diag = Diagnostics()
    diag.add("x", ca.SX.sym("x"), scalar=True)
    diag.add("v", ca.SX.sym("v", 2))
    diag.add("on", ca.SX.sym("on"), "bool", scalar=True)
    diag.add("mask", ca.SX.sym("mask", 2), "bool")
    diag.add("n", ca.SX.sym("n"), "int", scalar=True)
    diag.add("rule", ca.SX.sym("rule"), "code", ("paper", "fixed", "remark2"), scalar=True)
    diag.add("rules", ca.SX.sym("rules", 2), "code", ("ab", "c"))
    rows = np.column_stack([
        rng.normal(size=(8, 3)), rng.integers(0, 2, (8, 3)), rng.integers(0, 9, (8, 1)),
        rng.integers(-1, 3, (8, 1)), rng.integers(-1, 1, (8, 2)),
    ])  # fmt: skip
    rows[:, 7] = [-1, 1, 1, -1, 0, 1, 1, 1]  # "fixed" the longest name present: <U5
    block = diag.decode_rows(rows)
    steps = [diag.decode(row) for row in rows]
    for name, column in block.items():
        want = InfoTable(len(rows))
        for k, step in enumerate(steps):
            want.put(k, {name: step[name]})
        got = InfoTable(len(rows))
        got.put_rows(name, 0, column, fresh=column.base is None)
        assert_same_column(got.finish()[name], want.finish()[name])
    assert block["rule"].dtype == np.dtype("<U5")
