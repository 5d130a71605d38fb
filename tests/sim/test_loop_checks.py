"""simulate and rollout refuse loops whose parts do not belong together; identical
controllers share one compiled loop."""

import casadi as ca
import numpy as np
import pytest

import hocbf
import hocbf.sim.rollout as rollout_module
from hocbf import rollout, simulate
from hocbf.controllers import PID
from hocbf.errors import HocbfError, MismatchError
from hocbf.models import disc_obstacle, double_integrator


def unicycle():
    f = lambda x: ca.vertcat(x[3] * ca.cos(x[2]), x[3] * ca.sin(x[2]), 0, 0)  # noqa: E731
    g = lambda x: ca.DM([[0, 0], [0, 0], [0, 1], [1, 0]])  # noqa: E731
    return hocbf.ControlAffineSystem(f, g, 4, 2, name="unicycle")


def disc_filter(system):
    barrier = hocbf.HOCBF(system, disc_obstacle((1.0, 0.0), 0.3), [hocbf.Linear(2.0)] * 2)
    return hocbf.HOCBFFilter(system, barrier, hocbf.InputBounds([-1.0] * 2, [1.0] * 2))


def pid_loop():
    """A 1-D double integrator towards a wall at p = 1, driven by a PID to p = 2."""
    system = double_integrator(1)
    bounds = hocbf.InputBounds([-1.0], [1.0])
    barrier = hocbf.HOCBF(system, lambda x: 1.0 - x[0], [hocbf.Linear(2.0)] * 2)
    return system, bounds, hocbf.HOCBFFilter(system, barrier, bounds)


def to(target):
    return lambda t: (np.array([target]), np.zeros(1))


@pytest.mark.parametrize("run", [simulate, rollout])
def test_a_filter_of_another_system_of_the_same_size_is_refused(run):
    flt = disc_filter(unicycle())  # 4 states, 2 inputs: the same sizes as the plant
    ctrl = hocbf.controllers.Compilable(lambda t, x: ca.DM.zeros(2), 4, 2)
    with pytest.raises(MismatchError, match=r"'unicycle'.*'double_integrator'") as info:
        run(double_integrator(2), ctrl, flt, x0=np.zeros(4), dt=0.01, duration=0.1)
    assert isinstance(info.value, HocbfError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize("run", [simulate, rollout])
def test_a_controller_with_the_wrong_output_size_is_named(run):
    system = double_integrator(2)
    ctrl = hocbf.controllers.Compilable(lambda t, x: ca.DM.zeros(3), 4, 3, name="three")
    with pytest.raises(
        MismatchError, match=r"Compilable\(name='three'.*returned 3 value.*n_controls=2"
    ):
        run(system, ctrl, disc_filter(system), x0=np.zeros(4), dt=0.01, duration=0.1)


def test_the_first_output_is_checked_for_a_plain_callable_too():
    with pytest.raises(MismatchError, match="returned 1 value"):
        simulate(double_integrator(2), lambda t, x: [0.0], None, x0=np.zeros(4), duration=0.1)


def test_an_identical_pid_reuses_the_compiled_loop_and_follows_its_own_reference(monkeypatch):
    builds = []
    original = rollout_module.compile_step

    def counting(*args, **kwargs):
        builds.append(args)
        return original(*args, **kwargs)

    monkeypatch.setattr(rollout_module, "compile_step", counting)
    system, bounds, flt = pid_loop()
    kwargs = dict(x0=[0.0, 0.0], dt=0.01, duration=2.0)
    first = rollout(system, PID(to(2.0), [4.0], [0.5], [3.0], bounds), flt, **kwargs)
    again = PID(to(0.5), [4.0], [0.5], [3.0], bounds)  # a new object, another reference
    second = rollout(system, again, flt, **kwargs)
    assert len(builds) == 1
    assert second.metadata["rollout"]["build_s"] == first.metadata["rollout"]["build_s"]
    slow = simulate(system, again, flt, **kwargs)
    assert np.abs(second.x - slow.x).max() <= 1e-9
    assert abs(second.x[-1, 0] - 0.5) < abs(second.x[-1, 0] - first.x[-1, 0])
    rollout(system, PID(to(2.0), [5.0], [0.5], [3.0], bounds), flt, **kwargs)
    assert len(builds) == 2  # other gains: another step


def test_pid_cache_key_is_its_gains():
    bounds = hocbf.InputBounds([-1.0], [1.0])
    a = PID(to(1.0), [4.0], [0.5], [3.0], bounds)
    assert a.cache_key() == PID(to(2.0), [4.0], [0.5], [3.0], bounds).cache_key()
    assert a.cache_key() != PID(to(1.0), [4.0], [0.5], [3.1], bounds).cache_key()
    hash(a.cache_key())
