"""Discretisations of the closed loop: AB4 with RK4 start-up (eq. 54) and classical RK4."""

from .ab4 import AB4, quadrature_weights
from .rk4 import QUADRATURES, RK4, rk4_step
from .simulate import Trajectory, rollout, simulate
from .stability import UnstableStepError, check_step, scheme_stable

SCHEMES = {"ab4": AB4, "rk4": RK4}


def make_scheme(name: str, loop, tau: float, quadrature: str = "rectangle"):
    """The step map called ``name`` ('ab4' or 'rk4') for ``loop`` with step ``tau`` (s).

    ``quadrature`` ('rectangle', the paper's eq. 55, or 'ab4') is the rule the objective sums
    the running cost with (:func:`quadrature_weights`); ValueError naming it when unknown.
    """
    try:
        cls = SCHEMES[name]
    except KeyError:
        raise ValueError(f"scheme must be one of {sorted(SCHEMES)}, got {name!r}") from None
    return cls(loop, float(tau), quadrature=quadrature)


__all__ = ["AB4", "QUADRATURES", "RK4", "SCHEMES", "Trajectory", "UnstableStepError",
           "check_step", "make_scheme", "quadrature_weights", "rk4_step", "rollout",
           "scheme_stable", "simulate"]
