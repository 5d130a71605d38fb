"""The family protocol: what a system needs to be studied with ``hocbf study``.

A family is a parameterised set of closed-loop experiments:

- ``parameters``: every input a spec may set or randomise, each a :class:`Parameter`
  with its default, unit and accepted values (checked before any rollout runs);
- ``methods``: the names a spec chooses from (each a safety filter, or none);
- ``build(inputs)``: one set of inputs (every parameter named) -> a :class:`Setup`
  holding the system, the barriers, a filter per method, the nominal controller, x0,
  dt and the horizon;
- ``measure(setup, method, traj)``: a finished :class:`Trajectory` -> a
  :class:`StudyResult` (the default measures the barriers of the setup; override it to
  add system-specific metrics).

Write one by subclassing :class:`Family` (class attributes and a ``build`` method) or by
instantiating it with keywords (``Family(parameters=..., methods=..., build=fn)``), then
register it (:func:`hocbf.studies.register_family`). See docs/studies.md ("Your own
family").
"""

from __future__ import annotations

import keyword
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hocbf.core.system import ControlAffineSystem
from hocbf.sim.simulate import rk4_step_function
from hocbf.sim.trajectory import Trajectory
from hocbf.studies.limits import check_steps
from hocbf.studies.parameters import Number, Parameter
from hocbf.studies.result import HERMITE_FRACTIONS, StudyResult

Inputs = Mapping[str, Number]
# what a Setup must offer; the built-in families return their scenario objects, which do
SETUP_ATTRIBUTES = ("system", "barriers", "x0", "dt", "duration", "controller", "safety_filter")


@dataclass(frozen=True)
class Setup:
    """One rollout's closed loop, built by ``Family.build`` from one set of inputs.

    Attributes:
        system: the plant (:class:`hocbf.ControlAffineSystem`), state x (n,), input u (q,).
        barriers: the barriers b_i(x) >= 0 whose values every row measures (HOCBF or
            anything with ``value(x)``), or a function of no arguments returning them
            (built only when measured).
        filters: method name -> function of no arguments returning that method's safety
            filter (anything with ``solve(t, x, u_nom)``), or None for no filter. Called
            when the method runs, so unused methods cost nothing.
        controller: function of no arguments returning a fresh nominal controller
            ``(t, x) -> u_nom`` (a new one per rollout: controllers may hold state).
        x0: initial state (n,). dt: control and integration step [s].
        duration: horizon [s]; a rollout has round(duration / dt) steps.
        data: anything the family's own ``measure`` needs (not read by hocbf).
        params: the filters' runtime parameters (as ``simulate``'s ``params=``), or None.
            With them one filter object can serve every rollout of a study.
        rollout_compile: how the compiled loop runs (engines "rollout"/"auto"): "vm"
            (default; a loop built per rollout pays no C compile) or "auto"/"jit" (C,
            worth it when the filters and controller gains are the same for many rollouts:
            the loop is cached by filter step and controller ``cache_key``).
    """

    system: ControlAffineSystem
    barriers: Sequence[Any] | Callable[[], Sequence[Any]]
    filters: Mapping[str, Callable[[], Any]]
    controller: Callable[[], Any]
    x0: Any
    dt: float
    duration: float
    data: Any = None
    params: Any = None
    rollout_compile: str = "vm"

    def __post_init__(self) -> None:
        object.__setattr__(self, "x0", np.asarray(self.x0, dtype=float).reshape(-1))
        if self.x0.shape != (self.system.n_states,):
            raise ValueError(
                f"Setup.x0 must have the system's {self.system.n_states} states, "
                f"got shape {self.x0.shape}"
            )
        for name in ("dt", "duration"):
            value = getattr(self, name)
            ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
            if not (ok and np.isfinite(value) and value > 0):
                raise ValueError(f"Setup.{name} must be a finite number > 0 [s], got {value!r}")
        check_steps(self.duration, self.dt)

    def safety_filter(self, method: str) -> Any:
        """The filter of ``method`` (None: the nominal loop), built now."""
        try:
            make = self.filters[method]
        except KeyError:
            raise ValueError(
                f"unknown method {method!r}; this setup has {sorted(self.filters)}"
            ) from None
        return make()


def measured_barriers(setup: Any) -> tuple[Any, ...]:
    """The barriers of any setup (a :class:`Setup` or an object with ``barriers``)."""
    barriers = setup.barriers
    return tuple(barriers() if callable(barriers) else barriers)


_TUPLES = ("parameters", "methods", "all_methods", "x0_parameters", "horizon")
_KEYWORDS = ("name", "description", *_TUPLES, "build", "measure", "start_margins")


class Family:
    """A family of closed-loop experiments that ``hocbf study`` samples and runs.

    Class attributes (or keywords of the constructor):
        description: one line for tables and messages.
        parameters: tuple of :class:`Parameter` (name, default, unit, meaning, domain,
            integer); every spec value is checked against the domain before anything runs.
        methods: tuple of method names, each a key of ``Setup.filters``.
        all_methods: what a spec's ``methods = "all"`` means (None: every method). Methods
            added later (variants) stay out of it, so existing specs keep their identity.
        x0_parameters: parameters that enter only x0: rollouts differing only in them
            can run as one compiled batch (engines "rollout" and "auto").
        horizon: the names of the horizon [s] and step [s] parameters, or None: then
            ``("duration", "dt")`` if the family has both. With them the spec check bounds
            the steps per rollout by the machine's memory.
        name: set by :func:`register_family` (the name specs use).

    Methods: ``build`` (required), ``measure`` and ``start_margins`` (optional).
    """

    name: str = ""
    description: str = ""
    parameters: tuple[Parameter, ...] = ()
    methods: tuple[str, ...] = ()
    all_methods: tuple[str, ...] | None = None
    x0_parameters: tuple[str, ...] = ()
    horizon: tuple[str, str] | None = None

    def __init__(self, **attributes: Any) -> None:
        for key, value in attributes.items():
            if key not in _KEYWORDS:
                raise TypeError(f"Family() got an unknown keyword {key!r}; valid: {_KEYWORDS}")
            if key in _TUPLES and value is not None:
                value = tuple(value)
            setattr(self, key, value)

    def build(self, inputs: Inputs) -> Setup:
        """The closed loop of ``inputs`` (every parameter named, already checked).

        Raise ``ValueError`` (or a HocbfError) for a combination that cannot run (e.g. a
        start inside an obstacle): the rollout becomes an ``error`` row with the message.
        """
        raise NotImplementedError(f"family {self.name!r} must define build(inputs)")

    def measure(self, setup: Any, method: str, traj: Trajectory) -> StudyResult:
        """The result of ``traj``: b_i at every sample and at three points inside every
        step (one RK4 step from the sample with the held input). It must not read
        ``setup.x0``: rollouts of one batch share one setup (the trajectory has x0)."""
        return StudyResult(traj, *barrier_values(setup, traj))

    def start_margins(self, setup: Any, safety_filter: Callable[[str], Any]) -> dict | None:
        """Optional: numbers describing x0 for the summary's split by start state (the
        built-ins give psi_x0, b_F_x0). ``safety_filter(method)`` builds (or reuses) a
        method's filter. None (the default): no split."""
        return None

    def horizon_parameters(self) -> tuple[str, str] | None:
        if self.horizon is not None:
            return self.horizon
        names = {p.name for p in self.parameters}
        return ("duration", "dt") if {"duration", "dt"} <= names else None

    def __repr__(self) -> str:
        return f"<hocbf study family {self.name or type(self).__name__!r}>"


def barrier_values(setup: Any, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """b_i at the samples (N + 1, n_b) and its minimum per barrier over the run (n_b,),
    the minimum taken also at ``HERMITE_FRACTIONS`` of every step (x there is one RK4
    step of s dt from x_k with u_k held, as the simulation integrates)."""
    barriers = measured_barriers(setup)
    if not barriers:
        raise ValueError("the setup has no barriers to measure")
    x, u, t = traj.x, traj.u, traj.t
    rk4 = rk4_step_function(setup.system).map(x.shape[0] - 1)
    inside = np.vstack([np.asarray(rk4(x[:-1].T, u.T, s * traj.dt)).T for s in HERMITE_FRACTIONS])
    t_inside = np.concatenate([t[:-1] + s * traj.dt for s in HERMITE_FRACTIONS])
    at_samples = np.column_stack([_values(b, x, t) for b in barriers])
    between = np.column_stack([_values(b, inside, t_inside) for b in barriers])
    return at_samples, np.minimum(at_samples.min(axis=0), between.min(axis=0, initial=np.inf))


def _values(barrier: Any, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """b at every row of x (K, n) and time of t (K,) [s]."""
    if getattr(barrier, "n_params", 0):
        raise ValueError(
            f"barrier {getattr(barrier, 'name', barrier)!r} takes runtime parameters; give "
            "the Setup barriers without them, or override Family.measure"
        )
    if hasattr(barrier, "psi_samples"):  # HOCBF with time and parameters: one call
        return np.asarray(barrier.psi_samples(x, t))[:, 0]
    fn = getattr(barrier, "psi_function", None)
    if fn is not None and fn.n_in() == 2:  # HOCBF (x, delta) -> psi: one vectorised call
        out = fn.map(x.shape[0])(x.T, np.ones((barrier.relative_degree, x.shape[0])))
        return np.asarray(out)[0]
    return np.array([barrier.value(row) for row in x])  # anything with value(x)


def check_family(name: str, family: Family) -> None:
    """Raise TypeError/ValueError naming what is wrong with ``family`` (at registration)."""
    where = f"family {name!r}"
    if not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name):
        raise ValueError(f"a family name must be an identifier (e.g. 'unicycle'), got {name!r}")
    if not callable(getattr(family, "build", None)):
        raise TypeError(f"{where}: needs build(inputs) -> Setup, got {family!r}")
    params = family.parameters
    if not params or not all(isinstance(p, Parameter) for p in params):
        raise TypeError(f"{where}: parameters must be a non-empty tuple of Parameter")
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: a parameter name appears twice: {sorted(names)}")
    for p in params:
        if not isinstance(p.name, str) or not p.name.isidentifier():
            raise ValueError(f"{where}: parameter name must be an identifier, got {p.name!r}")
        if not isinstance(p.unit, str) or not p.unit:
            raise ValueError(f"{where}: parameter {p.name!r} needs a unit ('1' if none)")
        ok = isinstance(p.default, (int, float)) and not isinstance(p.default, bool)
        ok = ok and p.domain.contains(p.default)
        if not ok or (p.integer and p.default != int(p.default)):
            raise ValueError(
                f"{where}: default of {p.name!r} ({p.default!r}) must be "
                f"{'an integer ' if p.integer else 'a number '}{p.domain.describe()}"
            )
    methods = family.methods
    if not methods or not all(isinstance(m, str) and m for m in methods):
        raise TypeError(f"{where}: methods must be a non-empty tuple of names")
    if len(set(methods)) != len(methods):
        raise ValueError(f"{where}: a method is listed twice: {list(methods)}")
    if family.all_methods is not None and not set(family.all_methods) <= set(methods):
        raise ValueError(f"{where}: all_methods must be a subset of methods")
    unknown = set(family.x0_parameters) - set(names)
    if unknown:
        raise ValueError(f"{where}: x0_parameters {sorted(unknown)} are not its parameters")
    horizon = family.horizon_parameters()
    if horizon is not None and not set(horizon) <= set(names):
        raise ValueError(f"{where}: horizon {horizon} names parameters it does not have")


def check_setup(family: Family, setup: Any) -> Any:
    """``setup`` if it offers every attribute a rollout reads and a filter for every
    method; TypeError (a bug in the family, which stops the study) otherwise."""
    missing = [a for a in SETUP_ATTRIBUTES if not hasattr(setup, a)]
    if missing:
        raise TypeError(
            f"family {family.name!r}: build() returned {type(setup).__name__} without "
            f"{missing}; return a hocbf.studies.Setup"
        )
    if isinstance(setup, Setup):
        absent = [m for m in family.methods if m not in setup.filters]
        if absent:
            raise TypeError(
                f"family {family.name!r}: build() gave no filter for methods {absent}; "
                "Setup.filters needs one entry per method (lambda: None for no filter)"
            )
    return setup
