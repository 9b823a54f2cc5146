"""Trust the tuned gains: the L2-gain certificate checked in the independent simulator, the
game's worst case replayed there, and baselines through the same evaluation (issue 6).

    validate(game, worst, scenario_set, baselines=, options=) -> Validation
    replay(problem, k, delta, phi, ...) -> Replay
    Certificate(mu, J, P0).check(response) -> Margin

Definitions: docs/validation.md.
"""

from .certificate import REASONS, Certificate, Margin
from .replay import Replay, replay
from .validate import Validation, ValidationOptions, WorstCase, validate

__all__ = ["Certificate", "Margin", "REASONS", "Replay", "Validation", "ValidationOptions",
           "WorstCase", "replay", "validate"]
