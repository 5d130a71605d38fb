"""Engines and batches: compiled (batched) rollouts give the simulate rows, batch by batch."""

import dataclasses
import io

import pytest
from study_cases import tiny

from hocbf.errors import SimulationError, StudySpecError
from hocbf.paper.families import FAMILIES
from hocbf.studies import batch
from hocbf.studies.batch import BatchTask, execute_batch
from hocbf.studies.engine import Engine
from hocbf.studies.plan import plan_tasks, split_evenly
from hocbf.studies.rollout import RolloutTask
from hocbf.studies.run import pending_tasks, run_study
from hocbf.studies.spec import load_spec, parse_spec
from hocbf.studies.store import StudyStore

# Only initial states vary; 0.6 s is long enough for certified-infeasible QPs of
# no_feasibility_constraint in two of the six rollouts (so steps done in Python, which
# leave the batch, are part of the comparison).
X0_ONLY = {
    "name": "x0_only",
    "family": "point_mass",
    "seed": 3,
    "n_rollouts": 6,
    "methods": ["proposed", "no_feasibility_constraint", "unfiltered"],
    "parameters": {
        "duration": 0.6,
        "v0_x": {"distribution": "uniform", "low": 1.0, "high": 2.0},
        "p0_y": {"distribution": "uniform", "low": -0.3, "high": 0.3},
    },
}
COLUMNS = ("min_b", "max_abs_u", "intervention_mean")
# rollout_batch gives simulate's states to round-off (docs/rollout.md measured <= 1.2e-13);
# the metrics must agree to 1e-8
TOL = 1e-8
EXACT = ("status", "infeasible_qps", "qp_steps", "n_steps", "seed", "inputs", "error")


def rows_of(db):
    with StudyStore.open(db) as store:
        return {(r["rollout_index"], r["method"]): r for r in store.rows()}


def run(spec_data, db, **kwargs):
    run_study(parse_spec(spec_data), db, workers=1, stream=io.StringIO(), **kwargs)
    return rows_of(db)


def assert_close_metrics(got, want, key):
    assert got.keys() == want.keys(), key
    for name, value in want.items():
        other = got[name]
        if isinstance(value, dict):
            assert_close_metrics(other, value, (key, name))
        elif isinstance(value, (list, float)):
            assert other == pytest.approx(value, rel=TOL, abs=TOL), (key, name)
        else:
            assert other == value, (key, name)


def test_batched_rows_equal_the_simulate_rows(tmp_path):
    simulated = run(X0_ONLY, tmp_path / "simulate.sqlite")
    batched = run({**X0_ONLY, "engine": "auto"}, tmp_path / "auto.sqlite", batch_size=4)
    assert batched.keys() == simulated.keys() and len(batched) == 18
    assert {r["metrics"]["engine"] for r in simulated.values()} == {"simulate"}
    assert {r["metrics"]["engine"] for r in batched.values()} == {"rollout_batch"}
    nfc = [r for (_, m), r in simulated.items() if m == "no_feasibility_constraint"]
    assert sum(r["infeasible_qps"] > 0 for r in nfc) >= 2  # the hard steps are covered
    for key, want in simulated.items():
        got = batched[key]
        for column in EXACT:
            assert got[column] == want[column], (key, column)
        for column in COLUMNS:
            assert got[column] == pytest.approx(want[column], rel=TOL, abs=TOL), (key, column)
        assert got["metrics"]["python_steps"] >= (want["infeasible_qps"] > 0)
        got_metrics = {**got["metrics"], "engine": None}
        del got_metrics["python_steps"]  # only the compiled loop has them
        want_metrics = {**want["metrics"], "engine": None}
        assert_close_metrics(got_metrics, want_metrics, key)


def test_auto_batches_the_baselines_now_that_they_compile(tmp_path):
    spec = {**X0_ONLY, "n_rollouts": 2, "methods": ["slack", "unfiltered"], "engine": "auto"}
    spec["parameters"] = {**X0_ONLY["parameters"], "duration": 0.1}
    tasks = list(plan_tasks(parse_spec(spec), pending_tasks(parse_spec(spec), set())))
    assert sorted((t.method, len(t.members)) for t in tasks if isinstance(t, BatchTask)) == [
        ("slack", 2),
        ("unfiltered", 2),
    ]
    rows = run(spec, tmp_path / "s.sqlite")
    engines = {m: r["metrics"]["engine"] for (_, m), r in rows.items()}
    assert engines == {"slack": "rollout_batch", "unfiltered": "rollout_batch"}
    assert all(r["status"] == "ok" for r in rows.values())


def test_engine_rollout_runs_the_optimal_decay_baseline(tmp_path):
    spec = {**X0_ONLY, "n_rollouts": 2, "methods": ["optimal_decay"], "engine": "rollout"}
    spec["parameters"] = {**X0_ONLY["parameters"], "duration": 0.1}
    rows = run(spec, tmp_path / "s.sqlite")
    assert {r["metrics"]["engine"] for r in rows.values()} <= {"rollout", "rollout_batch"}
    assert all(r["status"] == "ok" for r in rows.values())


def test_only_rollouts_that_share_every_other_input_are_batched():
    varied = tiny(n_rollouts=4, methods=["proposed"], engine="rollout")  # u_max varies too
    spec = parse_spec(varied)
    tasks = list(plan_tasks(spec, pending_tasks(spec, set())))
    assert all(isinstance(t, RolloutTask) and t.engine is Engine.ROLLOUT for t in tasks)
    assert len(tasks) == 4
    spec = parse_spec({**X0_ONLY, "n_rollouts": 10, "methods": ["unfiltered"], "engine": "rollout"})
    finished = {(0, "unfiltered"), (7, "unfiltered")}  # a resumed run batches what is left
    tasks = list(plan_tasks(spec, pending_tasks(spec, finished), batch_size=3))
    assert [[m.rollout_index for m in t.members] for t in tasks] == [
        [1, 2, 3],
        [4, 5, 6],
        [8, 9],
    ]


def test_split_evenly_uses_the_fewest_chunks_of_near_equal_size():
    assert [len(c) for c in split_evenly(list(range(65)), 64)] == [33, 32]
    assert [len(c) for c in split_evenly(list(range(10)), 4)] == [4, 3, 3]
    assert sum(split_evenly(list(range(7)), 7), []) == list(range(7))
    assert [len(c) for c in split_evenly(list(range(64)), 64, least_chunks=2)] == [32, 32]
    assert [len(c) for c in split_evenly(list(range(5)), 64, least_chunks=4)] == [3, 2]


def test_a_member_that_cannot_be_built_is_an_error_row_and_the_rest_still_run():
    inputs = parse_spec({**X0_ONLY, "parameters": {"duration": 0.1}}).inputs(0)
    starts = [(0.0, 0.0), (2.0, 0.1), (0.0, 0.2)]  # the second lies inside obstacle 1
    members = tuple(
        RolloutTask("point_mass", i, "proposed", i, {**inputs, "p0_x": x, "p0_y": y}, Engine.AUTO)
        for i, (x, y) in enumerate(starts)
    )
    rows = execute_batch(BatchTask("point_mass", "proposed", Engine.AUTO, members))
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    assert "inside obstacle 1" in rows[1]["error"]
    assert [r["rollout_index"] for r in rows] == [0, 1, 2]
    assert {rows[0]["metrics"]["engine"], rows[2]["metrics"]["engine"]} == {"rollout_batch"}
    assert all(r["wall_s"] > 0 and r["worker"] for r in rows)


def test_a_crashed_batched_run_resumes_without_duplicates_or_changes(tmp_path, monkeypatch):
    data = {**X0_ONLY, "parameters": {**X0_ONLY["parameters"], "duration": 0.1}, "engine": "auto"}
    spec, db = parse_spec(data), tmp_path / "s.sqlite"
    real_insert, calls = StudyStore.insert, []

    def crash_after_four(self, row):
        if len(calls) == 4:
            raise KeyboardInterrupt  # killed while the first batch's rows are written
        calls.append(row)
        real_insert(self, row)

    monkeypatch.setattr(StudyStore, "insert", crash_after_four)
    with pytest.raises(KeyboardInterrupt):
        run_study(spec, db, workers=1, stream=io.StringIO())
    monkeypatch.setattr(StudyStore, "insert", real_insert)
    before = rows_of(db)
    again = run_study(spec, db, workers=1, stream=io.StringIO())
    after = rows_of(db)
    assert (len(before), again.written, len(after)) == (4, 18 - 4, 18)
    assert all(after[key] == row for key, row in before.items())


def test_the_default_engine_keeps_the_identity_of_existing_specs():
    # the digest of studies/point_mass.toml before specs had an engine
    assert load_spec("studies/point_mass.toml").digest() == (
        "df320c642b5598fa678359032813bdd0be7ad3481ca3a77ee4da47da2c0ef023"
    )
    plain = parse_spec(tiny())
    assert "engine" not in plain.canonical() and plain.engine is Engine.SIMULATE
    assert parse_spec(tiny(engine="simulate")).digest() == plain.digest()
    auto = parse_spec(tiny(engine="auto"))
    assert auto.canonical()["engine"] == "auto" and auto.digest() != plain.digest()
    assert parse_spec(auto.canonical()) == auto  # the canonical form reads back


def test_a_bad_engine_names_the_valid_ones():
    valid = r"engine: expected one of \['simulate', 'rollout', 'auto'\], got str 'fast'"
    with pytest.raises(StudySpecError, match=valid):
        parse_spec(tiny(engine="fast"))


START_FIELDS = {"arm": {"qd0"}, "point_mass": {"p0", "v0"}}


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_x0_parameters_change_the_start_state_and_nothing_else(name):
    family = FAMILIES[name]
    base = {p.name: p.default for p in family.parameters}
    moved = {**base, **{k: base[k] - 0.05 for k in family.x0_parameters}}
    a, b = family.build(base), family.build(moved)
    differ = {f.name for f in dataclasses.fields(a) if getattr(a, f.name) != getattr(b, f.name)}
    assert differ == START_FIELDS[name]
    assert (a.x0 != b.x0).sum() == len(family.x0_parameters)


def test_a_batch_that_fails_as_a_whole_reruns_each_rollout_alone(monkeypatch):
    def one_run_failed(*args, **kwargs):
        raise SimulationError("state became non-finite at step 3")  # stops the whole call

    monkeypatch.setattr(batch, "rollout_batch", one_run_failed)
    short = {**X0_ONLY["parameters"], "duration": 0.1}
    data = {**X0_ONLY, "n_rollouts": 2, "methods": ["unfiltered"], "parameters": short}
    spec = parse_spec({**data, "engine": "auto"})
    (task,) = plan_tasks(spec, pending_tasks(spec, set()))
    rows = execute_batch(task)
    assert [(r["status"], r["metrics"]["engine"]) for r in rows] == [("ok", "rollout")] * 2
