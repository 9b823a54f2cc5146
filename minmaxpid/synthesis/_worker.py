"""The child process of :mod:`.background`: ``python -m minmaxpid.synthesis._worker``.

``--cores C,D,…`` pins it to those cores first. Reads one pickled call (module, function name,
keyword arguments, compilation cache folder) from stdin, runs it with a ``progress`` that sends each event back, and writes the outcome:
("result", value), ("raised", "Type: message") when the function raised, ("setup", ...) when
the call could not be made here (an argument that does not unpickle in a fresh process).
Nothing else may reach stdout: it carries the messages; print() goes to stderr.
"""

from __future__ import annotations

import importlib
import pickle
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
    from minmaxpid.synthesis.background import write_message  # after the redirection
    try:
        module, name, kwargs, cache = pickle.loads(sys.stdin.buffer.read())
        from minmaxpid._jax import enable_compilation_cache
        if cache:
            enable_compilation_cache(cache)
        function = importlib.import_module(module)
        for part in name.split("."):
            function = getattr(function, part)
    except Exception as exc:  # noqa: BLE001 — reported to the parent, which runs it itself
        write_message(out, ("setup", f"{type(exc).__name__}: {exc}"))
        return 0
    try:
        value = function(**kwargs, progress=lambda event: write_message(out, ("progress", event)))
    except Exception as exc:  # noqa: BLE001 — the parent reports it as the phase's error
        write_message(out, ("raised", f"{type(exc).__name__}: {exc}"))
        return 0
    try:
        write_message(out, ("result", value))
    except Exception as exc:  # noqa: BLE001 — a value that does not pickle: the parent runs it
        write_message(out, ("setup", f"the result cannot be sent back ({type(exc).__name__}: {exc})"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
