"""The arm family on runtime parameters: one filter per method, the rows of baked-in ones."""

import dataclasses
import io

import numpy as np
import pytest

from hocbf.paper.arm_shared import SharedArmScenario
from hocbf.paper.families import ARM, ArmStudyScenario, build_arm, defaults
from hocbf.sim.rollout import rollout
from hocbf.sim.simulate import simulate
from hocbf.studies.rollout import measure

# three obstacles on the sweep of the end effector, different boxes and weights
CASES = (
    dict(obstacle1_x=-1.0, obstacle1_y=2.2, obstacle1_radius=0.1, obstacle1_alpha_e=2.0,
         u_max=1.2, qd0_1=1.0),
    dict(obstacle1_x=-0.9, obstacle1_y=2.3, obstacle1_radius=0.14, obstacle1_alpha_e=5.0,
         u_max=0.7, qd0_1=1.4),
    dict(obstacle1_x=-1.15, obstacle1_y=2.05, obstacle1_radius=0.06, obstacle1_alpha_e=1.0,
         u_max=1.9, qd0_1=0.6),
)  # fmt: skip


def inputs(case):
    return {**defaults(ARM), "n_obstacles": 1, "duration": 0.4, "reference_duration": 3.0, **case}


def scenarios(case):
    shared = build_arm(inputs(case))
    fields = {f.name: getattr(shared, f.name) for f in dataclasses.fields(shared)}
    baked = ArmStudyScenario(**fields)
    return dataclasses.replace(shared, compile="vm"), dataclasses.replace(baked, compile="vm")


@pytest.mark.parametrize("method", ["proposed", "proposed_eq54", "no_feasibility_constraint"])
def test_shared_filters_give_the_rows_of_filters_with_the_obstacle_baked_in(method):
    counts = 0
    for case in CASES:
        shared, baked = scenarios(case)
        assert isinstance(shared, SharedArmScenario) and not hasattr(baked, "params")
        runs = []
        for sc in (shared, baked):
            flt = sc.safety_filter(method)
            params = getattr(sc, "params", None)
            traj = simulate(sc.system, sc.controller(), flt, x0=sc.x0, dt=sc.dt,
                            duration=sc.duration, params=params)  # fmt: skip
            runs.append((traj, measure(ARM.measure(sc, method, traj)), ARM.start_margins(sc)))
        (t1, m1, s1), (t2, m2, s2) = runs
        np.testing.assert_allclose(t1.x, t2.x, rtol=0, atol=1e-12)
        assert list(t1.status) == list(t2.status)
        for key in ("min_b", "max_abs_u", "intervention_mean"):
            assert m1[key] == pytest.approx(m2[key], rel=1e-12, abs=1e-12)
        assert m1["infeasible_qps"] == m2["infeasible_qps"]
        assert s1 == pytest.approx(s2, rel=1e-12, abs=1e-12)
        counts += m1["infeasible_qps"]
    if method == "proposed_eq54":
        assert counts > 0  # the comparison covers certified-infeasible steps too


def test_every_rollout_gets_the_one_filter_on_its_own_box_params_and_k_F0():
    a = build_arm({**inputs(CASES[0]), "obstacle1_k_F0": 1.0})
    b = build_arm({**inputs(CASES[1]), "obstacle1_k_F0": 3.0})
    fa, fb = a.safety_filter("proposed"), b.safety_filter("proposed")
    assert fa is not fb and fa.step is fb.step
    assert fa.bounds.at(0.0)[1][0] == 1.2 and fb.bounds.at(0.0)[1][0] == 0.7
    assert (fa.k_F0, fb.k_F0) == (1.0, 3.0)
    np.testing.assert_array_equal(a.params["obstacle1"], [-1.0, 2.2, 0.1, 2.0])
    assert a.system is b.system and a.position_barriers == b.position_barriers
    assert a.safety_filter("unfiltered") is None
    first = rollout(a.system, a.controller(), fa, x0=a.x0, dt=a.dt, duration=0.05,
                    params=a.params, compile="vm")  # fmt: skip
    second = rollout(b.system, b.controller(), fb, x0=b.x0, dt=b.dt, duration=0.05,
                     params=b.params, compile="vm")  # fmt: skip
    assert first.metadata["rollout"]["build_s"] == second.metadata["rollout"]["build_s"]


def test_two_obstacles_keep_a_filter_per_rollout():
    sc = build_arm({**defaults(ARM), "n_obstacles": 2})
    assert type(sc) is ArmStudyScenario and not hasattr(sc, "params")
    with pytest.raises(ValueError, match="one obstacle"):
        SharedArmScenario(**{f.name: getattr(sc, f.name) for f in dataclasses.fields(sc)})


SPEC = """
name = "arm_shared_batch"
family = "arm"
seed = 5
n_rollouts = 3
methods = ["proposed", "unfiltered"]
engine = "{engine}"
[parameters]
n_obstacles = 1
duration = 0.3
u_max = 1.0
qd0_1 = {{ distribution = "uniform", low = 0.5, high = 1.5 }}
obstacle1_x = -1.0
obstacle1_y = 2.2
obstacle1_radius = 0.1
"""


def test_rollouts_differing_only_in_x0_run_as_one_batch_with_the_shared_params(
    tmp_path, monkeypatch
):
    from hocbf.studies.run import run_study
    from hocbf.studies.spec import load_spec
    from hocbf.studies.store import StudyStore

    monkeypatch.setattr(SharedArmScenario, "rollout_compile", "vm")  # no C build in a test
    rows = {}
    for engine in ("auto", "simulate"):
        path = tmp_path / f"{engine}.toml"
        path.write_text(SPEC.format(engine=engine))
        db = tmp_path / f"{engine}.sqlite"
        run_study(load_spec(path), db, workers=1, stream=io.StringIO())
        with StudyStore.open(db) as store:
            rows[engine] = store.rows()
    assert {r["metrics"]["engine"] for r in rows["auto"]} == {"rollout_batch"}
    assert sum(r["infeasible_qps"] for r in rows["auto"]) > 0
    for a, b in zip(rows["auto"], rows["simulate"], strict=True):
        assert (a["rollout_index"], a["method"], a["status"]) == (
            b["rollout_index"], b["method"], b["status"]
        )  # fmt: skip
        assert (a["infeasible_qps"], a["qp_steps"]) == (b["infeasible_qps"], b["qp_steps"])
        assert a["min_b"] == pytest.approx(b["min_b"], rel=1e-8, abs=1e-10)
