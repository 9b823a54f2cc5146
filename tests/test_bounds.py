"""Gains held at their bounds (minmaxpid.synthesis.bounds): named K_P1..K_In, the nearer bound,
its value, the words; the status line; and Synthesis.at_bounds on a synthetic result."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from minmaxpid.synthesis import Synthesis
from minmaxpid.synthesis.bounds import factor_text, gain_names, gains_at_bounds, status_line

K0 = np.array([120.0, 100.0, 50.0, 110.0, 50.0, 30.0, 50.0, 50.0, 20.0])  # eq. (98), n = 3


def test_gain_names():
    assert gain_names(3) == ["K_P1", "K_P2", "K_P3", "K_D1", "K_D2", "K_D3",
                             "K_I1", "K_I2", "K_I3"]
    assert gain_names(1) == ["K_P1", "K_D1", "K_I1"]


def test_lower_and_upper_bounds():
    k = K0.copy()
    k[6] = 1e-3 * K0[6]   # K_I1 at the floor
    k[4] = 1e3 * K0[4]    # K_D2 at the ceiling
    found = gains_at_bounds(k, K0, [6, 4])
    assert [b["gain"] for b in found] == ["K_D2", "K_I1"]  # index order
    d2, i1 = found
    assert (d2["bound"], d2["limit"], d2["factor"], d2["value"]) == ("upper", 5e4, 1e3, k[4])
    assert (i1["bound"], i1["limit"], i1["factor"]) == ("lower", pytest.approx(0.05), 1e-3)
    assert i1["meaning"] == "integral action removed"
    assert d2["meaning"] == "the bound, not the game, sets this gain"
    # Other bounds (NewtonOptions gain_floor / gain_ceiling) give other limits.
    (b,) = gains_at_bounds(np.where(np.arange(9) == 0, 0.01 * K0, K0), K0, [0], 0.01, 100.0)
    assert (b["gain"], b["bound"], b["limit"]) == ("K_P1", "lower", pytest.approx(1.2))
    assert b["meaning"] == "proportional action removed"


def test_status_line():
    k = K0.copy()
    k[6] = 1e-3 * K0[6]
    assert status_line("converged", gains_at_bounds(k, K0, [6])) == \
        "converged — K_I1 at its lower bound (1e-3 × initial: integral action removed)"
    assert status_line("converged", []) == "converged"
    k[0] = 1e3 * K0[0]
    assert status_line("not a minimum in k", gains_at_bounds(k, K0, [0, 6])) == (
        "not a minimum in k — K_P1 at its upper bound (1e3 × initial: the bound, not the game, "
        "sets this gain); K_I1 at its lower bound (1e-3 × initial: integral action removed)")
    assert (factor_text(1e-3), factor_text(1e3), factor_text(0.05)) == ("1e-3", "1e3", "0.05")


def test_bad_input():
    with pytest.raises(ValueError, match=r"k and k0 must both be \[3n\]"):
        gains_at_bounds(K0[:8], K0[:8], [])
    with pytest.raises(ValueError, match="active bound index 9 is outside k"):
        gains_at_bounds(K0, K0, [9])


def test_synthesis_reports_its_gains_at_bounds():
    """A synthetic Synthesis: its saddle's active_bounds and gain_bounds become at_bounds."""
    k = K0.copy()
    k[8] = 1e-3 * K0[8]
    saddle = SimpleNamespace(k=k, checks={"active_bounds": [8], "gain_bounds": [1e-3, 1e3]})
    game = SimpleNamespace(problem=SimpleNamespace(k0=K0))
    result = Synthesis("converged", "closed", "robust", game, 2.0, 2.0 ** 0.5, 1.9, saddle, (),
                       {}, 0.0)
    assert [b["gain"] for b in result.at_bounds] == ["K_I3"]
    assert result.status_line == \
        "converged — K_I3 at its lower bound (1e-3 × initial: integral action removed)"
    # A result saved before gain_bounds was recorded: NewtonOptions' defaults.
    old = dataclasses.replace(result, saddle=SimpleNamespace(k=k, checks={"active_bounds": [8]}))
    assert old.at_bounds == result.at_bounds
    free = dataclasses.replace(result, saddle=SimpleNamespace(k=K0, checks={"active_bounds": []}))
    assert free.at_bounds == [] and free.status_line == "converged"
    none = dataclasses.replace(result, saddle=None, status="no feasible mu")
    assert none.at_bounds == [] and none.status_line == "no feasible mu"
