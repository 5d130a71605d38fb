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
