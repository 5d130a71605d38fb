"""Registering families: from Python, from an entry point, from --plugin; a spec is data."""

import io
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from study_cases import toml_text

import hocbf
from hocbf.cli import main
from hocbf.errors import StudySpecError
from hocbf.models import disc_obstacle, double_integrator
from hocbf.studies import (
    POSITIVE,
    Family,
    Parameter,
    Setup,
    UnknownFamilyError,
    family_names,
    get_family,
    register_family,
    unregister_family,
)
from hocbf.studies.registry import ENTRY_POINT_GROUP
from hocbf.studies.run import run_study
from hocbf.studies.spec import parse_spec
from hocbf.studies.store import StudyStore

CENTRE, RADIUS = (1.0, 0.2), 0.5
HERE = str(Path(__file__).resolve().parent)


def coast(inputs):
    """A double integrator coasting at v0 along x (u = 0) past a disc: p(t) = v0 t."""
    system = double_integrator(2)
    barrier = hocbf.HOCBF(system, disc_obstacle(CENTRE, RADIUS), [hocbf.Linear(1.0)] * 2)
    return Setup(
        system,
        [barrier],
        filters={"unfiltered": lambda: None},
        controller=lambda: lambda t, x: np.zeros(2),
        x0=[0.0, 0.0, inputs["v0"], 0.0],
        dt=inputs["dt"],
        duration=2.0,
    )


def coasting_family():
    return Family(
        description="coasting past a disc",
        parameters=(
            Parameter("v0", 1.0, "m/s", "speed", POSITIVE),
            Parameter("dt", 0.5, "s", "step", POSITIVE),
        ),
        methods=("unfiltered",),
        build=coast,
    )


@pytest.fixture
def coasting():
    family = register_family("coasting", coasting_family())
    yield family
    unregister_family("coasting")


def test_a_family_registered_from_python_runs_a_study(tmp_path, coasting):
    spec = parse_spec({"family": "coasting", "seed": 1, "n_rollouts": 2, "methods": "all"})
    run_study(spec, tmp_path / "c.sqlite", workers=1, stream=io.StringIO())
    with StudyStore.open(tmp_path / "c.sqlite") as store:
        rows = store.rows()
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert rows[0]["n_steps"] == 4 and rows[0]["qp_steps"] == 0
    assert "start" not in rows[0]["metrics"]  # no start margins: the summary has no split


def test_the_generic_measure_finds_b_between_samples(coasting):
    # p(t) = (t, 0) exactly (RK4 is exact for u = 0); b(t) = (t - 1)^2 + 0.04 - 0.25 has its
    # minimum -0.21 at t = 1, a sample; with dt = 0.8 the samples miss it: t = 0.8 gives
    # -0.17, and the point 1/4 into the step from 0.8 (t = 1.0) finds -0.21
    setup = coast({"v0": 1.0, "dt": 0.8})
    traj = hocbf.simulate(setup.system, setup.controller(), None, x0=setup.x0, dt=0.8, duration=1.6)
    result = coasting.measure(setup, "unfiltered", traj)
    b = lambda t: (t - 1.0) ** 2 + 0.2**2 - RADIUS**2  # noqa: E731
    assert result.barrier_values[:, 0] == pytest.approx([b(0.0), b(0.8), b(1.6)], abs=1e-12)
    assert result.min_b[0] == pytest.approx(b(1.0), abs=1e-12)
    assert result.metrics()["min_b"] == [pytest.approx(b(1.0), abs=1e-12)]


def test_a_setup_without_a_filter_for_a_method_stops_the_study(tmp_path):
    family = coasting_family()
    family.methods = ("unfiltered", "hocbf")
    register_family("two_methods", family)
    try:
        spec = parse_spec({"family": "two_methods", "seed": 1, "n_rollouts": 1, "methods": "all"})
        with pytest.raises(TypeError, match=r"no filter for methods \['hocbf'\]"):
            run_study(spec, tmp_path / "t.sqlite", workers=1, stream=io.StringIO())
    finally:
        unregister_family("two_methods")


def test_an_unknown_family_names_the_valid_ones_and_how_to_register_one():
    with pytest.raises(StudySpecError) as err:
        parse_spec({"family": "unicycle", "seed": 1, "n_rollouts": 1, "methods": "all"})
    text = str(err.value)
    assert "unknown family 'unicycle'; valid: ['arm', 'point_mass'" in text
    assert "register_family" in text and ENTRY_POINT_GROUP in text and "--plugin" in text
    with pytest.raises(UnknownFamilyError, match="unknown family 'boat'"):
        get_family("boat")


def test_a_spec_imports_nothing_it_names(tmp_path):
    # the family name of a spec is looked up, never imported, even when it names a module
    (tmp_path / "evil_family.py").write_text("raise SystemExit('imported!')\n")
    sys.path.insert(0, str(tmp_path))
    try:
        with pytest.raises(StudySpecError, match="unknown family 'evil_family'"):
            parse_spec({"family": "evil_family", "seed": 1, "n_rollouts": 1, "methods": "all"})
    finally:
        sys.path.remove(str(tmp_path))
    assert "evil_family" not in sys.modules


def test_an_installed_entry_point_family_is_found_by_name(tmp_path, monkeypatch):
    (tmp_path / "coastpkg.py").write_text(
        f"import sys\nsys.path.insert(0, {HERE!r})\n"
        "from test_study_registry import coasting_family\nFAMILY = coasting_family()\n"
    )
    info = tmp_path / "coastpkg-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: coastpkg\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\ncoast_ep = coastpkg:FAMILY\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        assert "coast_ep" in family_names()  # listed without importing it
        assert "coastpkg" not in sys.modules
        spec = parse_spec({"family": "coast_ep", "seed": 1, "n_rollouts": 1, "methods": "all"})
        assert get_family("coast_ep").name == "coast_ep" and spec.family == "coast_ep"
    finally:
        unregister_family("coast_ep")


@pytest.mark.parametrize(
    ("family", "message"),
    [
        (
            dict(parameters=(Parameter("v0", -1.0, "m/s", "speed", POSITIVE),)),
            r"default of 'v0' \(-1.0\) must be a number > 0",
        ),
        (dict(parameters=(Parameter("v0", 1.0, "", "speed"),)), "'v0' needs a unit"),
        (
            dict(parameters=(Parameter("a", 1.0, "1", ""), Parameter("a", 2.0, "1", ""))),
            "a parameter name appears twice",
        ),
        (dict(methods=()), "methods must be a non-empty tuple"),
        (dict(x0_parameters=("p0",)), r"x0_parameters \['p0'\] are not its parameters"),
    ],
)
def test_a_malformed_family_is_refused_at_registration(family, message):
    good = dict(
        parameters=(Parameter("v0", 1.0, "m/s", "speed", POSITIVE),),
        methods=("unfiltered",),
        build=coast,
    )
    with pytest.raises((TypeError, ValueError), match=message):
        register_family("bad", Family(**{**good, **family}))
    assert "bad" not in family_names()


def test_the_built_in_families_pass_the_registration_checks():
    from hocbf.paper.families import FAMILIES
    from hocbf.studies.family import check_family

    for name, family in FAMILIES.items():
        check_family(name, family)
        assert family.horizon_parameters() == ("duration", "dt")


def test_a_taken_name_is_refused(coasting):
    with pytest.raises(ValueError, match="'coasting' is already registered"):
        register_family("coasting", coasting_family())
    with pytest.raises(ValueError, match="already registered"):
        register_family("arm", coasting_family())


def test_cli_plugin_errors_are_one_line_exit_2(tmp_path, capsys, monkeypatch):
    spec = tmp_path / "s.toml"
    spec.write_text(toml_text({"family": "coasting", "seed": 1, "n_rollouts": 1, "methods": "all"}))
    (tmp_path / "empty_plugin.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    db = str(tmp_path / "s.sqlite")
    assert main(["study", str(spec), "--db", db, "--plugin", "no_such_module_xyz"]) == 2
    assert "plugin module no_such_module_xyz: cannot import it" in capsys.readouterr().err
    assert main(["study", str(spec), "--db", db, "--plugin", "empty_plugin"]) == 2
    err = capsys.readouterr().err
    assert "registered no family" in err and err.count("\n") == 1
    (tmp_path / "bad_plugin.py").write_text(
        "from hocbf.studies import Family, register_family\n"
        "register_family('bad_one', Family(methods=('m',)))\n"
    )
    assert main(["study", str(spec), "--db", db, "--plugin", "bad_plugin"]) == 2
    err = capsys.readouterr().err
    assert "plugin module bad_plugin: TypeError: family 'bad_one': parameters must be" in err


def test_a_plugin_module_registers_its_family_for_the_cli(tmp_path, capsys, monkeypatch):
    (tmp_path / "coast_plugin.py").write_text(
        textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {HERE!r})
        from test_study_registry import coasting_family
        from hocbf.studies import register_family
        register_family("coast_cli", coasting_family())
    """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = tmp_path / "s.toml"
    spec.write_text(
        toml_text({"family": "coast_cli", "seed": 1, "n_rollouts": 2, "methods": "all"})
    )
    db = tmp_path / "s.sqlite"
    try:
        args = ["study", str(spec), "--db", str(db), "--workers", "1"]
        assert main([*args, "--plugin", "coast_plugin"]) == 0
        assert main(["study", "--summary", str(db), "--out", str(tmp_path / "sum")]) == 0
    finally:
        unregister_family("coast_cli")
    assert "| unfiltered | 2 | 0 |" in capsys.readouterr().out
    assert (tmp_path / "sum" / "min_b.png").stat().st_size > 0


SCRIPT = """
import io
import os
import os
import subprocess
import numpy as np
import hocbf
from hocbf.models import disc_obstacle, double_integrator
from hocbf.studies import POSITIVE, Family, Parameter, Setup, register_family


def build(p):
    system = double_integrator(2)
    bar = hocbf.HOCBF(system, disc_obstacle((1.0, 0.2), 0.5), [hocbf.Linear(1.0)] * 2)
    zero = lambda t, x: np.zeros(2)
    return Setup(system, [bar], {"unfiltered": lambda: None}, lambda: zero, [0, 0, p["v0"], 0],
                 dt=0.1, duration=1.0)


# at the top level: spawned workers rerun this part of the script, so they know it too
speed = Parameter("v0", 1.0, "m/s", "speed", POSITIVE)
register_family("scripted", Family(parameters=(speed,), methods=("unfiltered",), build=build))

if __name__ == "__main__":
    from hocbf.studies.run import run_study
    from hocbf.studies.spec import parse_spec

    spec = parse_spec({"family": "scripted", "seed": 1, "n_rollouts": 4, "methods": "all"})
    result = run_study(spec, "s.sqlite", workers=2, stream=io.StringIO())
    print("written", result.written, "driver", os.getpid())
"""


def test_a_family_registered_in_a_script_reaches_spawned_workers(tmp_path):
    from user_family_cases import cli_env

    (tmp_path / "script.py").write_text(SCRIPT)
    done = subprocess.run(
        [sys.executable, "script.py"],
        cwd=tmp_path,
        env=cli_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "written 4" in done.stdout
    driver = done.stdout.split()[-1]
    with StudyStore.open(tmp_path / "s.sqlite") as store:
        pids = {r["worker"].split(":")[1] for r in store.rows()}
    assert driver not in pids  # the rows were run by the spawned workers


def test_hocbf_studies_is_reachable_from_a_plain_import_hocbf():
    from user_family_cases import cli_env

    code = "import hocbf; print(hocbf.studies.register_family.__name__)"
    done = subprocess.run(
        [sys.executable, "-c", code], env=cli_env(), capture_output=True, text=True, timeout=60
    )
    assert done.stdout.strip() == "register_family", done.stderr
