"""brax's trainers on the pinned JAX: ``brax==0.14.2`` (``brax.training.agents.ppo`` /
``apg`` / ``sac`` and ``brax.training.pmap``) call ``jax.device_put_replicated``, which
``jax==0.10`` removed (an ``AttributeError`` at the start of every training).
:func:`restore_device_put_replicated` puts back its documented meaning: ``x`` stacked along a
new leading axis, one copy per device, laid out one slice per device (what ``jax.pmap``
takes)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["restore_device_put_replicated"]


def _device_put_replicated(x, devices):
    devices = list(devices)
    if not devices:
        raise ValueError("device_put_replicated: devices must not be empty")
    mesh = jax.sharding.Mesh(devices, ("d",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("d"))
    n = len(devices)
    return jax.tree.map(
        lambda a: jax.device_put(jnp.broadcast_to(a, (n, *jnp.shape(a))), sharding), x
    )


def restore_device_put_replicated() -> bool:
    """Give ``jax`` a ``device_put_replicated`` if it has none (returns whether it added one);
    a JAX that still has its own keeps it. Call before ``brax.training``'s ``train``."""
    try:
        jax.device_put_replicated  # noqa: B018  (raises AttributeError once removed)
        return False
    except AttributeError:
        jax.device_put_replicated = _device_put_replicated
        return True
