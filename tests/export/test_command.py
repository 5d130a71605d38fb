"""``hocbf export``: a filter from a user's Python file, and the errors it reports."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from export_standins import di_rows, double_integrator, needs_cc, reference_rows

from hocbf.cli import main
from hocbf.export import Export, run_driver

USER_FILE = """
import sys
sys.path.insert(0, {tests!r})
from export_standins import double_integrator

_s = double_integrator()
FILTER = {{"step_function": _s.step, **_s.export_kwargs()}}
"""


def _user_module(tmp_path: Path) -> Path:
    path = tmp_path / "my_filter.py"
    path.write_text(USER_FILE.format(tests=str(Path(__file__).parent)))
    return path


@needs_cc
def test_export_from_a_user_module_builds_and_matches_python(tmp_path):
    out = tmp_path / "out"
    code = main(
        [
            "export",
            "--module",
            str(_user_module(tmp_path)),
            "--object",
            "FILTER",
            "--out",
            str(out),
            "--name",
            "mine",
            "--build",
        ]
    )
    assert code == 0
    standin = double_integrator()
    export = Export.load(out)
    assert export.name == "mine" and export.driver.is_file()
    rows = di_rows(300, seed=14)
    result = run_driver(export, rows)
    _, codes = reference_rows(standin, rows)
    np.testing.assert_array_equal(result.status, codes)


def test_unknown_object_lists_what_the_module_defines(tmp_path, capsys):
    code = main(
        [
            "export",
            "--module",
            str(_user_module(tmp_path)),
            "--object",
            "NOPE",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert code == 2
    assert "defines no 'NOPE'" in capsys.readouterr().err


def test_filter_name_and_module_are_exclusive(tmp_path, capsys):
    code = main(["export", "arm-qp55", "--module", "x.py", "--object", "F", "--out", str(tmp_path)])
    assert code == 2
    assert "built-in filter name or --module" in capsys.readouterr().err


def test_export_is_listed_in_the_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["export", "--help"])
    out = capsys.readouterr().out
    assert exit_info.value.code == 0 and "--module" in out and "arm-qp55" in out
