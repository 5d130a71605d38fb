"""rollout: the compiled loop reproduces simulate (states, statuses, diagnostics)."""

import casadi as ca
import numpy as np
import pytest

import hocbf
from hocbf import NotCompilableError, QPStatus, rollout, rollout_batch, simulate
from hocbf.controllers import PID
from hocbf.core.compiled import find_compiler
from hocbf.filters.type2_filter import symbolic_activation
from hocbf.models.double_integrator import disc_obstacle, double_integrator
from hocbf.paper.scenarios.registry import get_scenario

STATE_TOL = 1e-8


def both(name, method, duration=None, compile="auto"):
    sc = get_scenario(name)
    duration = sc.duration if duration is None else duration
    kwargs = dict(x0=sc.x0, dt=sc.dt, duration=duration)
    fast = rollout(
        sc.arm.system, sc.controller(), sc.safety_filter(method), compile=compile, **kwargs
    )
    slow = simulate(sc.arm.system, sc.controller(), sc.safety_filter(method), **kwargs)
    return fast, slow


def assert_same_run(fast, slow):
    np.testing.assert_array_equal(fast.t, slow.t)
    assert np.abs(fast.x - slow.x).max() <= STATE_TOL
    assert [s.name for s in fast.status] == [s.name for s in slow.status]
    assert set(fast.info) == set(slow.info)


@pytest.fixture(scope="module")
def case1():
    return both("case1", "proposed")


@pytest.fixture(scope="module")
def case2():
    return both("case2", "proposed")


def test_case1_full_horizon_matches_simulate(case1):
    fast, slow = case1
    assert_same_run(fast, slow)
    np.testing.assert_allclose(fast.info["b_F"], slow.info["b_F"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fast.info["k_F"], slow.info["k_F"], rtol=1e-7, atol=1e-9)
    assert list(fast.info["k_F_rule"]) == list(slow.info["k_F_rule"])


def test_case2_type2_full_horizon_matches_simulate(case2):
    fast, slow = case2
    assert_same_run(fast, slow)
    # the run visits all three Type-2 outcomes, so each compiled branch is compared
    assert {s.name for s in slow.status} >= {"NOT_ACTIVE", "OPTIMAL", "OVERLAP"}
    np.testing.assert_array_equal(fast.info["active_mask"], slow.info["active_mask"])
    np.testing.assert_array_equal(fast.info["u_nom_clipped"], slow.info["u_nom_clipped"])
    assert list(fast.info["qp_status"]) == list(slow.info["qp_status"])
    np.testing.assert_allclose(fast.info["k_F"], slow.info["k_F"], rtol=1e-7, equal_nan=True)


def test_compiled_steps_say_how_they_were_verified(case1):
    fast, _ = case1
    assert fast.metadata["rollout"]["python_steps"] == 0
    assert fast.info["residual"].max() <= hocbf.qp.PRIMAL_TOL
    assert set(fast.info["solver_reason"]) == {hocbf.sim.rollout.COMPILED_REASON}


def test_stress_run_reports_the_same_certified_infeasible_steps():
    fast, slow = both("stress_moving_start", "no_feasibility_constraint")
    assert_same_run(fast, slow)
    infeasible = [k for k, s in enumerate(slow.status) if s is QPStatus.INFEASIBLE]
    assert infeasible  # the scenario exists to make QP (13) infeasible
    assert [k for k, s in enumerate(fast.status) if s is QPStatus.INFEASIBLE] == infeasible
    meta = fast.metadata["rollout"]
    reasons = meta["python_reasons"]
    # every step ran compiled: the certified-infeasible ones through the C loop's fallback
    assert reasons["non_finite_qp"] == reasons["non_finite"] == 0
    assert meta["compiled_fallbacks"] == len(infeasible) and meta["python_steps"] == 0
    np.testing.assert_array_equal(fast.info["fallback"], slow.info["fallback"])


def test_time_varying_bounds_in_the_virtual_machine_match_simulate():
    fast, slow = both("bounds_time_varying", "proposed", duration=1.5, compile="vm")
    assert not fast.metadata["rollout"]["jit"]
    assert_same_run(fast, slow)


def test_unfiltered_rollout_matches_simulate():
    fast, slow = both("case1", "unfiltered", duration=2.0)
    assert_same_run(fast, slow)
    assert fast.count(QPStatus.NOT_ACTIVE) == fast.n_steps
    np.testing.assert_array_equal(fast.u, fast.u_nom)


def test_python_callable_controller_is_refused_with_the_protocol_named():
    sc = get_scenario("case1")
    with pytest.raises(NotCompilableError, match="CompilableController") as err:
        rollout(sc.arm.system, lambda t, x: np.zeros(3), x0=sc.x0, dt=1e-3, duration=0.01)
    assert "function" in str(err.value)  # names the controller's type
    assert isinstance(err.value, TypeError)


def test_non_daqp_filter_is_refused():
    sys = double_integrator(1)
    bar = hocbf.HOCBF(sys, lambda x: 1.0 - x[0], [hocbf.Linear(1.0), hocbf.Linear(1.0)])
    bounds = hocbf.InputBounds([-1.0], [1.0])
    flt = hocbf.HOCBFFilter(sys, bar, bounds, solver="quadprog")
    pid = PID(lambda t: (np.ones(1), np.zeros(1)), [1.0], [0.0], [1.0], bounds)
    with pytest.raises(NotCompilableError, match="solver='quadprog'"):
        rollout(sys, pid, flt, x0=[0.0, 0.0], dt=0.01, duration=0.1)


def test_activation_without_symbolic_form_is_refused_and_kinetic_energy_compiles():
    sc = get_scenario("case2")
    system = sc.arm.system
    expr = symbolic_activation(sc.arm.kinetic_energy, system)
    x = np.array([0.3, -0.2, 0.5, 1.0, -2.0, 0.7])
    assert float(ca.Function("a", [system.x], [expr])(x)) == pytest.approx(
        sc.arm.kinetic_energy(x), rel=1e-12
    )
    with pytest.raises(NotCompilableError, match="cannot be evaluated on a CasADi SX"):
        symbolic_activation(lambda x: float(np.asarray(x, dtype=float)[0]), system)


@pytest.mark.parametrize("compile", ["auto", "vm"])  # JIT copies per thread; VM thread map
def test_batched_rollout_equals_single_rollouts(compile):
    sc = get_scenario("case1")
    flt, ctrl = sc.safety_filter("proposed"), sc.controller()
    offsets = [[0.0] * 6, [0.02, -0.01, 0.0, 0.1, 0.0, 0.0], [-0.03, 0, 0.02, 0, 0.2, 0]]
    x0s = sc.x0 + np.array(offsets)
    kwargs = dict(dt=sc.dt, duration=0.6, compile=compile)
    batch = rollout_batch(sc.arm.system, ctrl, flt, x0s, threads=2, **kwargs)
    has_jit = find_compiler() is not None
    assert len(batch) == len(x0s)
    for x0, traj in zip(x0s, batch, strict=True):
        single = rollout(sc.arm.system, ctrl, flt, x0=x0, **kwargs)
        np.testing.assert_array_equal(traj.x, single.x)
        assert list(traj.status) == list(single.status)
        assert traj.metadata["rollout"]["jit"] is (compile == "auto" and has_jit)


def test_batched_member_that_needs_python_is_finished_alone():
    sc = get_scenario("stress_moving_start")
    flt, ctrl = sc.safety_filter("no_feasibility_constraint"), sc.controller()
    x0s = np.array([sc.x0, sc.x0 * [1, 1, 1, 0, 0, 0]])  # moving start (infeasible QPs), rest
    kwargs = dict(dt=sc.dt, duration=1.0)
    batch = rollout_batch(sc.arm.system, ctrl, flt, x0s, **kwargs)
    for x0, traj in zip(x0s, batch, strict=True):
        slow = simulate(sc.arm.system, ctrl, flt, x0=x0, **kwargs)
        assert_same_run(traj, slow)
    assert batch[0].count(QPStatus.INFEASIBLE) > 0


def test_bad_batch_shape_is_a_clear_error():
    sc = get_scenario("case1")
    with pytest.raises(hocbf.DimensionError, match=r"x0s must have shape \(B, 6\)"):
        rollout_batch(sc.arm.system, sc.controller(), None, np.zeros(6), dt=1e-3, duration=0.01)


def test_double_integrator_plain_filter_matches_simulate():
    # a non-arm system with a two-barrier QP (13) and a stateless compiled controller
    sys = double_integrator(2)
    bars = [
        hocbf.HOCBF(sys, disc_obstacle((1.0, 0.05), 0.3), [hocbf.Linear(2.0), hocbf.Linear(2.0)]),
        hocbf.HOCBF(sys, disc_obstacle((1.6, -0.3), 0.2), [hocbf.Linear(2.0), hocbf.Linear(2.0)]),
    ]
    bounds = hocbf.InputBounds([-1.0, -1.0], [1.0, 1.0])
    flt = hocbf.HOCBFFilter(sys, bars, bounds)
    ctrl = GoToGoal(np.array([2.0, 0.0]))
    fast = rollout(sys, ctrl, flt, x0=[0, 0, 0, 0], dt=0.01, duration=6.0)
    slow = simulate(sys, ctrl, flt, x0=[0, 0, 0, 0], dt=0.01, duration=6.0)
    assert_same_run(fast, slow)
    np.testing.assert_allclose(fast.info["b"], slow.info["b"], atol=1e-9)


class GoToGoal:
    """u = clip(4 (goal - p) - 3 v): callable numerically, with a compiled form (no state)."""

    def __init__(self, goal):
        self.goal = goal

    def __call__(self, t, x):
        return np.clip(4.0 * (self.goal - x[:2]) - 3.0 * x[2:], -1.0, 1.0)

    def initial_state(self):
        return np.zeros(0)

    def schedule(self, t):
        return np.zeros((len(t), 0))

    def compiled_step(self, x, z, w, dt):
        u = 4.0 * (ca.DM(self.goal) - x[:2]) - 3.0 * x[2:]
        return ca.fmin(ca.fmax(u, -1.0), 1.0), z


def test_a_changed_filter_parameter_is_compiled_afresh():
    sc = get_scenario("case1")
    flt, ctrl = sc.safety_filter("proposed"), sc.controller()
    kwargs = dict(x0=sc.x0, dt=sc.dt, duration=0.3)
    before = rollout(sc.arm.system, ctrl, flt, compile="vm", **kwargs)
    flt.k_F0 = 7.0
    after = rollout(sc.arm.system, ctrl, flt, compile="vm", **kwargs)
    slow = simulate(sc.arm.system, ctrl, flt, **kwargs)
    assert np.nanmin(after.info["k_F"]) >= 7.0 > np.nanmin(before.info["k_F"])
    assert_same_run(after, slow)


def test_without_a_c_compiler_auto_uses_the_virtual_machine_and_jit_says_why(monkeypatch):
    monkeypatch.setattr(hocbf.core.compiled, "find_compiler", lambda: None)
    sc = get_scenario("case1")
    flt, ctrl = sc.safety_filter("no_feasibility_constraint"), sc.controller()
    kwargs = dict(x0=sc.x0, dt=sc.dt, duration=0.05)
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        traj = rollout(sc.arm.system, ctrl, flt, compile="auto", **kwargs)
    assert traj.metadata["rollout"]["jit"] is False
    with pytest.raises(hocbf.CompileError, match="no C compiler"):
        rollout(sc.arm.system, ctrl, flt, compile="jit", **kwargs)
    with pytest.raises(ValueError, match="compile must be one of"):
        rollout(sc.arm.system, ctrl, flt, compile="fast", **kwargs)


def test_raise_policy_stops_at_the_same_step_as_simulate():
    sc = get_scenario("stress_moving_start")
    args = (sc.arm.system, sc.controller(), sc.safety_filter("no_feasibility_constraint"))
    kwargs = dict(x0=sc.x0, dt=sc.dt, duration=1.0, on_infeasible="raise")
    with pytest.raises(hocbf.InfeasibleQPError) as slow:
        simulate(*args, **kwargs)
    with pytest.raises(hocbf.InfeasibleQPError) as fast:
        rollout(*args, **kwargs)
    assert str(fast.value) == str(slow.value)  # same step, time and certificate


class Constant:
    """u = value at every step, with its compiled form."""

    def __init__(self, value):
        self.value = np.atleast_1d(np.asarray(value, dtype=float))

    def __call__(self, t, x):
        return self.value

    def initial_state(self):
        return np.zeros(0)

    def schedule(self, t):
        return np.zeros((len(t), 0))

    def compiled_step(self, x, z, w, dt):
        return ca.DM(self.value), z


def test_blow_up_is_reported_at_the_same_step_as_simulate():
    sys = hocbf.ControlAffineSystem(lambda x: x**2, lambda x: ca.SX.ones(1, 1), 1, 1)
    kwargs = dict(x0=[1.0], dt=0.1, duration=20.0)
    with pytest.raises(hocbf.SimulationError) as slow:
        simulate(sys, Constant(0.0), **kwargs)
    with pytest.raises(hocbf.SimulationError, match="non-finite at step") as fast:
        rollout(sys, Constant(0.0), **kwargs)
    assert str(fast.value) == str(slow.value)


def test_concurrent_rollouts_from_python_threads_agree_with_sequential_ones():
    import threading

    sc = get_scenario("case1")
    flt, ctrl = sc.safety_filter("proposed"), sc.controller()
    x0s = [sc.x0, sc.x0 + [0.02, 0, 0, 0.1, 0, 0], sc.x0 + [0, 0.02, 0, 0, 0.1, 0]]
    kwargs = dict(dt=sc.dt, duration=sc.duration)  # long chunks: where races were seen
    sequential = [rollout(sc.arm.system, ctrl, flt, x0=x0, **kwargs) for x0 in x0s]
    results = [None] * len(x0s)

    def run(i):
        results[i] = rollout(sc.arm.system, ctrl, flt, x0=x0s[i], **kwargs)

    workers = [threading.Thread(target=run, args=(i,)) for i in range(len(x0s))]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    for got, want in zip(results, sequential, strict=True):
        np.testing.assert_array_equal(got.x, want.x)


def test_jit_build_leaves_no_files_in_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sys = double_integrator(1)
    bar = hocbf.HOCBF(sys, lambda x: 1.0 - x[0], [hocbf.Linear(1.0), hocbf.Linear(1.0)])
    flt = hocbf.HOCBFFilter(sys, bar, hocbf.InputBounds([-1.0], [1.0]))
    traj = rollout(sys, Constant(0.5), flt, x0=[0.0, 0.0], dt=0.01, duration=0.5)
    assert traj.metadata["rollout"]["jit"] is (find_compiler() is not None)
    assert list(tmp_path.iterdir()) == []


def test_fixed_gain_feasibility_filter_matches_simulate_and_names_its_rule():
    fast, slow = both("stress_moving_start", "fixed_k_F", duration=0.5)
    assert_same_run(fast, slow)
    assert set(slow.info["k_F_rule"]) == {"fixed"}
    assert list(fast.info["k_F_rule"]) == list(slow.info["k_F_rule"])


@pytest.mark.parametrize("method", ["slack", "optimal_decay", "proposed_eq54"])
def test_baselines_and_remark2_runs_are_compiled_and_match_simulate(method):
    fast, slow = both("case1", method, duration=1.0)
    assert_same_run(fast, slow)
    reasons = fast.metadata["rollout"]["python_reasons"]
    assert reasons["unverified_qp"] == reasons["non_finite_qp"] == 0  # no step left to Python
    for key in ("slack", "omega", "remark2", "k_F"):
        if key in slow.info:
            np.testing.assert_allclose(fast.info[key], slow.info[key], rtol=1e-7, atol=1e-9)


def test_filters_sharing_a_step_share_the_compiled_loop_and_keep_their_own_box():
    sys = double_integrator(2)
    alphas = [hocbf.Linear(2.0), hocbf.Linear(2.0)]
    bar = hocbf.HOCBF(sys, disc_obstacle((1.0, 0.05), 0.3), alphas)
    wide = hocbf.HOCBFFilter(sys, bar, hocbf.InputBounds([-1.0, -1.0], [1.0, 1.0]))
    tight = wide.with_bounds(hocbf.InputBounds([-0.3, -0.3], [0.3, 0.3]))
    ctrl = GoToGoal(np.array([2.0, 0.0]))
    kwargs = dict(x0=[0, 0, 0, 0], dt=0.01, duration=3.0)
    first = rollout(sys, ctrl, wide, compile="vm", **kwargs)
    second = rollout(sys, ctrl, tight, compile="vm", **kwargs)
    # one compiled loop (the same build), fed each filter's own box
    assert second.metadata["rollout"]["build_s"] == first.metadata["rollout"]["build_s"]
    assert np.abs(second.u).max() <= 0.3 + 1e-9 < np.abs(first.u).max()
    assert_same_run(second, simulate(sys, ctrl, tight, **kwargs))
