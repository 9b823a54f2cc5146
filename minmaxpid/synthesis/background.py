"""A synthesis phase in a Python process of its own, pinned to its share of the cores.

    job = Background.start(function, kwargs, progress, share)  # a str: it cannot leave here
    job.result() -> what function(**kwargs, progress=...) returned (or raises BackgroundError)
    job.then(function, kwargs, progress)  # the next call, in the same process
    job.cancel()
    run_beside(function, kwargs, progress, share)  # start and wait; here where it cannot start

With two workers (:func:`.pipeline.synthesize`), the synthesis's phases run two at a time in
two such processes, each on half of the usable cores (one each on a 2-core machine): the μ*
search then the curve's lower chain in one, the bisection then the μ* check and the curve's
upper chain in the other (:meth:`Background.then`); the synthesis's process waits.

Why processes, and why pinned (measured on the 2-core machine, a jitted 4000-step scan of
36 × 36 solves, the time per call): alone, 0.125 s; two threads of one process, no faster than
one after the other; two processes side by side and free to use both cores, 0.63 s each (JAX
sizes its CPU thread pool to the cores it may use, and the two pools fight over them); one of
them pinned to a core, 0.20 and 0.30 s; both pinned, each to its own core, 0.113 s each. A
process must be pinned before JAX starts: pinned afterwards, its two-thread pool on one core
did not finish in ten minutes. So the caller's process, whose JAX is running, does not compute
while its children do.

Why ``subprocess`` and not ``multiprocessing``: multiprocessing's spawn and forkserver start
methods import the caller's ``__main__`` again in the child, which runs a user's script without
an ``if __name__ == "__main__"`` guard a second time; fork is unsafe once JAX has started its
threads. The child is ``python -m minmaxpid.synthesis._worker``: it reads one pickled call from
its stdin and writes length-prefixed pickled messages to its stdout (progress events, then the
result). The settings that decide the compiled code are this process's: the XLA flags (the
inherited environment), the persistent compilation cache folder, and this copy of minmaxpid
(first on the child's PYTHONPATH).
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
import threading
from typing import Callable

from .._jax import jax

HEADER = struct.Struct("<Q")  # the length of each pickled message


class BackgroundError(RuntimeError):
    """The background call could not run there (``setup``: True) or it raised (False)."""

    def __init__(self, message: str, setup: bool):
        super().__init__(message)
        self.setup = setup


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


SHARES = 2  # the usable cores are split in this many disjoint groups, one per child


def pinned_cores(share: int) -> list[int]:
    """The cores of share ``share`` (modulo SHARES): a contiguous, disjoint group of this
    process's usable cores, as the system numbers them (one core each on a 2-core machine;
    with fewer cores than shares, they are shared)."""
    try:
        cores = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = list(range(os.cpu_count() or 1))
    if len(cores) < SHARES:
        return [cores[share % len(cores)]]
    size = len(cores) // SHARES
    i = share % SHARES
    return cores[i * size:] if i == SHARES - 1 else cores[i * size:(i + 1) * size]


def write_message(stream, message) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(HEADER.pack(len(data)))
    stream.write(data)
    stream.flush()


def read_message(stream):
    """The next message, or None at the end of the stream."""
    head = stream.read(HEADER.size)
    if len(head) < HEADER.size:
        return None
    (size,) = HEADER.unpack(head)
    data = stream.read(size)
    if len(data) < size:
        return None
    return pickle.loads(data)


def _call(function: Callable, kwargs: dict) -> bytes | str:
    """The pickled call for the child, or why it cannot leave this process."""
    call = (function.__module__, function.__qualname__, kwargs,
            jax.config.jax_compilation_cache_dir or None)
    try:
        return pickle.dumps(call, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # noqa: BLE001 — any pickling failure means "run it here"
        return f"its arguments cannot be sent to another process ({type(exc).__name__}: {exc})"


class Background:
    """Calls running in a child process, one at a time; each call's progress events are relayed
    to its ``progress`` from a thread of this process (so ``progress`` must tolerate calls from
    two threads: :func:`locked` makes any callable do). :meth:`then` gives the same process its
    next call, which reuses what the earlier ones traced and compiled; a new process reloads
    the compiled programs from the persistent cache but traces them again (measured on the
    paper's robot, N = 2000: the curve's lower chain 408 s in the μ* search's process against
    427 s in a new one, the same points bit for bit)."""

    def __init__(self, process: subprocess.Popen):
        self._process = process
        self._progress = None
        self._outcome = None
        self._thread = None

    @classmethod
    def start(cls, function: Callable, kwargs: dict,
              progress: Callable[[dict], None] | None = None,
              share: int | None = None) -> "Background | str":
        """Start ``function(**kwargs, progress=...)`` in a child process.

        ``function`` must be importable by its module and name. ``share``: pin the child to
        those cores (:func:`pinned_cores`) before it starts JAX, so that JAX sizes its thread
        pool to them; None: not pinned. Returns the running job, or a
        sentence saying why the call cannot leave this process (its arguments do not pickle,
        e.g. a robot defined by a lambda; the child cannot be started)."""
        payload = _call(function, kwargs)
        if isinstance(payload, str):
            return payload
        # The child imports this copy of minmaxpid, wherever the interpreter would find another.
        root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
        try:
            pin = [] if share is None else ["--cores", ",".join(map(str, pinned_cores(share)))]
            process = subprocess.Popen([sys.executable, "-m", "minmaxpid.synthesis._worker", *pin],
                                       stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        except OSError as exc:
            return f"no second process could be started ({exc})"
        job = cls(process)
        why = job._send(payload, progress)
        return job if why is None else why

    def _send(self, payload: bytes, progress) -> str | None:
        try:
            self._process.stdin.write(HEADER.pack(len(payload)))
            self._process.stdin.write(payload)
            self._process.stdin.flush()
        except (OSError, ValueError) as exc:
            self.cancel()
            return f"the second process did not take its work ({exc})"
        self._progress, self._outcome = progress, None
        self._thread = threading.Thread(target=self._relay, name="minmaxpid-background",
                                        daemon=True)
        self._thread.start()
        return None

    def then(self, function: Callable, kwargs: dict,
             progress: Callable[[dict], None] | None = None) -> "Background | str":
        """The next call, in the same process, once :meth:`result` returned the last one's
        value: this job, or why the call cannot be made there (its arguments do not pickle; the
        process has ended or failed its last call)."""
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError("the process's last call has not ended")
        if self._process.poll() is not None:
            return "the process has ended"
        if self._outcome is None or self._outcome[0] == "setup":
            return "the process could not make its last call"
        payload = _call(function, kwargs)
        if isinstance(payload, str):
            return payload
        return self._send(payload, progress) or self

    def _relay(self) -> None:
        stream = self._process.stdout
        while True:
            try:
                message = read_message(stream)
            except Exception as exc:  # noqa: BLE001 — a truncated or foreign message
                self._outcome = ("setup", f"an unreadable message ({type(exc).__name__}: {exc})")
                break
            if message is None:
                break
            kind, body = message
            if kind == "progress":
                if self._progress is not None:
                    self._progress(body)
            else:
                self._outcome = (kind, body)
                break

    def result(self):
        """Wait for the current call; its return value. Raises :class:`BackgroundError`."""
        self._thread.join()
        if self._outcome is None:
            code = self._process.wait()
            raise BackgroundError(f"the second process ended (exit code {code}) without a result",
                                  setup=True)
        kind, body = self._outcome
        if kind == "result":
            return body
        raise BackgroundError(body, setup=(kind == "setup"))

    def cancel(self) -> None:
        """Stop the child (no further result is needed)."""
        if self._process.poll() is None:
            self._process.kill()
        self._process.wait()
        if self._thread is not None:
            self._thread.join()  # the killed child's stdout is at its end
        for stream in (self._process.stdin, self._process.stdout):
            try:
                stream.close()
            except (OSError, ValueError):
                pass


def run_beside(function: Callable, kwargs: dict, progress: Callable[[dict], None] | None,
               share: int | None = None, job: Background | None = None):
    """``function(**kwargs, progress=progress)`` in a child process, waiting for it: ``job``'s,
    whose last call has ended, where it takes the call, else a new one pinned to ``share``; in
    this process where it cannot run there (a setup failure). The child is stopped afterwards.
    A call that raised there raises :class:`BackgroundError` here."""
    child = None if job is None else job.then(function, kwargs, progress)
    if isinstance(child, str):  # that process cannot take it: a new one
        job.cancel()
        child = None
    job = Background.start(function, kwargs, progress, share) if child is None else child
    if not isinstance(job, str):
        try:
            return job.result()
        except BackgroundError as exc:
            if not exc.setup:
                raise
        finally:
            job.cancel()
    return function(**kwargs, progress=progress)


def locked(progress: Callable[[dict], None] | None) -> Callable[[dict], None] | None:
    """``progress`` behind a lock, for calls from this thread and the relay's."""
    if progress is None:
        return None
    lock = threading.Lock()

    def call(event: dict) -> None:
        with lock:
            progress(event)

    return call


__all__ = ["Background", "BackgroundError", "locked", "pinned_cores", "run_beside", "usable_cores"]
