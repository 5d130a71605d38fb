"""simulate: RK4 order, a safe closed loop, save/load, and clear errors."""

import tracemalloc

import casadi as ca
import numpy as np
import pytest

from hocbf import (
    HOCBF,
    ControlAffineSystem,
    HOCBFFilter,
    InputBounds,
    Linear,
    QPStatus,
    SimulationError,
    Trajectory,
    simulate,
)
from hocbf.errors import ArgumentTypeError, SettingError
from hocbf.filters.result import FilterResult
from hocbf.models.double_integrator import disc_obstacle, double_integrator
from hocbf.sim.simulate import stack_info


def test_rk4_is_fourth_order_on_a_linear_system():
    # x' = -x + u with u = 0: exact x(1) = e^-1
    sys = ControlAffineSystem(lambda x: -x, lambda x: ca.SX.ones(1, 1), 1, 1)
    errors = []
    steps = [0.1, 0.05, 0.025]
    for dt in steps:
        traj = simulate(sys, lambda t, x: [0.0], x0=[1.0], dt=dt, duration=1.0)
        errors.append(abs(traj.x[-1, 0] - np.exp(-1.0)))
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert slope == pytest.approx(4.0, abs=0.15)


def go_to_goal(goal):
    def controller(t, x):
        return np.clip(4.0 * (goal - x[:2]) - 3.0 * x[2:], -1.0, 1.0)

    return controller


def test_double_integrator_closed_loop_stays_safe_while_nominal_collides():
    sys = double_integrator(2)
    bar = HOCBF(sys, disc_obstacle((1.0, 0.05), 0.3), [Linear(2.0), Linear(2.0)])
    flt = HOCBFFilter(sys, bar, InputBounds([-1.0, -1.0], [1.0, 1.0]))
    ctrl = go_to_goal(np.array([2.0, 0.0]))
    x0 = [0.0, 0.0, 0.0, 0.0]
    safe = simulate(sys, ctrl, flt, x0=x0, dt=0.01, duration=8.0)
    unsafe = simulate(sys, ctrl, None, x0=x0, dt=0.01, duration=8.0)
    b_safe = np.array([bar.value(x) for x in safe.x])
    b_unsafe = np.array([bar.value(x) for x in unsafe.x])
    assert b_unsafe.min() < 0  # the nominal controller alone drives through the disc
    assert b_safe.min() >= 0
    assert safe.count(QPStatus.OPTIMAL) == safe.n_steps
    assert np.linalg.norm(safe.x[-1, :2] - [2.0, 0.0]) < 0.3  # and still gets near the goal


def test_save_load_round_trip(tmp_path):
    sys = double_integrator(1)
    bar = HOCBF(sys, lambda x: 1.0 - x[0], [Linear(1.0), Linear(1.0)])
    flt = HOCBFFilter(sys, bar, InputBounds([-1.0], [1.0]))
    traj = simulate(sys, lambda t, x: [0.5], flt, x0=[0.0, 0.0], dt=0.05, duration=1.0)
    path = traj.save(tmp_path / "run")
    back = Trajectory.load(path)
    np.testing.assert_array_equal(back.x, traj.x)
    np.testing.assert_array_equal(back.info["b"], traj.info["b"])
    assert list(back.status) == list(traj.status)
    assert back.metadata["dt"] == 0.05 and "casadi" in back.metadata["versions"]


def test_nonfinite_state_names_the_step():
    sys = ControlAffineSystem(lambda x: x**2, lambda x: ca.SX.ones(1, 1), 1, 1)
    with pytest.raises(SimulationError, match="non-finite at step"):
        simulate(sys, lambda t, x: [0.0], x0=[1.0], dt=0.1, duration=20.0)


def test_nonfinite_controller_output_is_reported():
    sys = double_integrator(1)
    with pytest.raises(SimulationError, match="controller output is not finite at step 0"):
        simulate(sys, lambda t, x: [np.nan], x0=[0.0, 0.0], dt=0.1, duration=1.0)


def test_bad_step_rejected():
    with pytest.raises(ValueError, match="dt must be"):
        simulate(double_integrator(1), lambda t, x: [0.0], x0=[0.0, 0.0], dt=0.0)


class _InfoFilter:
    """Passes u_nom through with diagnostics of every kind, some keys absent at steps."""

    def solve(self, t, x, u_nom):
        k = int(round(t / 0.1))
        info = {"b": float(k), "mask": np.array([k % 2 == 0, True]), "note": f"s{k}"}
        if k % 2:
            info.update(qp_status=QPStatus.FAILED, flag=True)
        return FilterResult(np.asarray(u_nom, float), QPStatus.OPTIMAL, info)


def test_info_columns_fill_absent_steps_like_stack_info():
    traj = simulate(
        double_integrator(1),
        lambda t, x: [0.0],
        _InfoFilter(),
        x0=[0.0, 0.0],
        dt=0.1,
        duration=0.4,
    )
    info = traj.info
    np.testing.assert_array_equal(info["b"], [0, 1, 2, 3])
    np.testing.assert_array_equal(info["mask"], [[1, 1], [0, 1], [1, 1], [0, 1]])
    assert list(info["note"]) == ["s0", "s1", "s2", "s3"] and info["note"].dtype.kind == "U"
    assert list(info["qp_status"]) == [None, QPStatus.FAILED, None, QPStatus.FAILED]
    assert list(info["flag"]) == [False, True, False, True]
    per_step = [_InfoFilter().solve(0.1 * k, None, [0.0]).info for k in range(4)]
    stacked = stack_info(per_step)
    for key in ("b", "mask", "note", "flag", "qp_status"):
        np.testing.assert_array_equal(stacked[key], info[key])


def test_stack_info_fills_nan_empty_and_false():
    out = stack_info([{"a": 1.0, "s": "x", "f": True}, {}, {"a": None, "s": "y"}])
    np.testing.assert_array_equal(out["a"], [1.0, np.nan, np.nan])
    assert list(out["s"]) == ["x", "", "y"] and list(out["f"]) == [True, False, False]


def test_info_value_of_another_kind_names_key_and_step():
    with pytest.raises(SimulationError, match=r"info\['a'\] at step 1 does not match"):
        stack_info([{"a": 1.0}, {"a": "text"}])
    with pytest.raises(SimulationError, match=r"info\['v'\] at step 1"):
        stack_info([{"v": np.zeros(2)}, {"v": np.zeros(3)}])


def _peak_and_final(n_steps):
    tracemalloc.start()
    try:
        traj = simulate(
            double_integrator(1),
            lambda t, x: [0.0],
            _InfoFilter(),
            x0=[0.0, 0.0],
            dt=0.1,
            duration=0.1 * n_steps,
        )
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    arrays = (traj.t, traj.x, traj.u, traj.u_nom, traj.status, *traj.info.values())
    final = sum(a.nbytes for a in arrays)  # every array the Trajectory keeps
    return peak, final


def test_diagnostics_memory_per_step_is_that_of_the_final_arrays():
    # per-step growth, so fixed costs (imports, Functions) cancel: a list of per-step
    # dicts added about 550 B a step on top of ~110 B of final arrays; the columns add
    # only the str objects of the "note" column (~55 B)
    _peak_and_final(100)  # warm-up: lazily built Functions and caches are fixed costs
    (p1, f1), (p2, f2) = _peak_and_final(1000), _peak_and_final(3000)
    assert p2 - p1 < 2 * (f2 - f1), (p2 - p1, f2 - f1)


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"dt": "0.01"}, ArgumentTypeError, r"dt must be a real number \[s\], got '0.01'"),
        ({"dt": None}, ArgumentTypeError, r"dt must be a real number"),
        ({"duration": "1"}, ArgumentTypeError, r"duration must be a real number"),
        ({"dt": float("nan")}, SettingError, r"dt must be a finite number > 0"),
        ({"duration": float("inf")}, SettingError, r"duration must be finite"),
        ({"progress": 3}, ArgumentTypeError, r"progress must be None or a callable"),
    ],
)
def test_bad_settings_are_named(kwargs, error, message):
    args = {"x0": [0.0, 0.0], "dt": 0.1, "duration": 1.0, **kwargs}
    with pytest.raises(error, match=message):
        simulate(double_integrator(1), lambda t, x: [0.0], **args)


def test_bad_system_controller_and_filter_are_named():
    di = double_integrator(1)
    with pytest.raises(ArgumentTypeError, match="system must be a hocbf.ControlAffineSystem"):
        simulate(None, lambda t, x: [0.0], x0=[0.0, 0.0])
    with pytest.raises(ArgumentTypeError, match="controller must be a callable"):
        simulate(di, 3.0, x0=[0.0, 0.0])
    with pytest.raises(ArgumentTypeError, match="safety_filter must be None or have solve"):
        simulate(di, lambda t, x: [0.0], "filter", x0=[0.0, 0.0])
