"""Strong-Wolfe line search (N&W Algs. 3.5–3.6) against independent checks of the Wolfe conditions,
SciPy's line search as an oracle, and its handling of rejected steps."""

import math

import numpy as np
import pytest
import scipy.optimize

from minmaxpid.synthesis.linesearch import LineSearchResult, StepRejected, wolfe_search


def assert_strong_wolfe(phi, alpha, c1, c2):
    """Check eqs. (3.7a–b) of N&W directly from phi, independent of the search's own bookkeeping."""
    m0, dm0 = phi(0.0)
    m, dm = phi(alpha)
    assert alpha > 0.0
    assert m <= m0 + c1 * alpha * dm0, f"sufficient decrease fails at alpha={alpha}"
    assert abs(dm) <= c2 * abs(dm0), f"curvature fails at alpha={alpha}: |{dm}| > {c2}·|{dm0}|"


# Moré & Thuente (1994), "Line search algorithms with guaranteed sufficient decrease", Table 1–2
# functions (1) and (2), with their c1 (ftol), c2 (gtol) (for (2) the paper's c1 = c2 = 0.1 is lowered to
# 0.05, since c1 < c2 is required here); plus a quadratic with minimiser at 3.
def mt1(a):
    beta = 2.0
    return -a / (a * a + beta), (a * a - beta) / (a * a + beta) ** 2


def mt2(a):
    b = a + 0.004
    return b**5 - 2.0 * b**4, 5.0 * b**4 - 8.0 * b**3


def quad(a):
    return 0.5 * (a - 3.0) ** 2, a - 3.0


SMOOTH = [(mt1, 1e-3, 0.1), (mt2, 0.05, 0.1), (quad, 1e-4, 0.9), (quad, 1e-4, 0.1), (mt1, 1e-4, 0.9)]


@pytest.mark.parametrize("phi, c1, c2", SMOOTH)
@pytest.mark.parametrize("alpha0", [1e-3, 1e-1, 1.0, 10.0, 1e3])
def test_smooth_functions_satisfy_strong_wolfe(phi, c1, c2, alpha0):
    m0, dm0 = phi(0.0)
    res = wolfe_search(phi, m0, dm0, alpha0=alpha0, c1=c1, c2=c2)
    assert isinstance(res, LineSearchResult)
    assert res.status == "wolfe", res.reason
    assert_strong_wolfe(phi, res.alpha, c1, c2)
    assert (res.value, res.slope) == phi(res.alpha)
    assert 1 <= res.evaluations <= 30
    assert res.rejections == ()


def rosen_phi(x, p):
    return lambda a: (scipy.optimize.rosen(x + a * p), float(scipy.optimize.rosen_der(x + a * p) @ p))


@pytest.mark.parametrize("x0", [[-1.2, 1.0], [0.0, 0.0], [2.0, 2.0, 2.0], [-0.5, 1.5, 0.3, 2.0]])
@pytest.mark.parametrize("c2", [0.9, 0.1])
def test_rosenbrock_steepest_descent_matches_scipy(x0, c2):
    # SciPy's line_search (MINPACK dcsrch, strong Wolfe) is the oracle: both must satisfy strong Wolfe.
    x = np.asarray(x0, dtype=float)
    p = -scipy.optimize.rosen_der(x)
    phi = rosen_phi(x, p)
    m0, dm0 = phi(0.0)
    ref = scipy.optimize.line_search(scipy.optimize.rosen, scipy.optimize.rosen_der, x, p, c1=1e-4, c2=c2)
    assert ref[0] is not None
    assert_strong_wolfe(phi, ref[0], 1e-4, c2)
    res = wolfe_search(phi, m0, dm0, c1=1e-4, c2=c2)
    assert res.status == "wolfe", res.reason
    assert_strong_wolfe(phi, res.alpha, 1e-4, c2)


def rejecting(phi, limit):
    """phi, but any alpha > limit is inadmissible (like a gain turning negative)."""
    def merit(a):
        if a > limit:
            raise StepRejected(f"K_P[2] would be {limit - a:.3g}")
        return phi(a)
    return merit


def test_rejected_steps_are_shortened_and_recorded():
    merit = rejecting(mt1, 0.3)  # mt1's minimiser is sqrt(2), far beyond the admissible 0.3
    m0, dm0 = mt1(0.0)
    res = wolfe_search(merit, m0, dm0, alpha0=1.0)
    assert res.status in ("wolfe", "armijo"), res.reason
    assert 0.0 < res.alpha <= 0.3
    assert res.value <= m0 + 1e-4 * res.alpha * dm0
    assert res.rejections and all("K_P[2] would be" in r for r in res.rejections)
    assert res.rejections[0].startswith("alpha=1:")
    assert "alpha=1 rejected: K_P[2] would be" in res.reason and "shortened to 0.5" in res.reason
    # No trial above the first rejection once it is known: the later rejections lie below alpha=1.
    tried = [float(r.split(":")[0].removeprefix("alpha=")) for r in res.rejections]
    assert tried == sorted(tried, reverse=True)


def test_rejection_during_expansion_caps_growth():
    # Starting small, the search expands (×2) toward sqrt(2); once 0.32 is rejected no later trial may
    # reach it again (the rejected α bounds the admissible interval).
    tried = []
    def merit(a):
        tried.append(a)
        return rejecting(mt1, 0.3)(a)
    m0, dm0 = mt1(0.0)
    res = wolfe_search(merit, m0, dm0, alpha0=0.01, c2=0.9)
    assert res.status in ("wolfe", "armijo"), res.reason
    assert 0.0 < res.alpha <= 0.3
    assert res.rejections == ("alpha=0.32: K_P[2] would be -0.02",)
    after = tried[tried.index(0.32) + 1:]
    assert after and max(after) < 0.32
    if res.status == "wolfe":
        assert_strong_wolfe(mt1, res.alpha, 1e-4, 0.9)


def test_non_finite_merit_counts_as_rejection():
    def merit(a):
        return (math.nan, math.nan) if a > 2.0 else quad(a)
    m0, dm0 = quad(0.0)
    res = wolfe_search(merit, m0, dm0, alpha0=8.0, c2=0.9)
    assert res.status == "wolfe", res.reason
    assert res.alpha <= 2.0
    assert res.rejections[0] == "alpha=8: merit not finite"


def test_all_rejected_fails_with_reason():
    def merit(a):
        raise StepRejected("discrete loop unstable")
    res = wolfe_search(merit, 1.0, -1.0, max_evaluations=7)
    assert res.status == "failed"
    assert (res.alpha, res.value, res.slope) == (0.0, 1.0, -1.0)
    assert res.evaluations == 7 and len(res.rejections) == 7
    assert "all 7 trial steps rejected" in res.reason
    assert "discrete loop unstable" in res.reason


def test_no_decrease_fails():
    # The slope at 0 claims descent but the function only rises: no α can satisfy sufficient decrease.
    res = wolfe_search(lambda a: (1.0 + a, 1.0), 1.0, -1.0, max_evaluations=10)
    assert res.status == "failed"
    assert res.alpha == 0.0 and res.rejections == ()
    assert "no sufficient decrease" in res.reason


def test_evaluations_exhausted_returns_best_armijo():
    # mt1 from alpha0=1e-3 needs ~11 doublings; with 4 evaluations only Armijo points exist.
    m0, dm0 = mt1(0.0)
    res = wolfe_search(mt1, m0, dm0, alpha0=1e-3, c2=0.1, max_evaluations=4)
    assert res.status == "armijo"
    assert res.alpha == pytest.approx(8e-3) and res.evaluations == 4
    assert "evaluations exhausted" in res.reason


def test_alpha_max_caps_trials():
    m0, dm0 = mt1(0.0)
    tried = []
    def merit(a):
        tried.append(a)
        return mt1(a)
    res = wolfe_search(merit, m0, dm0, alpha0=0.1, alpha_max=0.5, c2=0.1)
    assert max(tried) <= 0.5
    assert res.status == "armijo" and res.alpha == 0.5
    assert "alpha_max" in res.reason


def test_newton_step_on_quadratic_is_one_evaluation():
    rng = np.random.default_rng(0)
    B = rng.standard_normal((4, 4))
    A = B @ B.T + 4.0 * np.eye(4)
    b = rng.standard_normal(4)
    x = rng.standard_normal(4)
    g = A @ x - b
    p = -np.linalg.solve(A, g)  # Newton direction: exact minimiser at alpha = 1
    f = lambda y: 0.5 * y @ A @ y - b @ y
    phi = lambda a: (f(x + a * p), float((A @ (x + a * p) - b) @ p))
    res = wolfe_search(phi, f(x), float(g @ p))
    assert res.status == "wolfe"
    assert res.alpha == 1.0 and res.evaluations == 1
    assert abs(res.slope) < 1e-10


@pytest.mark.parametrize("kwargs, match", [
    (dict(m0=1.0, dm0=0.5), "dm0"),
    (dict(m0=1.0, dm0=0.0), "dm0"),
    (dict(m0=1.0, dm0=math.nan), "dm0"),
    (dict(m0=math.inf, dm0=-1.0), "m0"),
    (dict(m0=1.0, dm0=-1.0, c1=0.0), "c1"),
    (dict(m0=1.0, dm0=-1.0, c1=1.0), "c1"),
    (dict(m0=1.0, dm0=-1.0, c1=0.5, c2=0.4), "c2"),
    (dict(m0=1.0, dm0=-1.0, c2=1.0), "c2"),
    (dict(m0=1.0, dm0=-1.0, alpha0=0.0), "alpha0"),
    (dict(m0=1.0, dm0=-1.0, alpha0=-1.0), "alpha0"),
    (dict(m0=1.0, dm0=-1.0, alpha_max=0.0), "alpha_max"),
    (dict(m0=1.0, dm0=-1.0, shrink=1.0), "shrink"),
    (dict(m0=1.0, dm0=-1.0, max_evaluations=0), "max_evaluations"),
])
def test_bad_inputs_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        wolfe_search(quad, **kwargs)


def test_result_is_frozen():
    res = wolfe_search(quad, *quad(0.0))
    with pytest.raises(AttributeError):
        res.alpha = 2.0
