"""Where a synthesis computes its robustness–performance curve: beside the bisection or after it.

    run = CurveRun(game, free, options, progress, info)
    run.start(smallest, share=1)    # in a pinned process of its own (.background) where it can
    curve = run.collect(smallest)   # once μ* is final (None: no curve; info says why)
    run.cancel()

The curve (:func:`.curve.robustness_curve`) needs only μ*'s point and the fault-free optimum, so
it can run while the bisection runs. The bisection's saddle point may still lower μ*
(``bisection._from_the_saddle``); the curve is then computed again from the new μ*, in this
process, so that it always starts from the μ* reported.

Measured on examples/paper.toml (N = 2000, the 2-core machine): the synthesis took 1218 s with
two workers against 1611 s with one, with the same results bit for bit (docs/decisions.md,
"The curve beside the bisection"); 867 s since the curve's wall solves stop where they leave
the branch (:data:`.curve.WATCH`) and their interior attempt where it is blocked by the wall.
"""

from __future__ import annotations

import numpy as np

from .._jax import jax
from .background import Background, BackgroundError, usable_cores
from .curve import Curve, robustness_curve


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

    def now(self, smallest) -> Curve | None:
        """The curve from μ*'s point, in this process; never fatal (like μ*)."""
        if not self._wanted(smallest):
            return None
        self.info.setdefault("curve_process", "this process")
        try:
            if self.progress is not None:
                self.progress({"event": "curve start", "points": self.options.curve_points})
            return robustness_curve(**self._kwargs(smallest), progress=self.progress)
        except Exception as exc:  # noqa: BLE001 — the curve is reported beside the bisection
            self.info["curve"] = {"error": f"{type(exc).__name__}: {exc}"}
            return None

    def start(self, smallest, share: int | None = None) -> bool:
        """Start the curve in a second process (pinned to ``share``, :class:`.Background`) when
        :func:`workers` allows it and the game pickles; else :meth:`collect` computes it here.
        Whether it started."""
        if not self._wanted(smallest):
            return False
        if workers(self.options) < 2:
            self.info["curve_process"] = "this process (one worker)"
            return False
        try:
            kwargs = self._kwargs(smallest)
        except Exception:  # noqa: BLE001 — now() reports it, in this process
            return False
        job = Background.start(robustness_curve, kwargs, self.progress, share)
        if isinstance(job, str):
            self.info["curve_process"] = f"this process: {job}"
            return False
        self._job, self._started = job, smallest
        self.info["curve_process"] = "a process of its own, beside the bisection's"
        if self.progress is not None:
            self.progress({"event": "curve start", "points": self.options.curve_points,
                           "background": True})
        return True

    def collect(self, smallest) -> Curve | None:
        """The curve from the final μ*: the second process's when it started from that μ*."""
        job, self._job = self._job, None
        if job is not None:
            if smallest is self._started:
                try:
                    return job.result()
                except BackgroundError as exc:
                    if not exc.setup:  # the curve itself raised there, as it would here
                        self.info["curve"] = {"error": str(exc)}
                        return None
                    self.info["curve_process"] = f"this process: the second one failed ({exc})"
            else:
                job.cancel()
                self.info["curve_process"] = "this process: the bisection's saddle point moved μ*"
        return self.now(smallest)

    def cancel(self) -> None:
        """Stop a curve still running (the synthesis raised before collecting it)."""
        job, self._job = self._job, None
        if job is not None:
            job.cancel()


__all__ = ["CurveRun"]
