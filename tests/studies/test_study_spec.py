"""Study specs: checked field by field, one canonical identity, reproducible inputs."""

import math
from pathlib import Path

import numpy as np
import pytest

from hocbf.errors import StudySpecError
from hocbf.paper.families import ARM, FAMILIES, build_arm, defaults
from hocbf.studies.parameters import Choice, Fixed, Grid, Normal, Uniform
from hocbf.studies.spec import load_spec, parse_spec

ROOT = Path(__file__).resolve().parents[2]


def spec(**changes):
    data = {"family": "arm", "seed": 3, "n_rollouts": 10, "methods": "all", "parameters": {}}
    data.update(changes)
    return data


def params(**parameters):
    return spec(parameters=parameters)


def test_every_shipped_spec_parses(unicycle):
    # studies/unicycle.toml names the example's user family: registered by the fixture
    paths = sorted((ROOT / "studies").glob("*.toml"))
    assert paths
    for path in paths:
        assert load_spec(path).n_rollouts >= 1


def test_distributions_and_defaults_are_filled_in():
    s = parse_spec(
        params(
            u_max={"distribution": "uniform", "low": 1, "high": 3},
            qd0_1={"distribution": "normal", "mean": 1.0, "std": 0.2, "low": 0.5},
            obstacle1_alpha_e={"distribution": "choice", "values": [1, 5.0]},
            duration=2,
        )
    )
    assert s.parameters["u_max"] == Uniform(1.0, 3.0)
    assert s.parameters["qd0_1"] == Normal(1.0, 0.2, 0.5, math.inf)
    assert s.parameters["obstacle1_alpha_e"] == Choice((1.0, 5.0))
    assert s.parameters["duration"] == Fixed(2.0)
    assert s.parameters["obstacle1_k1"] == Fixed(14.0)  # a default
    assert set(s.parameters) == {p.name for p in ARM.parameters}
    assert s.methods == ARM.all_methods  # "all": every method but the later variants


def test_methods_keep_the_family_order_and_reject_unknown_names():
    s = parse_spec(spec(methods=["unfiltered", "proposed"]))
    assert s.methods == ("proposed", "unfiltered")
    with pytest.raises(StudySpecError, match=r"methods\[1\]: unknown method 'magic'; valid"):
        parse_spec(spec(methods=["proposed", "magic"]))
    with pytest.raises(StudySpecError, match="listed twice"):
        parse_spec(spec(methods=["proposed", "proposed"]))


def test_the_identity_ignores_how_numbers_are_written_but_not_what_they_are():
    a = parse_spec(params(u_max=2))
    assert a.digest() == parse_spec(params(u_max=2.0)).digest()
    assert a.digest() != parse_spec(params(u_max=2.5)).digest()
    assert a.digest() != parse_spec(spec(parameters={"u_max": 2}, n_rollouts=11)).digest()
    assert parse_spec(a.canonical()).digest() == a.digest()


@pytest.mark.parametrize(
    "data, field",
    [
        (spec(n_rollout=5), r"n_rollout: unknown key \(did you mean 'n_rollouts'\?\)"),
        (params(umax=1.0), r"parameters\.umax: unknown key \(did you mean 'u_max'\?\)"),
        (
            params(u_max={"distribution": "uniform", "low": 1, "hihg": 2}),
            r"parameters\.u_max\.hihg: unknown key",
        ),
        (params(u_max={"distribution": "gamma"}), r"parameters\.u_max\.distribution: unknown"),
        (params(u_max={"low": 1}), r"parameters\.u_max: missing 'distribution'"),
        (params(u_max={"distribution": "uniform", "low": 1}), r"u_max: .*needs 'high'"),
        (spec(family="boat"), r"family: unknown family 'boat'; valid: \['arm', 'point_mass'"),
        (spec(seed=1.5), r"seed: expected an integer, got float 1\.5"),
        (spec(seed=-1), r"seed: must be >= 0"),
        (spec(n_rollouts=0), r"n_rollouts: must be >= 1"),
        (spec(n_rollouts=True), r"n_rollouts: expected an integer, got bool"),
        (spec(methods="some"), r"methods: expected \"all\" or a non-empty list"),
        (spec(parameters=[1]), r"parameters: expected a table"),
        (params(u_max="fast"), r"parameters\.u_max: expected a number, got str 'fast'"),
        (params(u_max=True), r"parameters\.u_max: expected a number, got bool"),
        (params(n_obstacles=1.0), r"parameters\.n_obstacles: expected an integer"),
    ],
)
def test_bad_keys_and_types_name_the_field(data, field):
    with pytest.raises(StudySpecError, match=field):
        parse_spec(data)


def test_a_missing_required_key_is_named():
    data = spec()
    del data["seed"]
    with pytest.raises(StudySpecError, match="missing required key 'seed'"):
        parse_spec(data)


@pytest.mark.parametrize(
    "value, field",
    [
        ({"distribution": "uniform", "low": 3, "high": 1}, r"u_max: low must be < high"),
        (
            {"distribution": "uniform", "low": -1, "high": 2},
            r"u_max\.low: 'u_max' \[N m\] must be > 0",
        ),
        ({"distribution": "normal", "mean": 2, "std": 0.1}, r"u_max \(a normal without 'low'\)"),
        ({"distribution": "normal", "mean": 2, "std": 0, "low": 1}, r"u_max\.std: must be > 0"),
        (
            {"distribution": "normal", "mean": 0, "std": 1, "low": 40, "high": 41},
            "cannot be sampled",
        ),
        ({"distribution": "choice", "values": []}, r"u_max\.values: expected a non-empty list"),
        ({"distribution": "choice", "values": [1, -2]}, r"u_max\.values\[1\]: .* must be > 0"),
        ({"distribution": "fixed", "value": 0}, r"u_max\.value: .* must be > 0, got 0"),
        (float("inf"), r"u_max: expected a finite number"),
    ],
)
def test_impossible_distributions_are_rejected(value, field):
    with pytest.raises(StudySpecError, match=field):
        parse_spec(params(u_max=value))


def test_integer_parameters_take_only_fixed_values_or_choices():
    with pytest.raises(StudySpecError, match="n_obstacles: 'n_obstacles' is an integer parameter"):
        parse_spec(params(n_obstacles={"distribution": "uniform", "low": 1, "high": 2}))
    with pytest.raises(StudySpecError, match=r"n_obstacles\.values\[1\]: .*<= 2, got 3"):
        parse_spec(params(n_obstacles={"distribution": "choice", "values": [1, 3]}))


def test_a_file_that_is_not_toml_is_named(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("family = \n")
    with pytest.raises(StudySpecError, match=r"bad\.toml: not valid TOML"):
        load_spec(path)


def test_inputs_are_reproducible_and_differ_between_rollouts():
    data = params(
        u_max={"distribution": "uniform", "low": 1, "high": 3},
        obstacle1_alpha_e={"distribution": "choice", "values": [1.0, 2.0, 5.0]},
    )
    a, b = parse_spec(data), parse_spec(data)
    assert [a.inputs(i) for i in range(10)] == [b.inputs(i) for i in range(10)]
    assert a.inputs(0)["u_max"] != a.inputs(1)["u_max"]
    assert a.rollout_seed(4) == b.rollout_seed(4) != a.rollout_seed(5)
    other = parse_spec({**data, "seed": 4})
    assert other.inputs(0) != a.inputs(0)
    with pytest.raises(IndexError):
        a.inputs(10)


def test_the_row_seed_redraws_the_inputs():
    s = parse_spec(params(u_max={"distribution": "uniform", "low": 1, "high": 3}))
    rng = np.random.default_rng(s.rollout_seed(7))
    # parameters are drawn in name order; u_max is the only random one
    assert s.inputs(7)["u_max"] == rng.uniform(1.0, 3.0)


def test_grid_parameters_enumerate_every_point_and_draw_nothing():
    """2 x 3 grid points, twice over; u_max (random) draws as if the grid were fixed."""
    grid = {
        "qd0_1": {"distribution": "grid", "values": [0.0, 1.0]},
        "obstacle1_radius": {"distribution": "grid", "values": [0.1, 0.2, 0.3]},
        "u_max": {"distribution": "uniform", "low": 1, "high": 3},
    }
    s = parse_spec(spec(n_rollouts=12, parameters=grid))
    assert s.parameters["qd0_1"] == Grid((0.0, 1.0))
    points = [(s.inputs(i)["obstacle1_radius"], s.inputs(i)["qd0_1"]) for i in range(12)]
    # axes in name order (obstacle1_radius, qd0_1), the last varying fastest
    expected = [(r, q) for r in (0.1, 0.2, 0.3) for q in (0.0, 1.0)]
    assert points == expected * 2
    rng = np.random.default_rng(s.rollout_seed(7))
    assert s.inputs(7)["u_max"] == rng.uniform(1.0, 3.0)
    assert s.canonical()["parameters"]["qd0_1"] == {"distribution": "grid", "values": [0.0, 1.0]}


def test_a_grid_needs_n_rollouts_a_multiple_of_its_points_and_values_in_the_domain():
    grid = {"qd0_1": {"distribution": "grid", "values": [0.0, 1.0, 2.0]}}
    with pytest.raises(StudySpecError, match="span 3 points; n_rollouts must be a multiple"):
        parse_spec(spec(n_rollouts=4, parameters=grid))
    bad = {"u_max": {"distribution": "grid", "values": [1.0, -1.0]}}
    with pytest.raises(StudySpecError, match=r"parameters\.u_max\.values\[1\]"):
        parse_spec(spec(n_rollouts=2, parameters=bad))


def test_truncated_normal_samples_match_the_closed_form_mean():
    dist = Normal(1.0, 0.5, 0.8, 2.5)
    rng = np.random.default_rng(0)
    x = np.array([dist.sample(rng) for _ in range(4000)])
    assert x.min() >= 0.8 and x.max() <= 2.5
    a, b = (0.8 - 1.0) / 0.5, (2.5 - 1.0) / 0.5
    pdf = lambda z: math.exp(-z * z / 2) / math.sqrt(2 * math.pi)  # noqa: E731
    cdf = lambda z: 0.5 * (1 + math.erf(z / math.sqrt(2)))  # noqa: E731
    mean = 1.0 + 0.5 * (pdf(a) - pdf(b)) / (cdf(b) - cdf(a))
    assert x.mean() == pytest.approx(mean, abs=4 * x.std() / math.sqrt(x.size))


def test_every_family_default_is_in_its_domain():
    for family in FAMILIES.values():
        for p in family.parameters:
            assert p.domain.contains(p.default), p.name
        assert set(family.methods) >= {"proposed", "no_feasibility_constraint", "unfiltered"}


def test_arm_defaults_are_the_papers_case_2():
    from hocbf.paper.scenarios import get_scenario

    built, case2 = build_arm(defaults(ARM)), get_scenario("case2")
    for field in ("barriers", "u_max", "reference_duration", "duration", "dt", "qd0", "q_goal"):
        assert getattr(built, field) == getattr(case2, field), field


def test_the_docs_list_every_family_parameter_and_method():
    text = (ROOT / "docs" / "studies.md").read_text()
    for family in FAMILIES.values():
        for name in (*(p.name for p in family.parameters), *family.methods):
            assert f"`{name}`" in text, f"{family.name}: {name} missing from docs/studies.md"


def test_the_docs_example_spec_parses(tmp_path):
    text = (ROOT / "docs" / "studies.md").read_text()
    (tmp_path / "example.toml").write_text(text.split("```toml\n", 1)[1].split("```", 1)[0])
    spec = load_spec(tmp_path / "example.toml")
    assert spec.parameters["qd0_1"] == Normal(1.0, 0.2, 0.5, math.inf)
