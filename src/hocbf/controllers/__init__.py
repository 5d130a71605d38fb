"""Nominal controllers: joint references, a saturated PID, a law from a CasADi expression."""

from hocbf.controllers.compilable import Compilable
from hocbf.controllers.pid import PID
from hocbf.controllers.reference import QuinticReference

__all__ = ["PID", "Compilable", "QuinticReference"]
