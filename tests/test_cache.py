"""The persistent compilation cache (``enable_compilation_cache``): where it goes, how to turn it
off, that the user's own JAX setting wins, and that a second process reuses it with the same
numbers. Each case runs in a fresh process: JAX's cache is set once per process (the suite
itself runs with ``MINMAXPID_JAX_CACHE=off``, tests/conftest.py)."""

from __future__ import annotations

import json
import subprocess
import sys

from helpers import subprocess_env

SCRIPT = r"""
import json, os, sys
from minmaxpid._jax import enable_compilation_cache, jax, jnp
folder = enable_compilation_cache()
x = jnp.linspace(0.1, 1.0, 5)
value = jax.jit(lambda a: jnp.linalg.eigh(jnp.outer(a, a) + jnp.diag(jnp.sin(a)))[0].sum())(x)
print(json.dumps({"folder": folder, "value": float(value).hex(),
                  "config": jax.config.jax_compilation_cache_dir}))
"""


def _run(env: dict) -> dict:
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=subprocess_env(**env),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_a_second_process_reuses_the_cache_with_the_same_numbers(tmp_path):
    folder = tmp_path / "cache"
    first = _run({"MINMAXPID_JAX_CACHE": str(folder)})
    assert first["folder"] == first["config"] == str(folder)
    entries = sorted(p.name for p in folder.iterdir())
    assert entries, "the compiled program must be on disk"
    again = _run({"MINMAXPID_JAX_CACHE": str(folder)})
    assert again["value"] == first["value"]  # bit for bit
    assert sorted(p.name for p in folder.iterdir()) == entries  # loaded, nothing compiled anew


def test_off_and_the_users_own_setting(tmp_path):
    off = _run({"MINMAXPID_JAX_CACHE": "off"})
    assert off["folder"] is None and off["config"] is None
    own = tmp_path / "own"
    mine = _run({"MINMAXPID_JAX_CACHE": str(tmp_path / "ours"),
                 "JAX_COMPILATION_CACHE_DIR": str(own)})
    assert mine["folder"] == mine["config"] == str(own)
    assert not (tmp_path / "ours").exists()
    default = _run({"MINMAXPID_JAX_CACHE": "", "XDG_CACHE_HOME": str(tmp_path / "xdg")})
    assert default["folder"] == str(tmp_path / "xdg" / "minmaxpid" / "jax")
    assert any((tmp_path / "xdg" / "minmaxpid" / "jax").iterdir())
