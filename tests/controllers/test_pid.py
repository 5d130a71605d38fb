"""PID: the control law, saturation, anti-windup, and the quintic reference."""

import numpy as np
import pytest

from hocbf import InputBounds
from hocbf.controllers import PID, QuinticReference


def test_quintic_reference_starts_and_ends_at_rest():
    ref = QuinticReference((0.0, 1.0), (1.0, -1.0), 2.0)
    q0, v0 = ref(0.0)
    q1, v1 = ref(2.0)
    np.testing.assert_allclose(q0, [0.0, 1.0])
    np.testing.assert_allclose(q1, [1.0, -1.0])
    np.testing.assert_allclose(v0, 0.0)
    np.testing.assert_allclose(v1, 0.0)
    qm, vm = ref(1.0)  # midpoint: s = 1/2, ds/dt = 30/16 / T
    np.testing.assert_allclose(qm, [0.5, 0.0])
    np.testing.assert_allclose(vm, np.array([1.0, -2.0]) * 30 / 16 / 2.0)
    h = 1e-6  # the velocity is the derivative of the position
    np.testing.assert_allclose(
        (ref(0.7 + h)[0] - ref(0.7 - h)[0]) / (2 * h), ref(0.7)[1], rtol=1e-7
    )


def make_pid(u_max=10.0):
    ref = lambda t: (np.array([1.0]), np.array([0.0]))  # noqa: E731
    return PID(ref, kp=[2.0], ki=[0.5], kd=[1.0], bounds=InputBounds([-u_max], [u_max]))


def test_control_law_matches_formula():
    pid = make_pid()
    x, z = np.array([0.25, 0.5]), np.array([0.2])
    assert pid.output(0.0, x, z) == pytest.approx([2.0 * 0.75 + 0.5 * 0.2 + 1.0 * -0.5])
    assert pid.update(0.0, x, z, 0.1) == pytest.approx([0.2 + 0.75 * 0.1])


def test_output_saturates_and_integrator_stops_winding():
    pid = make_pid(u_max=0.5)
    x, z = np.array([-5.0, 0.0]), np.array([0.0])
    assert pid.output(0.0, x, z) == pytest.approx([0.5])
    assert pid.update(0.0, x, z, 0.1) == pytest.approx([0.0])


def test_bad_gains_rejected():
    with pytest.raises(ValueError, match="kp must hold 1 finite gains >= 0"):
        PID(lambda t: (0, 0), kp=[-1.0], ki=[0], kd=[0], bounds=InputBounds([-1], [1]))
