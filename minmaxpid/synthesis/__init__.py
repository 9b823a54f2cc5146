"""Synthesis: the paper's Proposition 1 conditions (eqs. 19–23), used for initialisation."""

from .proposition1 import Condition, Proposition1Report, check_proposition1

__all__ = ["Condition", "Proposition1Report", "check_proposition1"]
