"""What every safety filter shares: checked settings, runtime parameters, one step Function.

A filter subclass only states its terms (:meth:`SafetyFilter.add_terms`) on a
:class:`~hocbf.filters.step.QPBuilder`; the step Function, the numeric driver, the QP for
other solvers and the rollout's symbolic step all come from that one statement.

Settings are either live or read-only: a live one (``k_F0`` of the feasibility filter) is
an input of the step Function and takes effect on every execution path at once; assigning
any other public attribute after construction raises :class:`ReadOnlySettingError`.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from functools import cached_property
from typing import Any

import numpy as np

from hocbf.core.bounds import InputBounds
from hocbf.core.compiled import CompileMode
from hocbf.core.disturbance import DISTURBANCE_BLOCK, Disturbance
from hocbf.core.issf import ISSf
from hocbf.core.robust_row import Robustness
from hocbf.core.sampled_data import SampledData
from hocbf.core.symbolic import real_array, real_time
from hocbf.core.system import ControlAffineSystem
from hocbf.errors import DimensionError, NonFiniteInputError, ReadOnlySettingError
from hocbf.filters.driver import StepDriver
from hocbf.filters.result import FilterResult, OnInfeasible
from hocbf.filters.step import FilterStep, QPBuilder
from hocbf.qp import QP, SOLVERS, UnknownSolverError

_F64 = np.dtype(np.float64)
_MISSING = object()


class SafetyFilter:
    """Base of the safety filters: ``solve(t, x, u_nom, params=None) -> FilterResult``.

    Args (shared by every filter):
        system: the controlled :class:`ControlAffineSystem`.
        bounds: the input box U (:class:`InputBounds`, size n_controls).
        weight: cost matrix W (q, q), symmetric positive definite: the cost is
            1/2 (u - u_nom)' W (u - u_nom); None is the identity (the paper's cost).
        solver: QP backend (``"daqp"`` default; see ``hocbf.qp.SOLVERS``).
        on_infeasible: ``"fallback"`` (least-violation input, ``info["fallback"]``) or
            ``"raise"`` (:class:`~hocbf.errors.InfeasibleQPError` carrying the QP).
        compile: how the step Function runs: ``"auto"`` (C when a compiler works),
            ``"jit"`` or ``"vm"``; see :mod:`hocbf.core.compiled`.
        disturbance: a :class:`hocbf.Disturbance` the HOCBF rows must reject (worst-case
            margin over its bound; with ``estimated=True`` the runtime parameter block
            ``"disturbance"`` = [d_hat, e_bound]), or None. docs/robustness.md.
        issf: a :class:`hocbf.ISSf` term on the last HOCBF row, or None.
        sampled_data: a :class:`hocbf.SampledData` margin for the zero-order hold, or None.

    A filter evaluates into buffers it owns: use one instance per thread.
    """

    _live: tuple[str, ...] = ()
    _frozen = False

    def __init__(
        self,
        system: ControlAffineSystem,
        bounds: InputBounds,
        weight: Any = None,
        solver: str = "daqp",
        on_infeasible: OnInfeasible | str = OnInfeasible.FALLBACK,
        compile: CompileMode | str = "auto",
        name: str = "filter",
        disturbance: Disturbance | None = None,
        issf: ISSf | None = None,
        sampled_data: SampledData | None = None,
    ) -> None:
        if not isinstance(system, ControlAffineSystem):
            raise TypeError(
                f"{type(self).__name__}: system must be a ControlAffineSystem, "
                f"got {type(system).__name__}"
            )
        check_bounds(system, bounds)
        if solver not in SOLVERS:
            raise UnknownSolverError(f"unknown solver {solver!r}; valid names are {SOLVERS}")
        self.system, self.bounds, self.solver = system, bounds, solver
        self.weight = checked_weight(weight, system.n_controls)
        self.on_infeasible = OnInfeasible.parse(on_infeasible)
        self.compile_mode = CompileMode.parse(compile)
        self.name = name
        self.robustness = Robustness.checked(system, disturbance, issf, sampled_data)
        self.disturbance, self.issf, self.sampled_data = disturbance, issf, sampled_data
        self._sinks: list[tuple[np.ndarray, dict[str, int]]] = []

    # -- what a subclass states -------------------------------------------------------------
    def add_terms(self, builder: QPBuilder) -> None:
        """Add this filter's variables, rows and diagnostics to ``builder``."""
        raise NotImplementedError

    # -- the one definition ---------------------------------------------------------------
    @cached_property
    def step(self) -> FilterStep:
        """The filter's :class:`FilterStep` (built once, on first use)."""
        builder = QPBuilder(self.name, self.system.n_states, self.system.n_controls, self.weight)
        self.add_terms(builder)
        return builder.build()

    @property
    def step_function(self):
        """The step Function (docs/architecture.md): what every driver evaluates."""
        return self.step.function

    @cached_property
    def _settings(self) -> np.ndarray:
        array = np.array([s.default for s in self.step.settings], dtype=float)
        # a setting owned by another filter (a sub-filter of a combinator) is written here
        # too when that filter's attribute is assigned
        for s in self.step.settings:
            if s.owner is not None and s.owner is not self:
                s.owner._sinks.append((array, {s.name: s.index}))
        return array

    @cached_property
    def _driver(self) -> StepDriver:
        return StepDriver(self.step, self.bounds, self._settings, self.solver, self.compile_mode)

    @property
    def compiled(self) -> bool:
        """True when the step runs as C code (False: CasADi's virtual machine)."""
        return self._driver.compiled

    @property
    def post_function(self):
        """(step inputs, z) -> diagnostics of a solution (slack, omega, ...)."""
        return self.step.post_function

    @property
    def settings(self) -> dict[str, float]:
        """Live settings, name -> current value, in the order of the step's ``s``."""
        return {s.name: float(self._settings[s.index]) for s in self.step.settings}

    @property
    def diagnostics(self) -> dict[str, slice]:
        """Where each ``info`` entry sits in the step's ``diag`` output."""
        return {e.name: e.slice for e in self.step.diagnostics.entries.values()}

    def export_c(
        self, directory: Any, name: str = "filter", daqp: Any = None, force: bool = False
    ) -> Any:
        """Write this filter as a self-contained C library (docs/export.md).

        Args:
            directory: output folder. name: the C prefix of the API (a C identifier).
            daqp: where DAQP is (default: the DAQP inside the CasADi wheel).
            force: write into a non-empty folder that no export wrote (docs/export.md).

        Returns the :class:`hocbf.export.Export` description of what was written.
        """
        from hocbf.export import export_filter  # the export layer is loaded on demand

        return export_filter(self, directory, name, daqp=daqp, force=force)

    @property
    def parameters(self) -> dict[str, int]:
        """Runtime parameters: barrier name -> size, in the order of the step's ``p``."""
        return {b.name: b.size for b in self.step.params}

    # -- numeric ----------------------------------------------------------------------------
    def solve(self, t: float, x: Any, u_nom: Any, params: Any = None) -> FilterResult:
        """Filter u_nom (q,) at time t [s] and state x (n,).

        Args:
            params: runtime parameters, a mapping barrier name -> 1-D array (or a plain
                array when exactly one barrier is parameterised); None when none are.
        """
        driver = self._driver
        p = None if params is None and not self.step.params else self.param_vector(params, driver.p)
        t = t if t.__class__ is float else real_time(t)
        return driver.solve(t, x, u_nom, p, self.on_infeasible)

    def build_qp(self, t: float, x: Any, u_nom: Any, params: Any = None) -> QP:
        """The step's QP over z at time t [s], state x, nominal u_nom (a copy)."""
        driver = self._driver
        driver.evaluate(real_time(t), x, u_nom, self.param_vector(params))
        return driver.qp.snapshot()

    @cached_property
    def _param_layout(self) -> tuple[tuple[tuple[str, int, int], ...], int, tuple[int, ...]]:
        """((name, start, size) per block, n_params, (start, stop) of a disturbance block's
        e_bound or ()): what ``param_vector`` reads at every step, computed once."""
        blocks = tuple((b.name, b.start, b.size) for b in self.step.params)
        e_at = next(
            ((b.start + b.size // 2, b.start + b.size) for b in self.step.params
             if b.name == DISTURBANCE_BLOCK),
            (),
        )  # fmt: skip
        return blocks, self.step.n_params, e_at

    def param_vector(self, params: Any, out: np.ndarray | None = None) -> np.ndarray | None:
        """The step's ``p`` from ``params`` (see :meth:`solve`); None when there are none.

        ``out``: a (n_params,) float64 buffer to write into (the numeric driver's own), else
        a new array. Every call writes every block, so a refused call leaves nothing stale.
        """
        blocks, n_params, e_at = self._param_layout
        if not blocks:
            if params is not None and not (isinstance(params, Mapping) and not params):
                raise DimensionError(
                    f"{type(self).__name__} has no parameterised barrier; got params={params!r}"
                )
            return None
        if params is None:
            raise DimensionError(
                f"{type(self).__name__} needs runtime parameters for {[b[0] for b in blocks]}"
            )
        if type(params) is not dict and not isinstance(params, Mapping):  # ABC check: slow
            if len(blocks) != 1:
                raise DimensionError(
                    f"several barriers are parameterised ({[b[0] for b in blocks]}): pass a "
                    "mapping barrier name -> 1-D array"
                )
            params = {blocks[0][0]: params}
        if out is None:
            out = np.empty(n_params)
        for name, start, size in blocks:  # the per-step path: checks first, messages on failure
            raw = params.get(name, _MISSING)
            if raw.__class__ is np.ndarray and raw.dtype is _F64 and raw.shape == (size,):
                out[start : start + size] = raw  # the common case, no conversion
                continue
            if raw is _MISSING:
                raise DimensionError(f"params is missing barrier {name!r} ({size} values)")
            value = real_array(raw, f"params[{name!r}]").reshape(-1)
            if value.shape != (size,):
                raise DimensionError(
                    f"params[{name!r}] must have {size} values, got shape {np.shape(raw)}"
                )
            out[start : start + size] = value
        if len(params) != len(blocks):
            extra = set(params) - {b[0] for b in blocks}
            raise DimensionError(
                f"params has unknown barrier name(s) {sorted(extra)}; parameterised barriers "
                f"are {[b[0] for b in blocks]}"
            )
        values = out.tolist()  # plain floats: NumPy reductions cost microseconds on (k,)
        # one sum is finite when every entry is (a finite overflow is re-checked one by one)
        if not math.isfinite(sum(values)) and not all(map(math.isfinite, values)):
            name, start, size = next(
                b for b in blocks if not np.isfinite(out[b[1] : b[1] + b[2]]).all()
            )
            raise NonFiniteInputError(
                f"params[{name!r}] must be finite, got {out[start : start + size]}"
            )
        if e_at and min(values[e_at[0] : e_at[1]]) < 0:
            e = values[e_at[0] : e_at[1]]
            raise ValueError(
                f"params[{DISTURBANCE_BLOCK!r}] is [d_hat, e_bound]: e_bound must be >= 0, got {e}"
            )
        return out

    def with_bounds(self, bounds: InputBounds) -> SafetyFilter:
        """This filter on another input box (same size): a new filter sharing this one's step.

        The box is an input of the step Function, so the step (and its compiled code, and
        a compiled rollout loop built on it, which :func:`hocbf.rollout` finds by the step)
        is reused as is; only the box the drivers feed in changes. Live settings start at
        this filter's current values and are the new filter's own from then on. Filters
        whose settings belong to sub-filters (:class:`hocbf.Type2Filter`) cannot do this:
        build them anew.
        """
        check_bounds(self.system, bounds)
        own = (None, self, self.__dict__.get("_origin", self))
        if any(all(s.owner is not o for o in own) for s in self.step.settings):
            raise TypeError(
                f"{type(self).__name__}.with_bounds: its settings belong to its sub-filters; "
                "build the filter anew with the other bounds"
            )
        new = copy.copy(self)
        state = new.__dict__
        state.pop("_driver", None)  # the numeric driver holds the old box
        state["bounds"] = bounds
        state["_settings"] = self._settings.copy()
        state["_sinks"] = []
        state["_origin"] = own[2]  # whose step (and settings' owner) this is
        return new

    # -- live and read-only settings ------------------------------------------------------
    def _set_live(self, prefix: str, value: float) -> None:
        """Write a live setting into this filter's ``s`` and every composite's copy."""
        if "step" in self.__dict__:
            for s in self.step.settings:
                if s.name.split("/")[0] == prefix:
                    self._settings[s.index] = value
        for array, index in self._sinks:
            for name, i in index.items():
                if name.split("/")[0] == prefix:
                    array[i] = value

    def __setattr__(self, name: str, value: Any) -> None:
        if self._frozen and not name.startswith("_") and name not in self._live:
            raise ReadOnlySettingError(
                f"{type(self).__name__}.{name} is fixed at construction (it is compiled into "
                f"the filter's step); build a new filter. Live settings: {list(self._live)}"
            )
        object.__setattr__(self, name, value)

    def _freeze(self) -> None:
        object.__setattr__(self, "_frozen", True)


def check_bounds(system: ControlAffineSystem, bounds: InputBounds) -> None:
    if not isinstance(bounds, InputBounds):
        raise TypeError(f"bounds must be an InputBounds, got {type(bounds).__name__}")
    if bounds.size != system.n_controls:
        raise DimensionError(
            f"bounds have {bounds.size} entries but system '{system.name}' has "
            f"{system.n_controls} inputs"
        )


def checked_weight(weight: Any, q: int) -> np.ndarray:
    """W (q, q) symmetric positive definite (identity for None), or a clear error."""
    if weight is None:
        return np.eye(q)
    try:
        W = np.array(weight, dtype=float)
    except (TypeError, ValueError):
        raise DimensionError(f"weight must be a numeric (q, q) = ({q}, {q}) matrix") from None
    if W.shape != (q, q):
        raise DimensionError(f"weight must have shape ({q}, {q}), got {W.shape}")
    if not np.isfinite(W).all():
        raise ValueError(f"weight must be finite, got {W.tolist()}")
    if not np.allclose(W, W.T, rtol=1e-12, atol=0.0):
        raise ValueError(f"weight must be symmetric, got {W.tolist()}")
    if np.linalg.eigvalsh(W).min() <= 0:
        raise ValueError(
            f"weight must be positive definite, got eigenvalues {np.linalg.eigvalsh(W)}"
        )
    return W


def positive(name: str, value: Any) -> float:
    """``value`` as a float, or a ValueError unless it is a finite number > 0."""
    return _number(name, value, lambda v: v > 0, "> 0")


def nonnegative(name: str, value: Any) -> float:
    """``value`` as a float, or a ValueError unless it is a finite number >= 0."""
    return _number(name, value, lambda v: v >= 0, ">= 0")


def _number(name: str, value: Any, ok, what: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise TypeError(f"{name} must be a finite number {what}, got {value!r}")
    value = float(value)
    if not (np.isfinite(value) and ok(value)):
        raise ValueError(f"{name} must be a finite number {what}, got {value!r}")
    return value


def checked_flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def checked_barriers(barriers: Any, system: ControlAffineSystem, who: str, kind: type) -> tuple:
    """``barriers`` as a non-empty tuple of ``kind`` written for ``system``."""
    out = (barriers,) if isinstance(barriers, kind) else tuple(barriers)
    if not out:
        raise ValueError(f"{who} needs at least one barrier")
    for b in out:
        if not isinstance(b, kind):
            raise TypeError(
                f"{who}: barriers must be {kind.__name__} objects, got {type(b).__name__}"
            )
        if b.system is not system:
            raise ValueError(f"{who}: barrier '{b.name}' was built for another system")
    return out


def robust_repr(flt: SafetyFilter) -> str:
    """ ", disturbance=..., issf=..., sampled_data=..." for the terms a filter was given."""
    terms = (
        ("disturbance", flt.disturbance), ("issf", flt.issf), ("sampled_data", flt.sampled_data)
    )  # fmt: skip
    return "".join(f", {name}={value!r}" for name, value in terms if value is not None)
