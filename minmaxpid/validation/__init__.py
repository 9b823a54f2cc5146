"""Trust the tuned gains: the L2-gain certificate checked in the independent simulator, the
game's worst case replayed there, and baselines through the same evaluation (issue 6).

    validate(game, worst, scenario_set, baselines=, options=) -> Validation
    replay(problem, k, delta, phi, ...) -> Replay
    Certificate(mu, J, P0).check(response) -> Margin
    falsify(problem, k, certificate, ...) -> Falsification   (needs the ``cma`` package)
    scaled_check(problem, k, certificate, scenarios, target=...) -> Scaled

Definitions: docs/validation.md.
"""

from .certificate import REASONS, Certificate, Margin
from .falsify import Falsification, FalsifyOptions, falsify
from .replay import Replay, replay
from .scaled import Scaled, scaled_check
from .validate import Validation, ValidationOptions, WorstCase, validate

__all__ = ["Certificate", "Falsification", "FalsifyOptions", "Margin", "REASONS", "Replay",
           "Scaled", "Validation", "ValidationOptions", "WorstCase", "falsify", "replay",
           "scaled_check", "validate"]
