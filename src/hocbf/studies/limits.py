"""Sizes a study may have on this machine: steps per rollout, rows, the spec file.

A spec is machine-independent data, but running it is not: a horizon of 1e9 s, or 1e12
rollouts, passes every per-field check and then exhausts memory. These bounds refuse such
a spec before anything runs, with the numbers: one rollout's arrays (about
``BYTES_PER_STEP`` per step, measured: a point-mass run with three Type-2 switched QP (20)
filters peaks at 1.9 KB per step in ``simulate``, twice that allowed for measuring) must
fit in half the machine's memory, and so must the driver's set of finished rows
(``BYTES_PER_ROW``) that a resumed run holds.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

from hocbf.errors import StudyDatabaseError, StudySpecError

BYTES_PER_STEP = 4096
BYTES_PER_ROW = 256  # the driver's (rollout_index, method) entry of a row already written
DISK_BYTES_PER_ROW = 2048  # a row in the database file (about 1 KB measured, twice allowed)
MAX_SPEC_BYTES = 1 << 20  # a spec is a few hundred bytes; 1 MiB is not a spec


def machine_memory() -> int:
    """Physical memory of this machine [bytes] (2 GiB if it cannot be read)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 2 << 30


def max_steps() -> int:
    """Most steps one rollout may have here."""
    return machine_memory() // 2 // BYTES_PER_STEP


def max_rows() -> int:
    """Most rows (rollouts x methods) one study may have here."""
    return machine_memory() // 2 // BYTES_PER_ROW


def steps_of(duration: float, dt: float) -> float:
    return math.inf if dt <= 0 else duration / dt


def check_steps(duration: float, dt: float, where: str = "Setup") -> None:
    """ValueError if a rollout of ``duration`` [s] at ``dt`` [s] cannot fit in memory."""
    steps = steps_of(duration, dt)
    if steps > max_steps():
        raise ValueError(f"{where}: {_steps_message(steps, duration, dt)}")


def check_spec_sizes(source: str, horizon: tuple[str, str] | None, supports, rows: int) -> None:
    """StudySpecError if the spec's largest rollout or its row count cannot fit here.

    ``supports``: parameter name -> (smallest, largest) value its distribution can draw.
    """
    if horizon is not None:
        duration, dt = horizon
        longest, smallest = supports[duration][1], supports[dt][0]
        steps = steps_of(longest, smallest)
        if steps > max_steps():
            raise StudySpecError(
                f"{source}: parameters.{duration} / parameters.{dt}: "
                + _steps_message(steps, longest, smallest)
            )
    if rows > max_rows():
        raise StudySpecError(
            f"{source}: n_rollouts x methods = {rows:.3g} rows, more than this machine can "
            f"track ({max_rows():.3g}: about {BYTES_PER_ROW} B per row in half of its "
            f"{_gib(machine_memory())} of memory); split the study into several specs"
        )


def check_disk(db: Path, rows_to_write: int) -> None:
    """StudyDatabaseError if the rows still to write cannot fit on the database's disk."""
    folder = db.parent if db.parent.exists() else Path.cwd()
    free = shutil.disk_usage(folder).free
    need = rows_to_write * DISK_BYTES_PER_ROW
    if need > free:
        raise StudyDatabaseError(
            f"{db}: {rows_to_write} rows still to write need about {_gib(need)} (about "
            f"{DISK_BYTES_PER_ROW} B per row), but {folder} has {_gib(free)} free; nothing was run"
        )


def _steps_message(steps: float, duration: float, dt: float) -> str:
    return (
        f"up to {steps:.3g} steps per rollout (duration {duration:g} s at dt {dt:g} s), more "
        f"than this machine can hold ({max_steps():.3g}: about {BYTES_PER_STEP} B per step "
        f"in half of its {_gib(machine_memory())} of memory); shorten the duration or raise dt"
    )


def _gib(n: float) -> str:
    return f"{n / (1 << 30):.3g} GiB"
