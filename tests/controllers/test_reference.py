"""QuinticReference.path gives the numbers of the per-sample call, to the bit."""

import numpy as np

from hocbf.controllers import QuinticReference


def test_path_equals_the_per_sample_reference_bit_for_bit():
    rng = np.random.default_rng(2)
    for _ in range(20):
        ref = QuinticReference((0.05, 0.0, -0.3), (0.85, 0.2, 1.15), rng.uniform(0.5, 8.0))
        t = np.arange(1501) * rng.uniform(1e-4, 6e-3)  # before, during and after the move
        want = np.array([ref(float(ti))[0] for ti in t])
        np.testing.assert_array_equal(ref.path(t), want)


def test_a_repeated_table_is_the_same_numbers_read_only_and_never_another_times():
    ref = QuinticReference((0.05, 0.0, -0.3), (0.85, 0.2, 1.15), 2.0)
    fresh = QuinticReference([0.05, 0.0, -0.3], [0.85, 0.2, 1.15], 2.0)  # lists: no memo
    t = np.arange(3000) * 1e-3
    first = ref.evaluate(t)
    again = ref.evaluate(t.copy())
    for a, b, c in zip(first, again, fresh.evaluate(t), strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
        assert not a.flags.writeable
    later = ref.evaluate(t + 0.5)  # other times: their own numbers, not the kept table
    want = np.array([ref(float(ti))[1] for ti in t + 0.5])
    np.testing.assert_allclose(later[1], want, rtol=0, atol=1e-15)
    slower = QuinticReference((0.05, 0.0, -0.3), (0.85, 0.2, 1.15), 4.0)  # another reference
    assert np.abs(slower.evaluate(t)[0] - first[0]).max() > 0.1
