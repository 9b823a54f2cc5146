"""Closed loop with faulty measurements: fault model (7)–(8), PID gains, loop (13)–(16)."""

from .closed_loop import ClosedLoop
from .faults import FaultModel
from .gains import Gains

__all__ = ["ClosedLoop", "FaultModel", "Gains"]
