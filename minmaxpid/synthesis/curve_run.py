"""Where a synthesis computes its robustness–performance curve: beside the bisection or after it.

    run = CurveRun(game, free, options, progress, info)
    run.start(smallest, share=1)    # its lower chain in a pinned process of its own (.background)
    upper_part(run.upper(), best)   # its upper chain, where the bisection ran, after it
    curve = run.collect(smallest, best, upper)  # once μ* is final (None: no curve; info says why)
    run.cancel()

The curve (:func:`.curve.robustness_curve`) is two chains of constrained saddle points. The
lower one, from just above μ* to below :data:`.curve.SPLIT`·μ*, on and near the concavity wall,
needs only μ*'s point and the fault-free optimum, so it starts as soon as μ* is known, while
the bisection runs. The upper one starts from the bisection's saddle point (its gains, w = 0),
so it runs after the bisection, in the bisection's place (:func:`.pipeline._after_bisection`),
while the lower chain is still running; without that start it continues the lower chain. The
bisection's saddle point may still lower μ* (``pipeline._from_the_saddle``); the curve is then
computed again from the new μ*, in this process, so that it always starts from the μ*
reported. One worker computes the same two chains one after the other, so the results do not
depend on the number of workers.

Measured on examples/paper.toml (N = 2000, the 2-core machine): the synthesis took 1218 s with
two workers against 1611 s with one, with the same results bit for bit (docs/decisions.md,
"The curve beside the bisection"); 880 s since the curve's wall solves stop where they leave
the branch (:data:`.curve.WATCH`) and their interior attempt where it is blocked by the wall;
721 s with the μ* search beside the bisection and the curve in these two chains.
"""

from __future__ import annotations

import numpy as np

from .._jax import jax
from .background import Background, BackgroundError, usable_cores
from .curve import FACTORS, SPLIT, Curve, CurvePart, curve_part, joined, upper_grid


def upper_start(game, best, mu_first: float):
    """The start of the curve's upper chain, whose first μ is ``mu_first``: the bisection's
    gains ``best.k`` with w = 0, where its μ_u lies below mu_first (they have a concave maximum
    at μ_u, so from there up); else None."""
    if best is None or not best.mu < mu_first:
        return None
    return tuple(np.asarray(a) for a in game.zero_point(np.asarray(best.k)))


def upper_part(kwargs: dict, best, progress=None) -> CurvePart | str | None:
    """The curve's chain from SPLIT·μ* on, from the bisection's saddle point ``best``
    (:func:`upper_start`; kwargs: :meth:`CurveRun.upper`); None without that start; the error
    in words where the chain raised."""
    grid = upper_grid(kwargs["mu_star"], kwargs["extra"])
    start = None if not grid else upper_start(kwargs["game"], best, grid[0])
    if start is None:
        return None
    try:
        return curve_part(**kwargs, upper_start=start, progress=progress)
    except Exception as exc:  # noqa: BLE001 — reported as the curve's error, not the bisection's
        return f"{type(exc).__name__}: {exc}"


def workers(options) -> int:
    """options.workers, or automatically 2 where two cores are usable and JAX keeps compiled
    programs on disk (the command line turns that on): a new process loads them from there in
    seconds, while without it each compiles its own (minutes at N = 2000)."""
    if options.workers is not None:
        return options.workers
    return 2 if usable_cores() >= 2 and cache_on() else 1


def cache_on() -> bool:
    """Whether JAX keeps compiled programs on disk (``minmaxpid.enable_compilation_cache``)."""
    return bool(jax.config.jax_compilation_cache_dir)


class CurveRun:
    """The curve of one synthesis. ``info`` (the synthesis's ``initial`` record) gets
    ``curve`` ({"fault_free"} or {"error"}) and ``curve_process`` (where it ran, in words)."""

    def __init__(self, game, free, options, progress, info: dict):
        self.game, self.free, self.options, self.progress, self.info = (game, free, options,
                                                                       progress, info)
        self._job: Background | None = None
        self._started = None

    def _wanted(self, smallest) -> bool:
        return (self.options.curve_points > 0 and smallest is not None
                and smallest.threshold is not None)

    def _kwargs(self, smallest) -> dict:
        if self.free is None:
            raise ValueError(f"no fault-free optimum: {self.info.get('fault_free')}")
        self.info["curve"] = {"fault_free": self.info["fault_free"]}
        th, mu = smallest.threshold, self.options.mu
        named = () if mu is None or not mu > smallest.mu else (mu,)
        return dict(game=self.game, start=(np.asarray(th.k), np.asarray(th.delta),
                                           np.asarray(th.phi)),
                    mu_star=smallest.mu, J_free=self.free.J, points=self.options.curve_points,
                    options=self.options.newton, extra=named)

    def now(self, smallest, best=None, lower: CurvePart | None = None) -> Curve | None:
        """The curve from μ*'s point, in this process (but for ``lower``, its lower chain
        computed elsewhere); the chain from :data:`.curve.SPLIT`·μ* on starts from the
        bisection's saddle point ``best`` (:func:`upper_part`). Never fatal (like μ*)."""
        if not self._wanted(smallest):
            return None
        self.info.setdefault("curve_process", "this process")
        try:
            kwargs = self._kwargs(smallest)
            if lower is None:
                if self.progress is not None:
                    self.progress({"event": "curve start", "points": self.options.curve_points})
                lower = curve_part(**kwargs, progress=self.progress)
            return self._joined(kwargs, lower, best, None)
        except Exception as exc:  # noqa: BLE001 — the curve is reported beside the bisection
            self.info["curve"] = {"error": f"{type(exc).__name__}: {exc}"}
            return None

    def _joined(self, kwargs: dict, lower: CurvePart, best, upper) -> Curve | None:
        if lower.reason is None and upper is None:
            upper = upper_part(kwargs, best, self.progress)
            if upper is None:  # no start from the bisection: the lower chain goes on
                upper = curve_part(**kwargs, lower=lower, progress=self.progress)
        if isinstance(upper, str):
            self.info["curve"] = {"error": upper}
            return None
        return joined(kwargs["mu_star"], kwargs["J_free"], len(FACTORS), lower, upper)

    def start(self, smallest, share: int | None = None, worker: Background | None = None) -> bool:
        """Start the curve's lower chain in a second process when :func:`workers` allows it
        and the game pickles: ``worker``, a process whose last call has ended (it then belongs
        to this run, which stops it when done), else a new one pinned to ``share``
        (:class:`.Background`); else :meth:`collect` computes it here. Whether it started."""
        job = None
        try:
            if not self._wanted(smallest):
                return False
            if workers(self.options) < 2:
                self.info["curve_process"] = "this process (one worker)"
                return False
            try:
                kwargs = self._kwargs(smallest)
            except Exception:  # noqa: BLE001 — now() reports it, in this process
                return False
            job = worker.then(curve_part, kwargs, self.progress) if worker is not None else None
            if not isinstance(job, Background):
                job = Background.start(curve_part, kwargs, self.progress, share)
            if isinstance(job, str):
                self.info["curve_process"] = f"this process: {job}"
                return False
        finally:
            if worker is not None and job is not worker:
                worker.cancel()
        self._job, self._started = job, smallest
        where = "the μ* search's process" if job is worker else "a process of its own"
        self.info["curve_process"] = (f"{where}, beside the bisection's (the points below "
                                      f"{SPLIT:g} μ*), then the bisection's (the others)")
        if self.progress is not None:
            self.progress({"event": "curve start", "points": self.options.curve_points,
                           "background": True})
        return True

    def upper(self) -> dict | None:
        """What the bisection's process needs to compute the upper chain after the bisection
        (:func:`upper_part`), once :meth:`start` started the lower one; else None."""
        return None if self._job is None else self._kwargs(self._started)

    def collect(self, smallest, best=None, upper=None) -> Curve | None:
        """The curve from the final μ*: the second process's lower chain when it started from
        that μ*, and ``upper`` (:func:`upper_part` in the bisection's process: a CurvePart, an
        error, or None where it did not run) with it; ``best``: the bisection's saddle point."""
        job, self._job = self._job, None
        if job is not None:
            if smallest is self._started:
                try:
                    lower = job.result()
                except BackgroundError as exc:
                    lower = exc
                finally:
                    job.cancel()  # its process's work is done
                if not isinstance(lower, BackgroundError):
                    try:
                        return self._joined(self._kwargs(smallest), lower, best, upper)
                    except Exception as exc:  # noqa: BLE001 — as in now()
                        self.info["curve"] = {"error": f"{type(exc).__name__}: {exc}"}
                        return None
                if not lower.setup:  # the curve itself raised there, as it would here
                    self.info["curve"] = {"error": str(lower)}
                    return None
                self.info["curve_process"] = f"this process: the second one failed ({lower})"
            else:
                job.cancel()
                self.info["curve_process"] = "this process: the bisection's saddle point moved μ*"
        return self.now(smallest, best)

    def cancel(self) -> None:
        """Stop a curve still running (the synthesis raised before collecting it)."""
        job, self._job = self._job, None
        if job is not None:
            job.cancel()


__all__ = ["CurveRun"]
