"""Import JAX with float64 enabled.

Every module of the numeric core imports ``jax`` through this one, so that float64 is on
before the first array is made (the project's standard: float64 everywhere in the core).
"""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402  (must follow the x64 switch)

__all__ = ["jax", "jnp"]
