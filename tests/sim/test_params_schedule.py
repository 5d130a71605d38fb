"""simulate and rollout with runtime parameters that change over time (params=t -> value)."""

import casadi as ca
import numpy as np
import pytest

import hocbf
from hocbf import QPStatus, rollout, rollout_batch, simulate
from hocbf.controllers import Compilable
from hocbf.errors import ArgumentTypeError, DimensionError
from hocbf.models import double_integrator
from hocbf.sim import chunk_loop

STATE_TOL = 1e-9
GOAL = (2.0, 0.0)
RADIUS = 0.3


def disc(x, p):
    """A disc of radius RADIUS whose centre p (2,) is a runtime parameter [m^2]."""
    d = x[:2] - p
    return ca.dot(d, d) - RADIUS**2


def centre(t):
    """The obstacle's centre as a perception stack would report it at time t [s]."""
    return np.array([1.0 + 0.1 * np.sin(3.0 * t), 0.05 + 0.2 * t])


def loop(a_max=1.0):
    system = double_integrator(2)
    barrier = hocbf.HOCBF(system, disc, [hocbf.Linear(2.0)] * 2, name="disc", n_params=2)
    bounds = hocbf.InputBounds([-a_max] * 2, [a_max] * 2)
    flt = hocbf.HOCBFFilter(system, barrier, bounds)
    law = lambda t, x: ca.fmin(ca.fmax(4.0 * (ca.DM(GOAL) - x[:2]) - 3.0 * x[2:], -1), 1)  # noqa: E731
    return system, Compilable(law, 4, 2), flt


def test_time_varying_params_give_the_same_run_in_simulate_and_rollout():
    system, ctrl, flt = loop()
    kwargs = dict(x0=np.zeros(4), dt=0.01, duration=3.0, params=centre)
    slow = simulate(system, ctrl, flt, **kwargs)
    fast = rollout(system, ctrl, flt, **kwargs)
    assert np.abs(fast.x - slow.x).max() <= STATE_TOL
    assert [s.name for s in fast.status] == [s.name for s in slow.status]
    assert np.abs(fast.u - slow.u).max() <= 1e-9
    # the filter acted, and it saw the moving centre, not the first one held
    assert np.abs(slow.u - slow.u_nom).max() > 0.1
    held = rollout(system, ctrl, flt, x0=np.zeros(4), dt=0.01, duration=3.0, params=centre(0.0))
    assert np.abs(held.x - fast.x).max() > 1e-3


def test_each_step_of_simulate_sees_the_params_of_its_own_time():
    system, ctrl, flt = loop()
    traj = simulate(system, ctrl, flt, x0=np.zeros(4), dt=0.01, duration=1.0, params=centre)
    for k in (0, 37, 99):
        t, x = traj.t[k], traj.x[k]
        res = flt.solve(t, x, traj.u_nom[k], params=centre(t))
        np.testing.assert_array_equal(res.u, traj.u[k])


@pytest.mark.parametrize("in_c", [False, True])
def test_python_steps_of_rollout_use_the_params_of_their_step(in_c, monkeypatch):
    # |u| <= 0.3 cannot always brake in time: certified-infeasible steps, in Python when
    # the C fallback is off, else in C
    if not in_c:
        monkeypatch.setattr(chunk_loop, "FALLBACK_IN_C", False)
    system, ctrl, flt = loop(a_max=0.3)
    kwargs = dict(x0=[0.0, 0.0, 0.8, 0.0], dt=0.01, duration=2.0, params=centre)
    slow = simulate(system, ctrl, flt, **kwargs)
    fast = rollout(system, ctrl, flt, **kwargs)
    assert slow.count(QPStatus.INFEASIBLE) > 0
    meta = fast.metadata["rollout"]
    assert (meta["compiled_fallbacks"] if in_c else meta["python_steps"]) > 0
    assert [s.name for s in fast.status] == [s.name for s in slow.status]
    assert np.abs(fast.x - slow.x).max() <= STATE_TOL


def test_rollout_batch_takes_the_callable_too():
    system, ctrl, flt = loop()
    x0s = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.1, 0.2, 0.0]])
    runs = rollout_batch(system, ctrl, flt, x0s, dt=0.01, duration=1.0, params=centre)
    for x0, traj in zip(x0s, runs, strict=True):
        slow = simulate(system, ctrl, flt, x0=x0, dt=0.01, duration=1.0, params=centre)
        assert np.abs(traj.x - slow.x).max() <= STATE_TOL


def test_wrong_params_are_named_before_the_first_step():
    system, ctrl, flt = loop()
    with pytest.raises(DimensionError, match=r"params\['disc'\] must have 2 values"):
        simulate(system, ctrl, flt, x0=np.zeros(4), dt=0.01, duration=0.1, params=[1.0])
    with pytest.raises(DimensionError, match="must have 2 values"):
        rollout(system, ctrl, flt, x0=np.zeros(4), dt=0.01, duration=0.1, params=lambda t: [1.0])
    with pytest.raises(ArgumentTypeError, match="no safety filter"):
        simulate(system, ctrl, None, x0=np.zeros(4), dt=0.01, duration=0.1, params=[1.0, 0.0])
