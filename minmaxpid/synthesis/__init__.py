"""Synthesis: the game, its exact O(N) Newton step, the saddle-point solver, the μ-bisection,
and the paper's Proposition 1 conditions (eqs. 19–23), used for initialisation."""

from .pipeline import synthesize
from .result import Synthesis, SynthesisOptions, Trial
from .game import PRESETS, Game, bryson_R
from .nominal import Nominal, tune_nominal
from .proposition1 import Condition, Proposition1Report, check_proposition1
from .saddle import NewtonOptions, Saddle, solve_saddle
from .threshold import concavity_threshold

__all__ = ["Condition", "Game", "NewtonOptions", "Nominal", "PRESETS", "Proposition1Report", "Saddle",
           "Synthesis", "SynthesisOptions", "Trial", "bryson_R", "synthesize", "check_proposition1", "concavity_threshold", "solve_saddle", "tune_nominal"]
