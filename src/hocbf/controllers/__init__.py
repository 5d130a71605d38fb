"""Nominal controllers: joint references and a saturated PID."""

from hocbf.controllers.pid import PID
from hocbf.controllers.reference import QuinticReference

__all__ = ["PID", "QuinticReference"]
