"""The Ray backend on a cluster of three nodes simulated on this machine (a head and two
workers, one CPU each): the rows equal the local backend's, also when a worker node dies
in the middle of the study, and the user family's plugin reaches every node."""

import io
import os

import pytest
from study_cases import comparable
from user_family_cases import EXAMPLES, UNICYCLE

from hocbf.errors import HocbfError
from hocbf.studies.backends import RayBackend
from hocbf.studies.run import run_study
from hocbf.studies.spec import parse_spec
from hocbf.studies.store import StudyStore

ray = pytest.importorskip("ray", reason="the Ray backend needs ray: pip install 'hocbf[ray]'")
cluster_utils = pytest.importorskip("ray.cluster_utils")
PLUGIN = ("unicycle_family",)


@pytest.fixture(scope="module")
def cluster():
    # every node's worker processes inherit this environment: they import the same hocbf
    # and the plugin module from the same paths (on real machines: install both on each)
    path = os.pathsep.join(p for p in (str(EXAMPLES), os.environ.get("PYTHONPATH")) if p)
    previous = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = path
    # authentication off on every node and in this driver alike (the cluster sets
    # RAY_AUTH_MODE in this process): a driver whose mode differs cannot connect
    made = cluster_utils.Cluster(
        initialize_head=True, head_node_args={"num_cpus": 1}, enable_token_auth=False
    )
    workers = [made.add_node(num_cpus=1) for _ in range(2)]
    made.wait_for_nodes()
    ray.init(address=made.address, logging_level="WARNING")
    yield made, workers
    ray.shutdown()
    made.shutdown()
    if previous is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = previous


def rows(db):
    with StudyStore.open(db) as store:
        return store.rows()


def test_rows_equal_the_local_backends_when_a_node_dies_mid_study(
    tmp_path, cluster, monkeypatch, unicycle
):
    made, workers = cluster
    spec = parse_spec({**UNICYCLE, "n_rollouts": 5})
    total = spec.n_rollouts * len(spec.methods)
    real_insert, written = StudyStore.insert, []

    def insert_then_kill_a_node(self, row):
        written.append(row["worker"])
        if len(written) == 3:  # a node dies with tasks in flight; Ray reruns them
            made.remove_node(workers[0], allow_graceful=False)
        return real_insert(self, row)

    monkeypatch.setattr(StudyStore, "insert", insert_then_kill_a_node)
    # 3 CPUs at the start: the study must wait for (and size its pool by) all of them
    result = run_study(
        spec,
        tmp_path / "ray.sqlite",
        backend="ray",
        plugins=PLUGIN,
        min_cpus=3,
        stream=io.StringIO(),
    )
    monkeypatch.setattr(StudyStore, "insert", real_insert)
    assert result.complete and result.written == total
    assert workers[0] not in made.worker_nodes and len(written) == total  # died mid-study
    run_study(spec, tmp_path / "local.sqlite", workers=1, stream=io.StringIO())
    by_ray, by_local = rows(tmp_path / "ray.sqlite"), rows(tmp_path / "local.sqlite")
    assert comparable(by_ray) == comparable(by_local)
    assert len({r["worker"] for r in by_ray}) >= 2  # the rows came from several processes


def test_a_node_without_the_family_module_stops_the_study_with_one_line(tmp_path, cluster):
    # registered here, in a test module the nodes cannot import: the first task says so
    from test_study_registry import coasting_family

    from hocbf.studies import PluginError, register_family, unregister_family

    register_family("coasting_here", coasting_family())
    try:
        spec = parse_spec({"family": "coasting_here", "seed": 1, "n_rollouts": 2, "methods": "all"})
        with pytest.raises(PluginError, match="cannot import it in process") as err:
            run_study(spec, tmp_path / "r.sqlite", backend="ray", stream=io.StringIO())
    finally:
        unregister_family("coasting_here")
    assert "\n" not in str(err.value) and "test_study_ray_cluster" in str(err.value)


def test_too_few_cpus_after_the_wait_is_a_clear_error(cluster):
    backend = RayBackend(min_cpus=99)
    backend.wait_s = 0.5
    with pytest.raises(HocbfError, match="fewer than the 99 asked for"):
        list(backend.run(iter(())))
