"""A study spec: which family, which randomised inputs, which methods, how many rollouts.

Specs are TOML files read with ``tomllib`` and checked field by field; nothing in a spec
is executed. Every error names the field (``parameters.u_max.low``) and what was
expected. A checked spec has one canonical JSON form (defaults filled in, methods
resolved, numbers as floats) whose SHA-256 identifies the study in its database.

Rollout ``i`` draws its inputs from ``default_rng(SeedSequence(seed, spawn_key=(i,)))``,
one parameter at a time in name order, so every backend and every resumed run samples
the same inputs for the same index. Grid parameters draw nothing: rollout ``i`` takes grid
point ``i`` modulo the grid's size (:func:`hocbf.studies.parameters.grid_point`).
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hocbf.errors import StudySpecError
from hocbf.studies.engine import Engine
from hocbf.studies.family import Family
from hocbf.studies.limits import MAX_SPEC_BYTES, check_spec_sizes
from hocbf.studies.parameters import (
    Choice,
    Distribution,
    Fixed,
    Grid,
    Normal,
    Number,
    Parameter,
    Uniform,
    grid_point,
    grid_size,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

TOP_LEVEL = (
    "name",
    "description",
    "family",
    "seed",
    "n_rollouts",
    "methods",
    "engine",
    "parameters",
)
REQUIRED = ("family", "seed", "n_rollouts", "methods")
DISTRIBUTION_KEYS = {
    "fixed": ("value",),
    "uniform": ("low", "high"),
    "normal": ("mean", "std", "low", "high"),
    "choice": ("values",),
    "grid": ("values",),
}
REQUIRED_KEYS = {
    "fixed": ("value",),
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "choice": ("values",),
    "grid": ("values",),
}
# a truncated normal holding less probability than this is taken as a mistake
MIN_NORMAL_MASS = 1e-9


@dataclass(frozen=True)
class StudySpec:
    """A checked study spec.

    Attributes:
        family: the family's name. seed: the study seed (int >= 0).
        n_rollouts: number of sampled input sets; each runs with every method.
        methods: the methods, in the family's order.
        parameters: every family parameter -> its distribution (Fixed for defaults).
        name, description: free text (part of the identity, like everything else).
        engine: which loop runs the rollouts (:class:`Engine`; default SIMULATE).
    """

    family: str
    seed: int
    n_rollouts: int
    methods: tuple[str, ...]
    parameters: Mapping[str, Distribution]
    name: str = ""
    description: str = ""
    engine: Engine = Engine.SIMULATE

    def canonical(self) -> dict[str, Any]:
        """The identity; ``engine`` appears only when not the default, so the specs (and
        databases) made before it existed keep their hash."""
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "family": self.family,
            "seed": self.seed,
            "n_rollouts": self.n_rollouts,
            "methods": list(self.methods),
            "parameters": {k: self.parameters[k].canonical() for k in sorted(self.parameters)},
        }
        if self.engine is not Engine.SIMULATE:
            out["engine"] = self.engine.value
        return out

    def canonical_json(self) -> str:
        return json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))

    def digest(self) -> str:
        """SHA-256 (hex) of the canonical JSON: two specs are the same study iff equal."""
        return hashlib.sha256(self.canonical_json().encode()).hexdigest()

    def rollout_seed(self, index: int) -> int:
        """A 63-bit seed for rollout ``index``: ``default_rng(seed)`` redraws its inputs."""
        ss = np.random.SeedSequence(self.seed, spawn_key=(index,))
        return int(ss.generate_state(1, np.uint64)[0]) >> 1

    def inputs(self, index: int) -> dict[str, Number]:
        """The sampled inputs of rollout ``index`` (every parameter, in name order)."""
        if not 0 <= index < self.n_rollouts:
            raise IndexError(f"rollout index {index} outside 0..{self.n_rollouts - 1}")
        return sample_inputs(self.parameters, self.rollout_seed(index), index)


def sample_inputs(
    parameters: Mapping[str, Distribution], seed: int, index: int = 0
) -> dict[str, Number]:
    """Every parameter's value: grid point ``index``, the others drawn in name order."""
    rng = np.random.default_rng(seed)
    grid = grid_point(parameters, index)
    return {
        name: grid[name] if name in grid else parameters[name].sample(rng)
        for name in sorted(parameters)
    }


def load_spec(path: str | Path) -> StudySpec:
    """Read and check the TOML spec at ``path`` (UTF-8, at most 1 MiB)."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_SPEC_BYTES + 1)
    except OSError as err:
        raise StudySpecError(f"{path}: cannot read the spec: {err.strerror}") from None
    if len(raw) > MAX_SPEC_BYTES:
        raise StudySpecError(f"{path}: larger than {MAX_SPEC_BYTES} bytes; not a study spec")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise StudySpecError(
            f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start}); "
            "TOML files are UTF-8"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise StudySpecError(f"{path}: not valid TOML: {err}") from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise StudySpecError(
            f"{path}: not a study spec: arrays or inline tables nested too deeply to parse "
            "(a spec nests at most 2 levels)"
        ) from None
    return parse_spec(data, str(path))


def parse_spec(data: Mapping[str, Any], source: str = "spec") -> StudySpec:
    """Check a parsed spec (a dict, as from TOML or the canonical JSON)."""
    if not isinstance(data, Mapping):
        raise StudySpecError(f"{source}: a spec is a table of keys, got {type(data).__name__}")
    _no_unknown(data, TOP_LEVEL, "", source)
    for key in REQUIRED:
        if key not in data:
            raise StudySpecError(f"{source}: missing required key '{key}'")
    family_name = _string(data["family"], "family", source)
    family = _family(family_name, source)
    seed = _integer(data["seed"], "seed", source, minimum=0)
    n_rollouts = _integer(data["n_rollouts"], "n_rollouts", source, minimum=1)
    methods = _methods(data["methods"], family, source)
    given = data.get("parameters", {})
    if not isinstance(given, Mapping):
        raise StudySpecError(
            f"{source}: parameters: expected a table of parameter names, got {_kind(given)}"
        )
    _no_unknown(given, [p.name for p in family.parameters], "parameters.", source)
    parameters = {
        p.name: _distribution(given[p.name], p, source) if p.name in given else _default(p)
        for p in family.parameters
    }
    points = grid_size(parameters)
    if n_rollouts % points:
        raise StudySpecError(
            f"{source}: n_rollouts: the grid parameters span {points} points; n_rollouts "
            f"must be a multiple of that, got {n_rollouts}"
        )
    supports = {name: _support(dist) for name, dist in parameters.items()}
    check_spec_sizes(source, family.horizon_parameters(), supports, n_rollouts * len(methods))
    return StudySpec(
        family=family_name,
        seed=seed,
        n_rollouts=n_rollouts,
        methods=methods,
        parameters=parameters,
        name=_string(data.get("name", ""), "name", source, allow_empty=True),
        description=_string(data.get("description", ""), "description", source, allow_empty=True),
        engine=_engine(data.get("engine", Engine.SIMULATE.value), source),
    )


def _family(name: str, source: str) -> Family:
    from hocbf.studies.registry import (
        HOW_TO_REGISTER,
        UnknownFamilyError,
        family_names,
        get_family,
    )

    try:
        return get_family(name)
    except UnknownFamilyError:
        raise StudySpecError(
            f"{source}: family: unknown family {name!r}; valid: {family_names()}; {HOW_TO_REGISTER}"
        ) from None


def _support(dist: Distribution) -> tuple[float, float]:
    """The smallest and largest value ``dist`` can draw."""
    if isinstance(dist, Fixed):
        return dist.value, dist.value
    if isinstance(dist, (Choice, Grid)):
        return min(dist.options), max(dist.options)
    return dist.support()


def _engine(value: Any, source: str) -> Engine:
    try:
        return Engine.parse(value)
    except ValueError:
        raise StudySpecError(
            f"{source}: engine: expected one of {[e.value for e in Engine]}, got {_kind(value)}"
        ) from None


def _methods(value: Any, family: Family, source: str) -> tuple[str, ...]:
    valid = list(family.methods)
    if value == "all":
        every = family.all_methods
        return tuple(valid) if every is None else tuple(m for m in valid if m in every)
    if not isinstance(value, list) or not value:
        raise StudySpecError(
            f'{source}: methods: expected "all" or a non-empty list of method names '
            f"from {valid}, got {_kind(value)}"
        )
    for i, name in enumerate(value):
        if not isinstance(name, str) or name not in valid:
            raise StudySpecError(
                f"{source}: methods[{i}]: unknown method {name!r}; valid for family "
                f"'{family.name}': {valid}"
            )
    if len(set(value)) != len(value):
        raise StudySpecError(f"{source}: methods: a method is listed twice: {value}")
    return tuple(m for m in valid if m in value)


def _distribution(value: Any, param: Parameter, source: str) -> Distribution:
    field = f"parameters.{param.name}"
    if not isinstance(value, Mapping):
        return _fixed(value, param, field, source)
    if "distribution" not in value:
        raise StudySpecError(
            f"{source}: {field}: missing 'distribution' (one of {list(DISTRIBUTION_KEYS)})"
        )
    kind = value["distribution"]
    if kind not in DISTRIBUTION_KEYS:
        raise StudySpecError(
            f"{source}: {field}.distribution: unknown distribution {kind!r}; valid: "
            f"{list(DISTRIBUTION_KEYS)}"
        )
    _no_unknown(value, ("distribution", *DISTRIBUTION_KEYS[kind]), f"{field}.", source)
    for key in REQUIRED_KEYS[kind]:
        if key not in value:
            raise StudySpecError(f"{source}: {field}: a {kind} distribution needs '{key}'")
    if kind == "fixed":
        return _fixed(value["value"], param, f"{field}.value", source)
    if kind in ("choice", "grid"):
        options = _choice(value["values"], param, f"{field}.values", source)
        return options if kind == "choice" else Grid(options.options)
    if param.integer:
        raise StudySpecError(
            f"{source}: {field}: '{param.name}' is an integer parameter; give a fixed "
            f"value or a choice, not a {kind} distribution"
        )
    nums = {
        k: _real(value[k], f"{field}.{k}", source) for k in DISTRIBUTION_KEYS[kind] if k in value
    }
    if kind == "uniform":
        dist: Uniform | Normal = Uniform(nums["low"], nums["high"])
    else:
        if not nums["std"] > 0:
            raise StudySpecError(f"{source}: {field}.std: must be > 0, got {nums['std']}")
        low, high = nums.get("low", -math.inf), nums.get("high", math.inf)
        dist = Normal(nums["mean"], nums["std"], low, high)
    low, high = dist.support()
    if not low < high:
        raise StudySpecError(
            f"{source}: {field}: low must be < high for a {kind} distribution, got "
            f"low={low}, high={high}"
        )
    for end, ok in (
        ("low", param.domain.accepts_low(low)),
        ("high", param.domain.accepts_high(high)),
    ):
        if ok:
            continue
        where = f"{field}.{end}" if end in value else f"{field} (a normal without '{end}')"
        raise StudySpecError(
            f"{source}: {where}: {_label(param)} must be "
            f"{param.domain.describe()}, but the distribution can draw values in [{low}, {high}]"
        )
    if isinstance(dist, Normal) and dist.mass() < MIN_NORMAL_MASS:
        raise StudySpecError(
            f"{source}: {field}: [{low}, {high}] holds probability {dist.mass():.3g} of "
            f"normal(mean={dist.mean}, std={dist.std}): it cannot be sampled"
        )
    return dist


def _default(param: Parameter) -> Fixed:
    return Fixed(int(param.default) if param.integer else float(param.default))


def _fixed(value: Any, param: Parameter, field: str, source: str) -> Fixed:
    number = _number(value, param, field, source)
    return Fixed(number)


def _choice(values: Any, param: Parameter, field: str, source: str) -> Choice:
    if not isinstance(values, list) or not values:
        raise StudySpecError(f"{source}: {field}: expected a non-empty list, got {_kind(values)}")
    numbers = tuple(_number(v, param, f"{field}[{i}]", source) for i, v in enumerate(values))
    return Choice(numbers)


def _number(value: Any, param: Parameter, field: str, source: str) -> Number:
    if param.integer:
        number: Number = _integer(value, field, source)
    else:
        number = _real(value, field, source)
    if not param.domain.contains(number):
        raise StudySpecError(
            f"{source}: {field}: {_label(param)} must be {param.domain.describe()}, got {number}"
        )
    return number


def _real(value: Any, field: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StudySpecError(f"{source}: {field}: expected a number, got {_kind(value)}")
    if not math.isfinite(value):
        raise StudySpecError(f"{source}: {field}: expected a finite number, got {value}")
    return float(value)


def _integer(value: Any, field: str, source: str, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise StudySpecError(f"{source}: {field}: expected an integer, got {_kind(value)}")
    if minimum is not None and value < minimum:
        raise StudySpecError(f"{source}: {field}: must be >= {minimum}, got {value}")
    return int(value)


def _string(value: Any, field: str, source: str, allow_empty: bool = False) -> str:
    if not isinstance(value, str) or (not value and not allow_empty):
        raise StudySpecError(f"{source}: {field}: expected a non-empty string, got {_kind(value)}")
    return value


def _no_unknown(table: Mapping[str, Any], valid, prefix: str, source: str) -> None:
    valid = list(valid)
    for key in table:
        if key not in valid:
            close = difflib.get_close_matches(str(key), valid, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise StudySpecError(
                f"{source}: {prefix}{key}: unknown key{hint}; valid keys: {sorted(valid)}"
            )


def _label(param: Parameter) -> str:
    return f"'{param.name}'" + ("" if param.unit == "1" else f" [{param.unit}]")


def _kind(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"
