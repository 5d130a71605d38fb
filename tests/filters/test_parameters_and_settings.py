"""Runtime parameters equal constants; live settings reach every path; the rest is fixed."""

import numpy as np
import pytest

import hocbf
from hocbf.errors import DimensionError, NonFiniteInputError, ReadOnlySettingError
from hocbf.models import disc_obstacle, double_integrator
from hocbf.paper.scenarios.registry import get_scenario

DI = double_integrator(2)
BOX = hocbf.InputBounds([-1.5, -1.5], [1.5, 1.5])
ALPHAS = [hocbf.Linear(2.0), hocbf.Linear(3.0)]


def disc_with_params(x, p):
    return (x[0] - p[0]) ** 2 + (x[1] - p[1]) ** 2 - p[2] ** 2


@pytest.mark.parametrize("kind", ["plain", "feasibility"])
def test_a_parameterised_filter_equals_filters_built_with_those_constants(kind):
    bar = hocbf.HOCBF(DI, disc_with_params, ALPHAS, name="disc", n_params=3)
    make = {
        "plain": lambda b: hocbf.HOCBFFilter(DI, b, BOX, compile="vm"),
        "feasibility": lambda b: hocbf.FeasibilityGuaranteedFilter(DI, b, BOX, k_F0=0.7,
                                                                   compile="vm"),
    }[kind]  # fmt: skip
    flt = make(bar)
    rng = np.random.default_rng(11)
    obstacles = [np.array([*rng.uniform(-1, 1, 2), rng.uniform(0.2, 0.6)]) for _ in range(10)]
    constant = [make(hocbf.HOCBF(DI, disc_obstacle(o[:2], o[2]), ALPHAS)) for o in obstacles]
    statuses = set()
    for i in range(1000):
        k = i % len(obstacles)
        x = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)])
        u_nom = rng.uniform(-3, 3, 2)
        got = flt.solve(0.0, x, u_nom, params={"disc": obstacles[k]})
        want = constant[k].solve(0.0, x, u_nom)
        assert got.status is want.status
        np.testing.assert_allclose(got.u, want.u, rtol=0, atol=1e-12)
        if kind == "feasibility":
            np.testing.assert_allclose(got.info["k_F"], want.info["k_F"], rtol=1e-12, atol=1e-12)
        statuses.add(got.status)
    assert hocbf.QPStatus.OPTIMAL in statuses


def test_params_are_checked_by_name_and_size():
    bar = hocbf.HOCBF(DI, disc_with_params, ALPHAS, name="disc", n_params=3)
    flt = hocbf.HOCBFFilter(DI, bar, BOX, compile="vm")
    x, u = np.array([1.0, 1.0, 0.0, 0.0]), np.zeros(2)
    assert flt.parameters == {"disc": 3}
    np.testing.assert_array_equal(
        flt.solve(0.0, x, u, params=[0, 0, 0.3]).u, flt.solve(0.0, x, u, {"disc": [0, 0, 0.3]}).u
    )
    with pytest.raises(DimensionError, match="needs runtime parameters"):
        flt.solve(0.0, x, u)
    with pytest.raises(DimensionError, match="unknown barrier name"):
        flt.solve(0.0, x, u, params={"disc": [0, 0, 0.3], "other": [1.0]})
    with pytest.raises(DimensionError, match="must have 3 values"):
        flt.solve(0.0, x, u, params={"disc": [0, 0]})
    with pytest.raises(NonFiniteInputError):
        flt.solve(0.0, x, u, params=[0, np.nan, 0.3])


def test_live_k_F0_reaches_the_numeric_step_and_the_rollout():
    sc = get_scenario("case1")
    flt = sc.safety_filter("proposed")
    x = np.array([0.3, 0.1, 0.5, 0.8, -0.4, 0.9])
    before = flt.solve(0.0, x, np.zeros(3)).info["k_F"]
    flt.k_F0 = 50.0
    after = flt.solve(0.0, x, np.zeros(3)).info["k_F"]
    assert before != after and after >= 50.0
    kwargs = dict(x0=sc.x0, dt=sc.dt, duration=0.2)
    fast = hocbf.rollout(sc.arm.system, sc.controller(), flt, **kwargs)
    slow = hocbf.simulate(sc.arm.system, sc.controller(), flt, **kwargs)
    assert np.min(fast.info["k_F"]) >= 50.0
    np.testing.assert_allclose(fast.u, slow.u, atol=1e-9)


def test_a_live_setting_of_a_sub_filter_reaches_its_type2_filter():
    sc = get_scenario("case2")
    flt = sc.safety_filter("proposed")
    x = np.array([0.3, 0.1, 0.5, 0.8, -0.4, 0.9])
    flt.solve(0.0, x, np.zeros(3))  # the Type-2 step is built and running
    flt.filters[0].k_F0 = 123.0
    assert flt.settings[f"k_F0/{flt.filters[0].row.name}"] == 123.0


def test_settings_fixed_at_construction_raise_instead_of_diverging():
    flt = hocbf.FeasibilityGuaranteedFilter(DI, hocbf.HOCBF(DI, disc_obstacle((0, 0), 0.5), ALPHAS),
                                            BOX)  # fmt: skip
    for name, value in (("b_F_tol", 0.1), ("adapt_k_F", False), ("alpha_F", hocbf.Linear(2.0)),
                        ("solver", "quadprog"), ("weight", np.eye(2))):  # fmt: skip
        with pytest.raises(ReadOnlySettingError, match=name):
            setattr(flt, name, value)
    with pytest.raises(ValueError, match="k_F0"):
        flt.k_F0 = -1.0
