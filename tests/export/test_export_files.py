"""What export_c writes, and the errors it raises for a Function or metadata off contract."""

from __future__ import annotations

import json
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest
from export_standins import di_rows, double_integrator, needs_cc

from hocbf.errors import DimensionError
from hocbf.export import DaqpNotFoundError, ExportError, export_c, locate_daqp, run_driver


def test_export_writes_sources_header_build_files_and_readme(tmp_path):
    standin = double_integrator()
    export = export_c(standin.step, tmp_path, "di_flt", **standin.export_kwargs())
    names = {p.name for p in tmp_path.iterdir()}
    assert {
        "di_flt.c",
        "di_flt.h",
        "di_flt_qp_data.c",
        "di_flt_qp_data.h",
        "di_flt_driver.c",
        "Makefile",
        "CMakeLists.txt",
        "README.md",
        "export.json",
    } <= names
    header = (tmp_path / "di_flt.h").read_text()
    for symbol in (
        "int di_flt_init(di_flt_workspace *ws)",
        "int di_flt_step(",
        "di_flt_diagnostics(",
        "di_flt_active_rows(",
        "DI_FLT_DIAG_PSI1_OFFSET 1",
        "DI_FLT_OVERLAP = 4",
    ):
        assert symbol in header
    readme = (tmp_path / "README.md").read_text()
    assert export.daqp.version in readme and "make" in readme
    meta = json.loads((tmp_path / "export.json").read_text())
    assert meta["sizes"] == {"n": 4, "q": 2, "n_p": 3, "n_s": 3, "nz": 2, "k": 2, "d": 2}
    assert export.code_bytes == (tmp_path / "di_flt_qp_data.c").stat().st_size


def test_nothing_of_daqp_is_copied(tmp_path):
    standin = double_integrator()
    export_c(standin.step, tmp_path, "di_flt", **standin.export_kwargs())
    daqp_headers = {p.name for p in locate_daqp().include_dir.iterdir()}
    assert not daqp_headers & {p.name for p in tmp_path.iterdir()}


@pytest.mark.parametrize("name", ["2fast", "arm-filter", "main", ""])
def test_name_must_be_a_c_identifier(tmp_path, name):
    standin = double_integrator()
    with pytest.raises(ExportError, match="C identifier"):
        export_c(standin.step, tmp_path, name, **standin.export_kwargs())


def test_wrong_state_count_names_the_input(tmp_path):
    standin = double_integrator()
    kwargs = {**standin.export_kwargs(), "n_states": 5}
    with pytest.raises(DimensionError, match=r"input 1 \(x\) must be a column of 5"):
        export_c(standin.step, tmp_path, "di_flt", **kwargs)


def test_function_with_wrong_outputs_is_refused(tmp_path):
    x = ca.SX.sym("x")
    with pytest.raises(ExportError, match="9 inputs"):
        export_c(ca.Function("f", [x], [x]), tmp_path, "f_flt", n_states=1, n_controls=1)


def test_settings_of_wrong_length_are_refused(tmp_path):
    standin = double_integrator()
    kwargs = {**standin.export_kwargs(), "settings_values": [1.0, 2.0]}
    with pytest.raises(DimensionError, match="settings_values must have 3 entries"):
        export_c(standin.step, tmp_path, "di_flt", **kwargs)


def test_missing_daqp_location_says_what_was_looked_for(tmp_path):
    with pytest.raises(DaqpNotFoundError, match="libdaqpstat.a"):
        locate_daqp(tmp_path)


@needs_cc
@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake")
def test_cmake_build_gives_the_same_driver_output(tmp_path, di_export):
    standin, made = di_export
    src = tmp_path / "src"
    export = export_c(standin.step, src, "di_filter", **standin.export_kwargs())
    for cmd in (
        ["cmake", "-S", str(src), "-B", str(tmp_path / "b"), "-DCMAKE_BUILD_TYPE=Release"],
        ["cmake", "--build", str(tmp_path / "b")],
    ):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stdout + proc.stderr
    shutil.copy(tmp_path / "b" / "di_filter_driver", export.driver)
    rows = di_rows(500, seed=13)
    by_cmake, by_make = run_driver(export, rows), run_driver(made, rows)
    np.testing.assert_array_equal(by_cmake.status, by_make.status)
    np.testing.assert_allclose(by_cmake.u, by_make.u, rtol=0, atol=1e-12)


@needs_cc
def test_daqp_from_an_install_prefix(tmp_path, di_export):
    """A prefix with include/daqp/*.h and lib/libdaqpstat.a (here: links to CasADi's)."""
    bundled = locate_daqp()
    prefix = tmp_path / "prefix"
    (prefix / "include").mkdir(parents=True)
    (prefix / "lib").mkdir()
    (prefix / "include" / "daqp").symlink_to(bundled.include_dir)
    (prefix / "lib" / "libdaqpstat.a").symlink_to(bundled.library)
    found = locate_daqp(prefix)
    assert found.library == bundled.library.resolve() and found.source_dir is None
    standin, made = di_export
    export = export_c(
        standin.step, tmp_path / "out", "di_filter", daqp=prefix, **standin.export_kwargs()
    )
    assert str(prefix) in (tmp_path / "out" / "README.md").read_text()
    from hocbf.export import build

    build(export)
    rows = di_rows(300, seed=23)
    np.testing.assert_array_equal(run_driver(export, rows).status, run_driver(made, rows).status)
