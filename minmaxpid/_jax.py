"""Import JAX with float64 enabled; the persistent compilation cache.

Every module of the numeric core imports ``jax`` through this one, so that float64 is on
before the first array is made (the project's standard: float64 everywhere in the core).
"""

import os

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402  (must follow the x64 switch)

__all__ = ["CACHE_ENV", "enable_compilation_cache", "jax", "jnp"]

CACHE_ENV = "MINMAXPID_JAX_CACHE"  # a folder, or "off"
_OFF = ("off", "0", "no", "false", "none")


def _default_cache_dir() -> str:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "minmaxpid", "jax")


def enable_compilation_cache(path: "str | os.PathLike | None" = None) -> "str | None":
    """Keep JAX's compiled programs on disk, so that a later process reuses them.

    A synthesis compiles dozens of programs (the sweeps, the derivatives, the threshold); a
    second process that finds them on disk skips XLA's compilation, though not the tracing
    that finds out which program to load (the README's one-joint pendulum: 61 s cold, 43 s
    from the cache, the same μ* and J* to the last bit). The command line calls this at
    start-up; from Python, call it once before the first synthesis.

    Args:
        path: the folder; default ``$MINMAXPID_JAX_CACHE``, else
            ``$XDG_CACHE_HOME/minmaxpid/jax`` (``~/.cache/minmaxpid/jax``).
    Returns:
        The folder in use, or None when the cache is off: ``MINMAXPID_JAX_CACHE=off``, or the
        folder cannot be created. A cache the user set for JAX itself
        (``JAX_COMPILATION_CACHE_DIR``, ``jax.config``) is kept and returned.
    """
    own = jax.config.jax_compilation_cache_dir
    if own:
        return own
    setting = os.environ.get(CACHE_ENV, "").strip()
    if path is None and setting.lower() in _OFF:
        return None
    folder = os.fspath(path) if path is not None else (setting or _default_cache_dir())
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None  # a read-only home, say: compile as before
    jax.config.update("jax_compilation_cache_dir", folder)
    # Every program, not only those that took over a second: a synthesis compiles many small
    # ones (the whole cache of one is about 1 MB).
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return folder
