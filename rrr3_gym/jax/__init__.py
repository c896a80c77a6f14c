"""``rrr3_gym.jax``: the JAX backend (the ``[jax]`` extra), pure JAX functions of the same
model as the numba env, in float64.

Importing this package turns on JAX's 64-bit mode (``jax.config.update("jax_enable_x64",
True)``): the model is float64 throughout, as the numba kernels, so that a rollout equals
the numba env's to round-off. Turn it off afterwards and :func:`make` refuses
(:class:`X64DisabledError`).

It also gives JAX back ``jax.device_put_replicated`` where JAX has none (the pinned
``jax==0.10`` removed it; the pinned ``brax==0.14.2``'s trainers call it at their start):
:func:`rrr3_gym.jax._compat.restore_device_put_replicated`, which adds only a missing name,
so ``brax.training``'s PPO and APG run this package's envs without a step of the user's.

And, before JAX starts a backend, it adds ``--xla_cpu_use_fusion_emitters=false`` to
``XLA_FLAGS`` (unless ``XLA_FLAGS`` names that flag already): XLA's newer CPU fusion
emitters run this model's scalar arithmetic 10-100x slower
(:func:`rrr3_gym.jax._compat.use_classic_cpu_fusion`). Import this package before the
first JAX computation, or set the flag yourself.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

from rrr3_gym.errors import RRR3Error  # noqa: E402
from rrr3_gym.jax._compat import (  # noqa: E402
    restore_device_put_replicated,
    use_classic_cpu_fusion,
)

use_classic_cpu_fusion()
restore_device_put_replicated()

__all__ = ["make", "X64DisabledError", "NotSupportedError"]


class X64DisabledError(RRR3Error, RuntimeError):
    """:func:`make` with JAX's 64-bit mode turned off (the model is float64)."""


class NotSupportedError(RRR3Error, NotImplementedError):
    """A configuration the JAX backend does not run (yet): a controller object, a law without a JAX port, a random choice it cannot draw with ``jax.random``."""


def make(env_id: str, **kwargs):
    """The JAX env of ``env_id`` (a registered rrr3_gym id, e.g. ``"RRR3TrackAFCAIL-v0"``)
    with ``gym.make``'s keyword arguments (validated by the numba env itself: a bad one
    raises the same named error). Returns a ``brax.envs.base.Env``
    (:class:`rrr3_gym.jax.env.RRR3TrackJaxEnv`); its ``episode_length`` is the
    registration's ``max_episode_steps`` (or ``max_episode_steps=``).

    Raises:
        X64DisabledError: ``jax_enable_x64`` was turned off after this package's import.
        NotSupportedError: a controller object, a law with no JAX port,
            ``keep_learned_inertia=True``, a random disturbance other than a
            ``HarmonicRange``. (A realistic robot runs: :mod:`rrr3_gym.jax.realism_frame`.)
        InvalidInputError, TypeError: as ``gym.make`` for the numba env.
    """
    if not jax.config.jax_enable_x64:
        raise X64DisabledError(
            "rrr3_gym.jax needs JAX's 64-bit mode (the model is float64): "
            'jax.config.update("jax_enable_x64", True) before make()'
        )
    from rrr3_gym.jax._build import build

    return build(env_id, kwargs)
