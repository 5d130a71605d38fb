"""A family of the user's own (the example unicycle) through every path a built-in takes."""

import io
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest
from study_cases import comparable, toml_text
from user_family_cases import UNICYCLE, cli_env

from hocbf.studies.run import run_study
from hocbf.studies.spec import load_spec
from hocbf.studies.store import StudyStore

pytestmark = pytest.mark.skipif(not hasattr(os, "killpg"), reason="needs POSIX process groups")


def count(db) -> int:
    try:
        with sqlite3.connect(db, timeout=5) as conn:
            return conn.execute("SELECT COUNT(*) FROM rollouts").fetchone()[0]
    except sqlite3.OperationalError:  # not created yet
        return 0


def study(spec, db, log, workers=2) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "hocbf.cli", "study", str(spec), "--db", str(db)]
    cmd += ["--plugin", "unicycle_family", "--workers", str(workers)]
    with open(log, "ab") as out:  # its own session: killpg reaches the workers too
        return subprocess.Popen(cmd, env=cli_env(), stdout=out, stderr=out, start_new_session=True)


def test_unicycle_study_killed_and_resumed_via_plugin_equals_an_uninterrupted_run(
    tmp_path, unicycle
):
    spec_path, db, log = tmp_path / "u.toml", tmp_path / "u.sqlite", tmp_path / "log"
    spec_path.write_text(toml_text(UNICYCLE))
    spec = load_spec(spec_path)
    total = spec.n_rollouts * len(spec.methods)

    proc = study(spec_path, db, log)
    deadline = time.monotonic() + 120
    while count(db) < total // 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, log.read_text()
    with StudyStore.open(db) as store:
        before = store.rows()
    assert 0 < len(before) < total, "the kill must land while the study runs"

    # resumed in the driver process alone (the first run had the plugin in spawned workers)
    assert study(spec_path, db, log, workers=1).wait(timeout=300) == 0, log.read_text()
    assert f"{len(before)} already in" in log.read_text()
    with StudyStore.open(db) as store:
        resumed = store.rows()
    keys = {(r["rollout_index"], r["method"]): r for r in resumed}
    assert len(keys) == len(resumed) == total
    assert all(keys[r["rollout_index"], r["method"]] == r for r in before)  # byte for byte

    run_study(spec, tmp_path / "once.sqlite", workers=1, stream=io.StringIO())
    with StudyStore.open(tmp_path / "once.sqlite") as store:
        uninterrupted = store.rows()
    assert comparable(resumed) == comparable(uninterrupted)
    assert {r["status"] for r in resumed} == {"ok"}
    assert all(r["min_b"] >= 0 for r in resumed if r["method"] != "unfiltered")
