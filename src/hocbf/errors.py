"""Exception hierarchy: one base, each subclass also inheriting the matching builtin."""

from __future__ import annotations

from typing import Any


class HocbfError(Exception):
    """Base class of every error raised by hocbf."""


class DimensionError(HocbfError, ValueError):
    """An array or expression has the wrong shape."""


class BoundsError(HocbfError, ValueError):
    """Input bounds are malformed (lower > upper, NaN, wrong length)."""


class ModelParameterError(HocbfError, ValueError):
    """A model's physical parameters are invalid (non-positive, NaN, Lc > L)."""


class RelativeDegreeError(HocbfError, ValueError):
    """The class-K functions given do not match the barrier's relative degree."""


class SolverNotInstalledError(HocbfError, ImportError):
    """An optional QP backend was requested but its package is not installed."""


class PlotError(HocbfError, ValueError):
    """Arguments to a plotting function are inconsistent (no runs, wrong number of axes)."""


class SimulationError(HocbfError, RuntimeError):
    """A simulation could not continue (non-finite state, bad controller output)."""


class InfeasibleQPError(HocbfError, RuntimeError):
    """A safety-filter QP was certified infeasible and the caller asked to raise.

    Attributes:
        qp: the :class:`hocbf.qp.QP` that has no solution.
        solution: the verified :class:`hocbf.qp.QPSolution` carrying the certificate.
    """

    def __init__(self, message: str, qp: Any = None, solution: Any = None) -> None:
        super().__init__(message)
        self.qp = qp
        self.solution = solution


class NotCompilableError(HocbfError, TypeError):
    """A controller, filter or activation has no symbolic form for the compiled rollout.

    The message names the object and the protocol it would need (e.g.
    ``hocbf.sim.compiled_step.CompilableController``); ``hocbf.simulate`` runs it as is.
    """


class CompileError(HocbfError, RuntimeError):
    """Compiled C was required (``compile="jit"``) but cannot be had: no C compiler works
    here, the build failed, or the compiled code disagrees with CasADi's virtual machine.
    The one error of :mod:`hocbf.core.compiled`, for single steps and rollouts alike."""


class StudySpecError(HocbfError, ValueError):
    """A study spec is malformed: the message names the field and what was expected."""


class StudyDatabaseError(HocbfError, ValueError):
    """A study database cannot be used: another spec's, not a study database, or damaged."""


class BackendNotInstalledError(HocbfError, ImportError):
    """An optional execution backend (Ray) was requested but its package is not installed."""


class NonFiniteInputError(HocbfError, ValueError):
    """A filter was given a NaN or infinite state, nominal input or parameter."""


class ReadOnlySettingError(HocbfError, AttributeError):
    """A filter setting that is fixed at construction was assigned to (build a new filter)."""


class ArgumentTypeError(HocbfError, TypeError):
    """An argument has the wrong type: the message names it and the type expected."""


class ClassKError(HocbfError, ValueError):
    """A function given as an extended class-K function is not one (alpha(0) != 0, not
    strictly increasing, not finite, or not usable on a CasADi symbol)."""


class TrajectoryFileError(HocbfError, ValueError):
    """A trajectory file cannot be read back: a missing or malformed member, a shape that
    does not match the others, an unknown status, or more data than the load cap allows."""


class SettingError(HocbfError, ValueError):
    """A setting has the right type but is out of range (NaN, negative, zero where > 0 is
    required): the message names it and the range expected."""


class MismatchError(HocbfError, ValueError):
    """Parts of a closed loop that do not belong together (a filter built for another
    system, a controller whose output size is not the system's n_controls): the message
    names both parts."""
