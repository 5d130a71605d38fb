"""Trajectory files: what save writes load reads back; bad files get clear errors."""

import enum
import io
import zipfile

import numpy as np
import pytest

from hocbf.errors import HocbfError, TrajectoryFileError
from hocbf.qp import QPStatus
from hocbf.sim import trajectory_file
from hocbf.sim.trajectory import Trajectory


def make(n_steps=4, **info):
    t = np.arange(n_steps + 1) * 0.1
    status = np.array([QPStatus.OPTIMAL] * n_steps, dtype=object)
    return Trajectory(
        t,
        np.zeros((n_steps + 1, 2)),
        np.ones((n_steps, 1)),
        np.ones((n_steps, 1)),
        status,
        {"b": np.linspace(0, 1, n_steps), **info},
        {"dt": 0.1},
    )


def members(traj, tmp_path, **replace):
    """The arrays save writes, with some replaced (None drops a member)."""
    path = traj.save(tmp_path / "ok")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    for key, value in replace.items():
        key = key.replace("__", "/")
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    return bad


def test_enum_info_round_trips_with_absent_steps(tmp_path):
    qp_status = np.array([QPStatus.OPTIMAL, None, QPStatus.FAILED, QPStatus.OPTIMAL], dtype=object)
    traj = make(qp_status=qp_status, reason=np.array(["", "x", "", "y"]))
    back = Trajectory.load(traj.save(tmp_path / "run"))
    assert list(back.info["qp_status"]) == list(qp_status)
    assert list(back.info["reason"]) == ["", "x", "", "y"]
    np.testing.assert_array_equal(back.info["b"], traj.info["b"])
    assert list(back.status) == list(traj.status) and back.metadata == traj.metadata


def test_x_with_too_few_rows_is_refused(tmp_path):
    path = members(make(), tmp_path, x=np.zeros((2, 2)))
    with pytest.raises(TrajectoryFileError, match=r"x must have shape \(5, ·\).* got \(2, 2\)"):
        Trajectory.load(path)


def test_info_with_wrong_row_count_is_refused(tmp_path):
    path = members(make(), tmp_path, info__b=np.zeros(3))
    with pytest.raises(TrajectoryFileError, match=r"info\['b'\] must have 4 rows"):
        Trajectory.load(path)


@pytest.mark.parametrize("member", ["t", "u", "status", "metadata_json"])
def test_missing_member_is_named(tmp_path, member):
    path = members(make(), tmp_path, **{member: None})
    with pytest.raises(TrajectoryFileError, match=rf"member '{member}' is missing"):
        Trajectory.load(path)


def test_unknown_status_name_lists_the_valid_ones(tmp_path):
    path = members(make(), tmp_path, status=np.array(["OPTIMAL", "BOGUS", "OPTIMAL", "FAILED"]))
    with pytest.raises(TrajectoryFileError, match=r"status\[1\] = 'BOGUS' .* valid: OPTIMAL"):
        Trajectory.load(path)


def _npy_header_only(shape):
    """A .npy member whose header claims ``shape`` float64 but holds no data."""
    buf = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(buf, header)
    return buf.getvalue()


def test_header_claiming_gigabytes_is_refused_before_allocating(tmp_path):
    path = members(make(), tmp_path)
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr("info/huge.npy", _npy_header_only((4, 1 << 28)))  # 8 GiB claimed
    assert path.stat().st_size < 10_000
    with pytest.raises(TrajectoryFileError, match=r"would take \d+ bytes > max_bytes"):
        Trajectory.load(path)


def test_the_cap_can_be_lowered_and_save_respects_it(tmp_path):
    traj = make(n_steps=1000)
    path = traj.save(tmp_path / "run")
    with pytest.raises(TrajectoryFileError, match="max_bytes = 1000"):
        Trajectory.load(path, max_bytes=1000)
    with pytest.raises(TrajectoryFileError, match="a load would refuse"):
        traj.save(tmp_path / "small", max_bytes=1000)
    assert not (tmp_path / "small.npz").exists()


def test_truncated_member_is_a_clear_error(tmp_path):
    path = members(make(), tmp_path)
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr("info/short.npy", _npy_header_only((4,)))  # header, no data
    with pytest.raises(TrajectoryFileError, match="cannot read the arrays"):
        Trajectory.load(path)


def test_object_member_is_refused(tmp_path):
    path = members(make(), tmp_path)
    buf = io.BytesIO()
    np.save(buf, np.array([{"a": 1}] * 4, dtype=object), allow_pickle=True)
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr("info/obj.npy", buf.getvalue())
    with pytest.raises(TrajectoryFileError, match="must be real, bool or str, got dtype object"):
        Trajectory.load(path)


def test_not_a_zip_and_unexpected_members_are_refused(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file at all")
    with pytest.raises(TrajectoryFileError, match="is not a trajectory file"):
        Trajectory.load(junk)
    path = members(make(), tmp_path, extra=np.zeros(3))
    with pytest.raises(TrajectoryFileError, match="unexpected member 'extra'"):
        Trajectory.load(path)


def test_bad_metadata_json_is_refused(tmp_path):
    path = members(make(), tmp_path, metadata_json=np.array("[" * 100_000))
    with pytest.raises(TrajectoryFileError, match="metadata_json is not valid JSON"):
        Trajectory.load(path)


def test_save_refuses_object_info_it_could_not_read_back(tmp_path):
    traj = make(stuff=np.array([object()] * 4, dtype=object))
    with pytest.raises(TrajectoryFileError, match=r"info\['stuff'\] must hold numbers"):
        traj.save(tmp_path / "run")
    assert not (tmp_path / "run.npz").exists()


def test_save_refuses_enums_load_cannot_restore(tmp_path):
    class Colour(enum.Enum):
        RED = 1

    traj = make(colour=np.array([Colour.RED] * 4, dtype=object))
    with pytest.raises(TrajectoryFileError, match="Colour members, which a load cannot restore"):
        traj.save(tmp_path / "run")


def test_object_info_of_numbers_is_saved_as_floats(tmp_path):
    traj = make(k=np.array([1, 2.5, 3, 4], dtype=object))
    back = Trajectory.load(traj.save(tmp_path / "run"))
    np.testing.assert_array_equal(back.info["k"], [1.0, 2.5, 3.0, 4.0])


def test_trajectory_file_error_is_a_hocbf_value_error():
    assert issubclass(TrajectoryFileError, HocbfError)
    assert issubclass(TrajectoryFileError, ValueError)
    assert trajectory_file.MAX_LOAD_BYTES == 1 << 30
