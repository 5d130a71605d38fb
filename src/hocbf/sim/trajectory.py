"""The frozen result of a closed-loop run, with save/load (npz + JSON metadata)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hocbf.qp import QPStatus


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

    def save(self, path: str | Path) -> Path:
        """Write to ``path`` (``.npz`` appended if missing); returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(path.suffix + ".npz")
        arrays = {"t": self.t, "x": self.x, "u": self.u, "u_nom": self.u_nom}
        arrays["status"] = np.array([s.name for s in self.status], dtype=str)
        status_keys = []
        for key, value in self.info.items():
            if value.dtype == object and value.size and isinstance(value.flat[0], QPStatus):
                status_keys.append(key)  # e.g. qp_status: stored by member name
                value = np.array([s.name for s in value.flat], dtype=str).reshape(value.shape)
            arrays[f"info/{key}"] = value
        meta = {**self.metadata, "_status_info_keys": status_keys}
        arrays["metadata_json"] = np.array(json.dumps(meta, default=_jsonable))
        np.savez_compressed(path, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by :meth:`save`."""
        with np.load(Path(path), allow_pickle=False) as data:
            info = {k[len("info/") :]: data[k] for k in data.files if k.startswith("info/")}
            status = np.array([QPStatus[s] for s in data["status"]], dtype=object)
            metadata = json.loads(str(data["metadata_json"]))
            for key in metadata.pop("_status_info_keys", []):
                names = info[key]
                info[key] = np.array([QPStatus[s] for s in names.flat], dtype=object).reshape(
                    names.shape
                )
            return cls(data["t"], data["x"], data["u"], data["u_nom"], status, info, metadata)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return repr(value)
