"""The exported step under valgrind's memcheck: no invalid access, no leak, and no heap
allocation per step (the allocation count does not grow with the number of steps)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from export_standins import arm_rows, di_rows, needs_cc

from hocbf.export import run_driver

pytestmark = [
    needs_cc,
    pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind"),
]

VALGRIND = [
    "valgrind",
    "--tool=memcheck",
    "--error-exitcode=99",
    "--leak-check=full",
    "--errors-for-leak-kinds=definite,indirect",
]
# Only for the DAQP bundled with CasADi, and only its own one-past read (see the file).
BUNDLED_DAQP = [f"--suppressions={Path(__file__).with_name('daqp_bundled.supp')}"]


def _valgrind(export) -> list[str]:
    return VALGRIND + (BUNDLED_DAQP if not export.daqp.new_api else [])


def _heap_allocs(export, rows, tmp_path) -> int:
    rows.astype("<f8").tofile(tmp_path / "in.f64")
    proc = subprocess.run(
        [
            *_valgrind(export),
            str(export.driver),
            str(tmp_path / "in.f64"),
            str(tmp_path / "out.f64"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    match = re.search(r"total heap usage: ([\d,]+) allocs", proc.stderr)
    assert match, proc.stderr
    return int(match.group(1).replace(",", ""))


@pytest.mark.parametrize("which", ["di", "arm"])
def test_memcheck_clean_on_every_status(which, di_export, arm_export):
    standin, export = di_export if which == "di" else arm_export
    rows = di_rows(150, seed=11) if which == "di" else arm_rows(150, seed=11)
    rows[0, 1] = np.nan  # a non-finite state as well
    result = run_driver(export, rows, prefix=_valgrind(export))  # raises on memcheck errors
    assert len(set(result.status.tolist())) >= 2


def test_step_allocates_nothing(arm_export, tmp_path):
    _, export = arm_export
    rows = arm_rows(100, seed=12)
    few = _heap_allocs(export, rows[:5], tmp_path)
    many = _heap_allocs(export, rows, tmp_path)
    assert few == many


@pytest.mark.skipif(
    not os.environ.get("HOCBF_DAQP_SOURCE"),
    reason="set HOCBF_DAQP_SOURCE to a DAQP source tree (e.g. csrc/ of its sdist)",
)
def test_memcheck_clean_with_daqp_from_its_sources(tmp_path):
    from export_standins import arm_qp55

    from hocbf.export import build, export_c

    standin = arm_qp55()
    export = export_c(
        standin.step,
        tmp_path,
        "arm_src",
        daqp=os.environ["HOCBF_DAQP_SOURCE"],
        **standin.export_kwargs(),
    )
    build(export, jobs=2)
    rows = arm_rows(300, seed=11)
    result = run_driver(export, rows, prefix=VALGRIND)  # no suppressions
    assert len(set(result.status.tolist())) >= 2
