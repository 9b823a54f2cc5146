"""Live progress of a synthesis on stderr: one plain line per event (a leaf of the CLI).

The events are those :func:`minmaxpid.synthesize` reports (μ trials, Newton iterations,
threshold-descent evaluations) and those of :func:`minmaxpid.evaluation.evaluate.evaluate`
(one per simulated batch).
"""

from __future__ import annotations

import math
import sys
import time

PROG = "minmaxpid"


class ProgressPrinter:
    """Turns :func:`synthesize`'s progress events into one stderr line each (plain text, so a
    log file reads like the terminal): elapsed time, μ trial with its kind and bracket, Newton
    iteration with J, ‖∇J‖∞, step length and direction."""

    def __init__(self, tag: str = ""):
        self.t0 = time.perf_counter()
        self.tag = f"[{tag}] " if tag else ""

    def say(self, message: str) -> None:
        print(f"{PROG}: {self.tag}{time.perf_counter() - self.t0:7.1f} s  {message}",
              file=sys.stderr, flush=True)

    def __call__(self, event: dict) -> None:
        if event.get("event") == "trial":
            lo, hi = event["bracket"]
            hi_text = "∞" if not math.isfinite(hi) else f"{hi:.6g}"
            self.say(f"μ trial {event['step'] + 1} ({event['kind']}): μ = {event['mu']:.6g}, "
                     f"bracket [{lo:.6g}, {hi_text}]")
        elif event.get("event") == "trial result":
            verdict = "feasible" if event["feasible"] else (
                "no saddle point from the blended start, restarting" if event.get("kind") == "blend"
                else "infeasible")
            self.say(f"μ trial {event['step'] + 1}: {verdict} ({event['status']}, "
                     f"{event['iterations']} Newton iterations, {event['seconds']:.1f} s)")
        elif event.get("event") == "trial skipped":
            self.say(f"μ trial {event['step'] + 1}: μ = {event['mu']:.6g} infeasible without a "
                     f"solve: {event['reason']}")
        elif event.get("event") == "newton":
            self.say(f"  Newton {event['iteration']:2d} at μ = {event['mu']:.6g}: J = "
                     f"{event['J']:.8g}, ‖∇J‖∞ = {event['grad_inf']:.3e}, α = "
                     f"{event['alpha']:.3g} ({event['direction']})")
        elif event.get("event") == "descent step":
            mu_c = event["mu_c"]
            self.say(f"  descent evaluation {event['evaluation']:3d}: μ_c = "
                     + (f"{mu_c:.6g}" if mu_c is not None else "refused (unstable loop)"))
        elif event.get("event") == "smallest mu":
            grid = f", on a coarse grid of N = {event['N']} steps" if event.get("coarse") else ""
            self.say(f"smallest certifiable μ: min over the gains of μ_c(k) at the maximiser "
                     f"(up to {event['iterations']} L-BFGS-B iterations{grid})")
        elif event.get("event") == "mu_c":
            mu_c = event["mu_c"]
            self.say(f"  μ_c evaluation {event['evaluation']:3d}: "
                     + (f"μ_c = {mu_c:.8g}" if mu_c is not None else f"refused ({event['status']})"))
        elif event.get("event") == "smallest mu found":
            mu = event["mu"]
            self.say(f"μ* = {mu:.8g} (γ* = {math.sqrt(mu):.6g}; {event['status']}, "
                     f"{event['evaluations']} μ_c evaluations)" if math.isfinite(mu)
                     else f"μ* not found ({event['status']})")
        elif event.get("event") == "refine mu":
            self.say(f"μ* = {event['mu']:.8g} on the coarse grid; carried to N = {event['N']}: "
                     "the coarse minimiser's μ_c there, then quasi-Newton steps")
        elif event.get("event") == "curve start":
            self.say(f"robustness–performance curve: constrained saddle points from just above "
                     f"μ* (at least {event['points']} points)"
                     + (", beside the bisection"
                        if event.get("background") else ""))
        elif event.get("event") == "fault-free optimum":
            self.say("the fault-free optimum min over the gains of J(φ = 0) (the curve's end, "
                     "and a start for μ*)")
        elif event.get("event") == "curve":
            active = ", ".join(event["active"]) or "none active"
            what = "refined point" if event.get("refine") else "curve point"
            self.say(f"  {what} at μ = {event['mu']:.6g}: J* = {event['J']:.8g} "
                     f"({event['status']}; {active})")
        elif event.get("event") == "selected":
            mu = "none" if event["mu"] is None else f"μ = {event['mu']:.6g}"
            how = ("the named μ" if event["rule"] == "mu" else
                   "the least bound J* + μE" + ("" if event["bound"] is None
                                                else f" = {event['bound']:.6g}"))
            self.say(f"tuned point ({how}): {mu}, {event['status']}; no bisection")
        elif event.get("event") == "evaluation":
            self.say(f"simulated {event['done']}/{event['total']} systems "
                     f"(class {event['class']})")
        elif event.get("event") == "descent":
            start = ("gains moved inside the pole constraints" if event.get("moved")
                     else "initial gains")
            coarse = event.get("coarse")
            grid = f" on a coarse grid of N = {event['N']} steps" if coarse else ""
            self.say(f"descending the concavity threshold over the gains{grid} from the {start}' "
                     f"μ_c = {event['mu_c0']:.6g}" + (" (on the problem's grid)" if coarse else ""))
        else:  # an event this printer does not know yet: its scalar fields
            fields = ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}"
                               for k, v in event.items() if k != "event"
                               and isinstance(v, (int, float, str)))
            self.say(f"{event.get('event', 'progress')}: {fields}")
