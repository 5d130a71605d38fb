"""Which tasks a study runs: single rollouts, or batches of rollouts that share a loop.

With engine "simulate" every pending (rollout, method) pair is one task, as
:func:`hocbf.studies.run.pending_tasks` yields them. With "rollout" or "auto" the pending
pairs of a window of consecutive rollouts are grouped by (method, every input but the
family's x0-parameters); a group of two or more becomes :class:`BatchTask` s of at most
``batch_size`` members, split evenly into at least ``spread`` batches (the workers) where
it is large enough, so that one costly method does not run on one worker while the others
idle; the rest stay single tasks on the compiled loop. Under "auto" a method without a
compiled form (checked once per method, in the driver) runs its rollouts singly with
``simulate``; under "rollout" it is a spec error.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import replace

from hocbf.errors import HocbfError, StudySpecError
from hocbf.studies.batch import BatchTask, Task, batch_key
from hocbf.studies.engine import Engine, why_not_compiled
from hocbf.studies.family import Family
from hocbf.studies.registry import get_family
from hocbf.studies.rollout import RolloutTask
from hocbf.studies.spec import StudySpec

DEFAULT_BATCH_SIZE = 64
# rollouts whose pending pairs are grouped together: bounds the driver's memory
WINDOW_BATCHES = 16


def plan_tasks(
    spec: StudySpec,
    pending: Iterable[RolloutTask],
    batch_size: int = DEFAULT_BATCH_SIZE,
    spread: int = 1,
) -> Iterator[Task]:
    """The tasks that run ``pending`` (tasks by rollout index) under ``spec.engine``.

    Raises:
        StudySpecError: engine "rollout" with a method that has no compiled form.
    """
    if int(batch_size) != batch_size or batch_size < 1:
        raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
    if spec.engine is Engine.SIMULATE:
        yield from pending
        return
    family = get_family(spec.family)
    compiled = _CompiledMethods(family, spec.engine)
    window: list[RolloutTask] = []
    indices: set[int] = set()
    for task in pending:
        if task.rollout_index not in indices and len(indices) == WINDOW_BATCHES * batch_size:
            yield from _grouped(window, family, compiled, batch_size, spread)
            window, indices = [], set()
        window.append(task)
        indices.add(task.rollout_index)
    yield from _grouped(window, family, compiled, batch_size, spread)


def _grouped(
    window: list[RolloutTask],
    family: Family,
    compiled: _CompiledMethods,
    batch_size: int,
    spread: int,
) -> Iterator[Task]:
    groups: dict[tuple, list[RolloutTask]] = {}
    for task in window:
        engine = compiled.engine_for(task)
        if engine is Engine.SIMULATE:
            yield replace(task, engine=engine)
        else:
            groups.setdefault(batch_key(family, task), []).append(replace(task, engine=engine))
    for members in groups.values():
        for chunk in split_evenly(members, batch_size, spread):
            if len(chunk) == 1:
                yield chunk[0]
            else:
                yield BatchTask(family.name, chunk[0].method, chunk[0].engine, tuple(chunk))


def split_evenly(items: list, most: int, least_chunks: int = 1) -> list[list]:
    """``items`` in the fewest chunks of at most ``most``, sizes differing by at most one
    (65 rollouts with most = 64 give 33 + 32, not 64 + 1); at least ``least_chunks``
    chunks as long as each keeps 2 items."""
    n = max(math.ceil(len(items) / most), min(least_chunks, len(items) // 2))
    base, extra = divmod(len(items), n) if n else (0, 0)
    out, start = [], 0
    for i in range(n):
        size = base + (i < extra)
        out.append(items[start : start + size])
        start += size
    return out


class _CompiledMethods:
    """Per method, whether it compiles (decided on the first rollout whose scenario builds)."""

    def __init__(self, family: Family, engine: Engine) -> None:
        self.family, self.engine = family, engine
        self.known: dict[str, bool] = {}

    def engine_for(self, task: RolloutTask) -> Engine:
        """The engine for ``task``: spec's, or SIMULATE for a method not compiled under AUTO."""
        if task.method not in self.known:
            try:
                err = why_not_compiled(self.family, task.method, task.inputs)
            except (HocbfError, ValueError):
                # this rollout cannot be built: its worker records the error; decide later
                return self.engine
            if err is not None and self.engine is Engine.ROLLOUT:
                raise StudySpecError(
                    f'engine = "rollout": method {task.method!r} has no compiled form ({err}); '
                    'use engine = "auto" to run it with simulate, or drop it from methods'
                )
            self.known[task.method] = err is None
        return self.engine if self.known[task.method] else Engine.SIMULATE
