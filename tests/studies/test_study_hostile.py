"""Hostile files and sizes give exit 2 with one line, never a traceback, and lose no row."""

import hashlib
import sqlite3
import threading

import pytest
from study_cases import toml_text

from hocbf.cli import main
from hocbf.errors import StudyDatabaseError, StudySpecError
from hocbf.studies import store as store_module
from hocbf.studies.family import Setup
from hocbf.studies.limits import max_rows, max_steps
from hocbf.studies.spec import parse_spec
from hocbf.studies.store import COLUMN_NAMES, StudyStore

SPEC = {"family": "point_mass", "seed": 1, "n_rollouts": 300, "methods": ["unfiltered"]}


def fake_row(index):
    row = dict.fromkeys(COLUMN_NAMES)
    row.update(rollout_index=index, method="unfiltered", seed=index, status="ok", min_b=0.5)
    row.update(infeasible_qps=0, max_abs_u=1.0, intervention_mean=0.0, qp_steps=0, n_steps=9)
    row.update(step_us=1.0)
    row.update(inputs={"u_max": 1.0}, metrics={"note": "x" * 200})
    return row


def study_db(tmp_path, rows, spec=SPEC):
    """A spec file and its database holding ``rows`` fake rows."""
    path, db = tmp_path / "s.toml", tmp_path / "s.sqlite"
    path.write_text(toml_text(spec))
    with StudyStore.for_spec(db, parse_spec(spec)) as store:
        for i in range(rows):
            store.insert(fake_row(i))
    with sqlite3.connect(db) as conn:  # fold the WAL into the file: the bytes are the rows
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    return path, db


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def one_line_exit_2(capsys, argv, *needles):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


def test_a_database_with_corrupted_pages_is_refused_for_run_and_summary(tmp_path, capsys):
    spec, db = study_db(tmp_path, 100)
    data = bytearray(db.read_bytes())
    page = 4096  # the schema (page 1) survives; the row pages do not
    data[2 * page :] = bytes((7 * b + 13) % 256 for b in data[2 * page :])
    db.write_bytes(bytes(data))
    before = digest(db)
    one_line_exit_2(capsys, ["study", str(spec), "--db", str(db)], "damaged", ".recover")
    one_line_exit_2(capsys, ["study", "--summary", str(db)], "damaged")
    assert digest(db) == before  # nothing written into the damaged file


@pytest.fixture
def read_only(monkeypatch, tmp_path):
    """Makes the study database and its folder read-only (root ignores file modes, so
    there the permission check sees the file as read-only)."""
    import os

    def apply(db):
        db.chmod(0o444)
        db.parent.chmod(0o555)
        if os.geteuid() == 0:
            real = os.access
            monkeypatch.setattr(
                store_module.os,
                "access",
                lambda p, mode: False if str(p) == str(db) and mode == os.W_OK else real(p, mode),
            )

    yield apply
    tmp_path.chmod(0o755)


def test_a_read_only_database_with_rows_to_write_is_refused_before_running(
    tmp_path, capsys, read_only
):
    spec, db = study_db(tmp_path, 3)
    before = digest(db)
    read_only(db)
    one_line_exit_2(
        capsys, ["study", str(spec), "--db", str(db)], "read-only", "297 rows still to write"
    )
    assert digest(db) == before


def test_a_complete_read_only_database_still_runs_and_summarises(tmp_path, capsys, read_only):
    spec, db = study_db(tmp_path, 3, {**SPEC, "n_rollouts": 3})
    read_only(db)
    assert main(["study", str(spec), "--db", str(db)]) == 0
    assert main(["study", "--summary", str(db), "--out", str(tmp_path.parent / "ro-sum")]) == 0


def test_a_horizon_too_long_for_the_machine_is_a_spec_error(tmp_path, capsys):
    spec = tmp_path / "long.toml"
    spec.write_text(toml_text({**SPEC, "parameters": {"duration": 1e9}}))
    one_line_exit_2(
        capsys, ["study", str(spec)], "parameters.duration / parameters.dt", "steps per rollout"
    )
    assert not (tmp_path / "long.sqlite").exists()
    longest = (max_steps() + 10) * 0.002  # just past the bound at dt = 2 ms
    with pytest.raises(StudySpecError, match="more than this machine can hold"):
        parse_spec(
            {
                **SPEC,
                "parameters": {
                    "duration": {"distribution": "uniform", "low": 1.0, "high": longest}
                },
            }
        )
    parse_spec({**SPEC, "parameters": {"duration": (max_steps() - 10) * 0.002}})  # fits


def test_too_many_rows_for_the_machine_is_a_spec_error():
    with pytest.raises(StudySpecError, match="rows, more than this machine can track"):
        parse_spec({**SPEC, "n_rollouts": max_rows() + 1})


def test_a_family_without_horizon_parameters_is_bounded_when_built():
    from hocbf.models import double_integrator

    args = dict(system=double_integrator(1), barriers=(), filters={}, controller=lambda: None)
    with pytest.raises(ValueError, match="steps per rollout"):
        Setup(**args, x0=[0.0, 0.0], dt=1e-3, duration=1e9)


def test_a_spec_that_is_not_utf8_is_refused(tmp_path, capsys):
    spec = tmp_path / "latin1.toml"
    spec.write_bytes('name = "caf\u00e9"\n'.encode("latin-1") + toml_text(SPEC).encode())
    one_line_exit_2(capsys, ["study", str(spec)], "not UTF-8", "0xe9 at offset 11")


def test_a_deeply_nested_array_is_refused(tmp_path, capsys):
    spec = tmp_path / "deep.toml"
    spec.write_text(toml_text(SPEC) + "x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    one_line_exit_2(capsys, ["study", str(spec)], "nested too deeply")


def test_a_spec_file_of_more_than_a_mebibyte_is_refused(tmp_path, capsys):
    spec = tmp_path / "big.toml"
    spec.write_text(toml_text(SPEC) + "# " + "x" * (1 << 20) + "\n")
    one_line_exit_2(capsys, ["study", str(spec)], "larger than 1048576 bytes")


@pytest.mark.parametrize("attempt", range(3))
def test_runs_creating_a_fresh_database_at_once_all_succeed(tmp_path, attempt):
    # the race of two `hocbf study` runs on a new file: both saw no tables, both created
    db, spec = tmp_path / f"fresh{attempt}.sqlite", parse_spec(SPEC)
    start, errors = threading.Barrier(6), []

    def open_it():
        start.wait()
        try:
            StudyStore.for_spec(db, spec).close()
        except Exception as err:  # pragma: no cover - what the test looks for
            errors.append(err)

    threads = [threading.Thread(target=open_it) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT COUNT(*) FROM meta WHERE key = 'spec_hash'").fetchone() == (1,)


def test_a_row_another_run_wrote_first_is_skipped_when_equal(tmp_path):
    with StudyStore.for_spec(tmp_path / "s.sqlite", parse_spec(SPEC)) as store:
        assert store.insert(fake_row(0))
        assert not store.insert({**fake_row(0), "wall_s": 9.0})  # same rollout, other timing
        with pytest.raises(StudyDatabaseError, match="with other values"):
            store.insert({**fake_row(0), "min_b": -1.0})
        assert store.count() == 1


def test_a_read_only_database_with_rows_still_in_its_wal_shows_them(tmp_path, monkeypatch):
    import os

    db = tmp_path / "w.sqlite"
    writer = StudyStore.for_spec(db, parse_spec(SPEC))  # kept open: its rows stay in the WAL
    try:
        for i in range(5):
            writer.insert(fake_row(i))
        assert (tmp_path / "w.sqlite-wal").stat().st_size > 0
        real = os.access
        monkeypatch.setattr(
            store_module.os, "access", lambda p, m: False if str(p) == str(db) else real(p, m)
        )
        with StudyStore.open(db) as reader:  # read-only: must not open it as immutable
            assert reader.count() == 5
    finally:
        writer.close()
