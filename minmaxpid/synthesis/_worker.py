"""The child process of :mod:`.background`: ``python -m minmaxpid.synthesis._worker``.

``--cores C,D,…`` pins it to those cores first. Reads pickled calls (module, function name,
keyword arguments, compilation cache folder), length-prefixed, from stdin, one after the other
until stdin closes; runs each with a ``progress`` that sends each event back, and writes its
outcome: ("result", value), ("raised", "Type: message") when the function raised, ("setup", ...)
when the call could not be made here (an argument that does not unpickle in a fresh process).
Later calls reuse what the earlier ones traced and compiled (the point of a second call here
rather than in a new process). Nothing else may reach stdout: it carries the messages; print()
goes to stderr.
"""

from __future__ import annotations

import importlib
import sys


def main(argv: list[str]) -> int:
    if argv[:1] == ["--cores"]:  # before JAX starts: its thread pool is sized to the affinity
        import os
        try:
            os.sched_setaffinity(0, {int(c) for c in argv[1].split(",")})
        except (AttributeError, OSError):  # no affinity on this system: run unpinned
            pass
    out = sys.stdout.buffer
    sys.stdout = sys.stderr
    from minmaxpid.synthesis.background import read_message, write_message  # after that
    while True:
        try:
            call = read_message(sys.stdin.buffer)
        except Exception as exc:  # noqa: BLE001 — a call that does not unpickle here
            write_message(out, ("setup", f"{type(exc).__name__}: {exc}"))
            return 0
        if call is None:  # stdin closed: no more calls
            return 0
        _run(out, call, write_message)


def _run(out, call, write_message) -> None:
    """One call and its outcome message."""
    try:
        module, name, kwargs, cache = call
        from minmaxpid._jax import enable_compilation_cache
        if cache:  # once set, later calls keep it (enable_compilation_cache returns it)
            enable_compilation_cache(cache)
        function = importlib.import_module(module)
        for part in name.split("."):
            function = getattr(function, part)
    except Exception as exc:  # noqa: BLE001 — reported to the parent, which runs it itself
        write_message(out, ("setup", f"{type(exc).__name__}: {exc}"))
        return
    try:
        value = function(**kwargs, progress=lambda event: write_message(out, ("progress", event)))
    except Exception as exc:  # noqa: BLE001 — the parent reports it as the phase's error
        write_message(out, ("raised", f"{type(exc).__name__}: {exc}"))
        return
    try:
        write_message(out, ("result", value))
    except Exception as exc:  # noqa: BLE001 — a value that does not pickle: the parent runs it
        write_message(out, ("setup", f"the result cannot be sent back ({type(exc).__name__}: {exc})"))

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
