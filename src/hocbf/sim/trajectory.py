"""The frozen result of a closed-loop run, with save/load (npz + JSON metadata)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hocbf.qp import QPStatus
from hocbf.sim import trajectory_file


@dataclass(frozen=True)
class Trajectory:
    """A closed-loop run with N control steps of length dt.

    Attributes:
        t: (N + 1,) sample times [s]; t[k] is the start of step k, t[N] the end.
        x: (N + 1, n) states at those times.
        u: (N, q) applied inputs, held constant over each step (zero-order hold).
        u_nom: (N, q) nominal inputs before filtering.
        status: (N,) object array of :class:`QPStatus`, one per step.
        info: per-step diagnostics, each an array with N rows (e.g. ``"b"``, ``"k_F"``).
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
        """Number of steps whose filter reported ``status``."""
        return int(sum(s is status for s in self.status))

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
