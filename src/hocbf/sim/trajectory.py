"""The frozen result of a closed-loop run, with save/load (npz + JSON metadata)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from hocbf.errors import DimensionError
from hocbf.qp import QPStatus
from hocbf.sim import trajectory_file

# info keys that measure the machine, not the run (wall times): equals() skips them
TIMING_INFO_KEYS = ("solve_s",)


@dataclass(frozen=True)
class Trajectory:
    """A closed-loop run with N control steps of length dt.

    Attributes:
        t: (N + 1,) sample times [s]; t[k] is the start of step k, t[N] the end.
        x: (N + 1, n) states at those times.
        u: (N, q) applied inputs, held constant over each step (zero-order hold).
        u_nom: (N, q) nominal inputs before filtering.
        status: (N,) object array of :class:`QPStatus`, one per step.
        info: per-step diagnostics, each an array with N rows (e.g. ``"b"``, ``"k_F"``);
            a run with a plant adds ``"plant/x_measured"``, ``"plant/u_applied"`` and
            ``"plant/x_fine"`` (N, m, n) (:meth:`fine_states`), an observer
            ``"observer/<name>"``.
        metadata: parameters of the run and package versions (JSON-serialisable).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_nom: np.ndarray
    status: np.ndarray
    info: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("t", "x", "u", "u_nom", "status"):
            getattr(self, name).setflags(write=False)
        for value in self.info.values():
            value.setflags(write=False)

    @property
    def n_steps(self) -> int:
        return int(self.u.shape[0])

    @property
    def dt(self) -> float:
        return float(self.metadata.get("dt", self.t[1] - self.t[0]))

    def count(self, status: QPStatus) -> int:
        """Number of steps whose filter reported ``status``, or whose QP did.

        An OVERLAP step (Type-2) is counted under OVERLAP and under its joint QP's own
        status (``info["qp_status"]``): ``count(INFEASIBLE)`` includes infeasible QPs
        at overlaps.
        """
        # elementwise == on the object arrays: an enum member equals only itself
        hits = np.asarray(self.status == status, dtype=bool)
        n = int(hits.sum())
        qp = self.info.get("qp_status")
        if status is not QPStatus.OVERLAP and qp is not None:
            overlap = np.asarray(self.status == QPStatus.OVERLAP, dtype=bool)
            n += int((overlap & np.asarray(np.asarray(qp, dtype=object) == status)).sum())
        return n

    def fine_states(self) -> tuple[np.ndarray, np.ndarray]:
        """The true states at every integration step of the plant: times (N m + 1,) [s]
        and states (N m + 1, n), from ``info["plant/x_fine"]`` (a run with ``plant=``);
        the first row is x_0, rows k m, k = 0..N, are the samples.

        Raises:
            KeyError: the run recorded no fine states (``simulate`` without a plant).
        """
        fine = self.info.get("plant/x_fine")
        if fine is None:
            raise KeyError(
                "this trajectory holds no states between samples: run hocbf.simulate with "
                "plant=... (hocbf.mujoco.MujocoPlant, or hocbf.sim.plant.ModelPlant(system, "
                "substeps=10) for the model)"
            )
        n_steps, m, n = fine.shape
        times = self.t[0] + np.arange(n_steps * m + 1) * (self.dt / m)
        times[::m] = self.t  # the samples exactly as recorded
        return times, np.vstack([self.x[:1], fine.reshape(n_steps * m, n)])

    def min_between(self, barrier: Any, params: Any = None) -> float:
        """min of b over every integration step of the plant (samples included); see
        :meth:`barrier_values` with ``between=True``."""
        return float(np.min(self.barrier_values(barrier, params, between=True)))

    def barrier_values(self, barrier: Any, params: Any = None, between: bool = False) -> np.ndarray:
        """b(t_k, x_k, p_k) at every sample, (N + 1,), in one mapped CasADi call.

        With ``between=True``: at every state of :meth:`fine_states` instead, (N m + 1,),
        each step's parameters held over its period (a row of an (N + 1, n_params)
        ``params`` array applies from its sample to the next).

        Args:
            barrier: an HOCBF; its ``value_function`` (t (1), x (n), p (n_params)) -> b (1)
                is evaluated with ``.map(N + 1)`` over the samples.
            params: the barrier's runtime parameters: None (the barrier has none), a
                (n_params,) array constant over the run, or an (N + 1, n_params) array,
                one row per sample time.

        Raises:
            DimensionError: the barrier's state size differs from the trajectory's, or
                ``params`` has neither accepted shape.
        """
        fn, n_params = _value_function(barrier)
        times, states = self.fine_states() if between else (self.t, self.x)
        n_samples, n = self.x.shape
        if fn.size1_in(1) != n:
            raise DimensionError(
                f"barrier {getattr(barrier, 'name', barrier)!r} is written for {fn.size1_in(1)} "
                f"states, the trajectory has {n}"
            )
        P = _params_table(params, n_params, n_samples)
        if between:  # sample k's row over its period (zero-order hold), the last at t_N
            m = (len(times) - 1) // max(1, n_samples - 1)
            P = np.vstack([np.repeat(P[:-1], m, axis=0), P[-1:]])
        values = fn.map(len(times))(times.reshape(1, -1), states.T, P.T)
        return np.asarray(values, dtype=float).reshape(-1)

    def equals(
        self,
        other: Any,
        atol: float = 0.0,
        *,
        ignore: tuple[str, ...] = TIMING_INFO_KEYS,
        metadata: bool = False,
    ) -> bool:
        """Whether ``other`` holds the same run: t, x, u, u_nom, status and info.

        Float arrays agree within ``atol`` (absolute, element-wise; NaN equals NaN), other
        arrays exactly. The info keys in ``ignore`` (default: the wall times ``solve_s``)
        and the metadata (creation time, wall time, versions) are not compared unless
        ``metadata`` is True. A non-Trajectory ``other`` is never equal.
        """
        if not isinstance(other, Trajectory):
            return False
        if not (np.isfinite(atol) and atol >= 0):
            raise ValueError(f"atol must be a finite number >= 0, got {atol!r}")
        for name in ("t", "x", "u", "u_nom"):
            if not _arrays_equal(getattr(self, name), getattr(other, name), atol):
                return False
        if self.status.shape != other.status.shape or any(
            a is not b for a, b in zip(self.status, other.status, strict=True)
        ):
            return False
        keys = set(self.info) - set(ignore)
        if keys != set(other.info) - set(ignore):
            return False
        if not all(_arrays_equal(self.info[k], other.info[k], atol) for k in keys):
            return False
        return not metadata or self.metadata == other.metadata

    def __eq__(self, other: object) -> bool:
        """``equals(other, atol=0)``: the same recorded run (metadata and wall times aside)."""
        if not isinstance(other, Trajectory):
            return NotImplemented
        return self.equals(other)

    def save(self, path: str | Path, max_bytes: int = trajectory_file.MAX_LOAD_BYTES) -> Path:
        """Write to ``path`` (``.npz`` appended if missing); returns the path written.

        The format is :mod:`hocbf.sim.trajectory_file`'s. Refuses (TrajectoryFileError,
        nothing written) whatever :meth:`load` would refuse: inconsistent shapes, info
        arrays that are neither numbers, bools, str nor enum members of a known enum
        (QPStatus members are stored by name and restored), more than ``max_bytes``.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(path.suffix + ".npz")
        fields = {
            "t": self.t,
            "x": self.x,
            "u": self.u,
            "u_nom": self.u_nom,
            "status": self.status,
            "info": self.info,
            "metadata": self.metadata,
        }
        return trajectory_file.write(fields, path, max_bytes)

    @classmethod
    def load(cls, path: str | Path, max_bytes: int = trajectory_file.MAX_LOAD_BYTES) -> Trajectory:
        """Read a file written by :meth:`save`, checking it first.

        Every member's header is read before any data, and the load refuses a file
        whose arrays would take more than ``max_bytes`` (default 1 GiB).

        Raises:
            TrajectoryFileError: a missing, unexpected or malformed member, shapes that
                do not fit together (x must have one row per sample of t, ...), an
                unknown status name, or more than ``max_bytes`` of arrays.
        """
        fields = trajectory_file.read(Path(path), max_bytes)
        return cls(
            fields["t"],
            fields["x"],
            fields["u"],
            fields["u_nom"],
            fields["status"],
            fields["info"],
            fields["metadata"],
        )


def _value_function(barrier: Any) -> tuple[ca.Function, int]:
    """The barrier's (t, x, p) -> b Function and its parameter count."""
    fn = getattr(barrier, "value_function", None)
    if fn is not None:
        return fn, int(barrier.n_params)
    # transitional: pre-parameter barriers (b_expr in system.x, no time, no parameters)
    if not hasattr(barrier, "b_expr"):
        raise TypeError(
            f"barrier_values needs an HOCBF (with value_function or b_expr), got "
            f"{type(barrier).__name__}"
        )
    t, p = ca.SX.sym("t"), ca.SX.sym("p", 0)
    return ca.Function("barrier_value", [t, barrier.system.x, p], [barrier.b_expr]), 0


def _params_table(params: Any, n_params: int, n_samples: int) -> np.ndarray:
    """``params`` as an (n_samples, n_params) float array."""
    if params is None:
        if n_params:
            raise DimensionError(
                f"the barrier has {n_params} runtime parameter(s): pass params as a "
                f"({n_params},) array or an ({n_samples}, {n_params}) array"
            )
        return np.zeros((n_samples, 0))
    P = np.asarray(params, dtype=float)
    if P.shape == (n_params,):
        return np.broadcast_to(P, (n_samples, n_params))
    if P.shape == (n_samples, n_params):
        return P
    raise DimensionError(
        f"params must have shape ({n_params},) or ({n_samples}, {n_params}) (one row per "
        f"sample time), got {P.shape}"
    )


def _arrays_equal(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return False
    if a.dtype.kind in "fc" and b.dtype.kind in "fciub":
        return bool(np.allclose(a, b, rtol=0.0, atol=atol, equal_nan=True))
    return bool(np.array_equal(a, b))


def infeasible_steps(traj: Trajectory) -> np.ndarray:
    """(N,) bool: steps whose QP was certified infeasible (a Type-2 overlap counts when its
    joint QP was)."""
    # elementwise == on the object arrays: an enum member equals only itself
    status = np.asarray(traj.status, dtype=object)
    mask = np.asarray(status == QPStatus.INFEASIBLE, dtype=bool)
    joint = traj.info.get("qp_status")
    if joint is not None:
        joint = np.asarray(joint, dtype=object)
        mask |= np.asarray(status == QPStatus.OVERLAP, dtype=bool) & np.asarray(
            joint == QPStatus.INFEASIBLE, dtype=bool
        )
    return mask
