"""The compiled rollout settles infeasible steps with hocbf.runtime's C fallback, the
export's, for any number of live rows: along the rollout's own states every step has the
status and input of the numeric step (``flt.solve``), and no such step goes to Python."""

from collections import Counter

import numpy as np
import pytest

import hocbf
from hocbf import QPStatus
from hocbf.core.compiled import find_compiler
from hocbf.models.double_integrator import disc_obstacle, double_integrator
from hocbf.paper.scenarios.registry import get_scenario
from hocbf.qp.problem import drop_vacuous_rows

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")

# four discs around the way to the goal at (2, 0), |u| <= 0.4: too slow to brake for all
DISCS = [((0.9, 0.25), 0.2), ((0.9, -0.25), 0.2), ((1.4, 0.0), 0.15), ((0.5, 0.0), 0.1)]
STARTS = ([0.0, 0.02, 1.2, 0.0], [0.0, -0.1, 1.0, 0.3])


class GoToGoal:
    """u = clip(4 (goal - p) - 3 v, -1, 1), with its compiled form (no controller state)."""

    goal = np.array([2.0, 0.0])

    def __call__(self, t, x):
        return np.clip(4.0 * (self.goal - x[:2]) - 3.0 * x[2:], -1.0, 1.0)

    def initial_state(self):
        return np.zeros(0)

    def schedule(self, t):
        return np.zeros((len(t), 0))

    def compiled_step(self, x, z, w, dt):
        import casadi as ca

        u = 4.0 * (ca.DM(self.goal) - x[:2]) - 3.0 * x[2:]
        return ca.fmin(ca.fmax(u, -1.0), 1.0), z


def disc_barriers(system):
    return [hocbf.HOCBF(system, disc_obstacle(c, r), [hocbf.Linear(3.0)] * 2) for c, r in DISCS]


def compare_along(system, controller, flt, x0, dt, duration):
    """(rollout, live rows of each step the numeric step calls infeasible), after
    checking status, qp_status and u against ``flt.solve`` at every step's state."""
    traj = hocbf.rollout(system, controller, flt, x0=x0, dt=dt, duration=duration, compile="jit")
    live, du = [], np.zeros(traj.n_steps)
    for k in range(traj.n_steps):
        t, x, u_nom = traj.t[k], traj.x[k], traj.u_nom[k]
        numeric = flt.solve(t, x, u_nom)
        assert numeric.status is traj.status[k], k
        assert numeric.info["qp_status"] is traj.info["qp_status"][k], k
        du[k] = np.abs(numeric.u - traj.u[k]).max()
        if numeric.info["qp_status"] is QPStatus.INFEASIBLE:
            live.append(drop_vacuous_rows(flt.build_qp(t, x, u_nom)).k)
    assert du.max() <= 1e-9, (du.max(), int(np.argmax(du)))
    return traj, live


def assert_in_c(traj, live):
    meta = traj.metadata["rollout"]
    assert meta["python_steps"] == 0, meta["python_reasons"]
    assert meta["compiled_fallbacks"] == len(live)


@pytest.mark.parametrize("x0", STARTS)
def test_four_discs_infeasible_steps_stay_in_c_with_the_numeric_steps_answer(x0):
    system = double_integrator(2)
    bounds = hocbf.InputBounds([-0.4, -0.4], [0.4, 0.4])
    flt = hocbf.HOCBFFilter(system, disc_barriers(system), bounds)
    traj, live = compare_along(system, GoToGoal(), flt, x0, 0.01, 3.0)
    assert len(live) >= 50 and set(live) == {4}  # every row live: no closed form
    assert_in_c(traj, live)


@pytest.mark.parametrize("x0", STARTS)
def test_type2_infeasible_steps_with_up_to_four_live_rows_stay_in_c(x0):
    system = double_integrator(2)
    bounds = hocbf.InputBounds([-0.4, -0.4], [0.4, 0.4])
    filters = [hocbf.HOCBFFilter(system, [bar], bounds) for bar in disc_barriers(system)]
    kinetic = [lambda x: 0.5 * (x[2] ** 2 + x[3] ** 2)] * len(filters)
    flt = hocbf.Type2Filter(filters, activation=kinetic)
    traj, live = compare_along(system, GoToGoal(), flt, x0, 0.01, 3.0)
    counts = Counter(live)
    assert counts[3] + counts[4] >= 30, counts  # the LP path, more than two live rows
    assert_in_c(traj, live)


@pytest.mark.parametrize(
    ("scenario", "method"),
    [("stress_moving_start", "proposed"), ("stress_moving_start_ae5", "fixed_k_F")],
)
def test_arm_qp55_infeasible_steps_have_the_numeric_steps_answer(scenario, method):
    sc = get_scenario(scenario)
    flt = sc.safety_filter(method)  # QP (55): one obstacle's filter
    traj, live = compare_along(sc.arm.system, sc.controller(), flt, sc.x0, sc.dt, sc.duration)
    assert len(live) >= 50
    assert_in_c(traj, live)


def test_the_chunk_loop_calls_the_runtimes_outcome_and_no_package_daqp():
    from hocbf.sim.chunk_loop import qp_loop_source

    source = qp_loop_source((2, 0, 3, 9), 4, 3, 1, np.eye(2), 3, 0, 4)
    assert source.count("hocbf_step_outcome(&solver") == 1
    for gone in ("daqp_quadprog", "hocbf_lv", "hocbf_set_relaxed", "relaxed_solver"):
        assert gone not in source, gone
