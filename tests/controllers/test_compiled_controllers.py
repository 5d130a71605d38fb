"""The symbolic forms of PID and QuinticReference equal their numeric forms."""

import casadi as ca
import numpy as np

from hocbf import CompilableController, InputBounds
from hocbf.controllers import PID, QuinticReference
from hocbf.paper.scenarios.arm import time_varying_bound, time_varying_bound_rate


def test_vectorised_quintic_reference_equals_the_scalar_one():
    ref = QuinticReference((0.05, 0.0, 0.0), (0.85, 0.0, 1.15), 6.0)
    t = np.linspace(-1.0, 8.0, 901)  # before, during and after the motion
    q_d, qd_d = ref.evaluate(t)
    for i, ti in enumerate(t):
        q, qd = ref(float(ti))
        np.testing.assert_allclose(q_d[i], q, rtol=0, atol=1e-15)
        np.testing.assert_allclose(qd_d[i], qd, rtol=0, atol=1e-15)


def compiled_pid_functions(pid, n):
    x, z, w = ca.SX.sym("x", 2 * n), ca.SX.sym("z", n), ca.SX.sym("w", 4 * n)
    u, z_next = pid.compiled_step(x, z, w, 1e-3)
    return ca.Function("pid", [x, z, w], [u, z_next])


def test_compiled_pid_equals_output_and_update_including_saturation_and_windup():
    # large errors and integrator states make every joint saturate in both directions
    ref = QuinticReference((0.0, 0.0, 0.0), (1.0, -0.5, 2.0), 2.0)
    bounds = InputBounds.time_varying(time_varying_bound, time_varying_bound_rate)
    pid = PID(
        ref, kp=(60.0, 40.0, 20.0), ki=(20.0, 15.0, 10.0), kd=(25.0, 15.0, 6.0), bounds=bounds
    )
    assert isinstance(pid, CompilableController)
    fn = compiled_pid_functions(pid, 3)
    rng = np.random.default_rng(3)
    t = rng.uniform(0.0, 3.0, 300)
    W = pid.schedule(t)
    saturated = windup = 0
    for ti, w in zip(t, W, strict=True):
        x, z = rng.normal(0, 1.0, 6), rng.normal(0, 0.3, 3)
        u, z_next = (np.asarray(v).reshape(-1) for v in fn(x, z, w))
        want_u = pid.output(ti, x, z)
        want_z = pid.update(ti, x, z, 1e-3)
        np.testing.assert_allclose(u, want_u, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(z_next, want_z, rtol=1e-14, atol=1e-14)
        lo, hi = bounds.at(ti)
        saturated += int(np.any((want_u == lo) | (want_u == hi)))
        windup += int(np.any(want_z == z))
    assert saturated > 50 and windup > 20  # both branches were exercised


def test_pid_schedule_uses_a_plain_reference_callable_too():
    ref = QuinticReference((0.0,), (1.0,), 2.0)
    plain = PID(lambda t: ref(t), kp=[1.0], ki=[0.0], kd=[1.0], bounds=InputBounds([-1.0], [1.0]))
    vector = PID(ref, kp=[1.0], ki=[0.0], kd=[1.0], bounds=InputBounds([-1.0], [1.0]))
    t = np.linspace(0, 3, 31)
    np.testing.assert_allclose(plain.schedule(t), vector.schedule(t), atol=1e-15)
    assert plain.schedule(t).shape == (31, 4)
