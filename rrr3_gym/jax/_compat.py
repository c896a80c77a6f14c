"""What this package sets in JAX at its import.

XLA's CPU fusion emitters: :func:`use_classic_cpu_fusion` (the physics is a long chain of
scalar arithmetic per robot; XLA's newer CPU fusion emitters recompute shared operands in
every consumer, so the pinned ``jaxlib==0.10.2`` runs it 10-100x slower than the classic
emitters, ``--xla_cpu_use_fusion_emitters=false``).

brax's trainers on the pinned JAX: ``brax==0.14.2`` (``brax.training.agents.ppo`` /
``apg`` / ``sac`` and ``brax.training.pmap``) call ``jax.device_put_replicated``, which
``jax==0.10`` removed (an ``AttributeError`` at the start of every training).
:func:`restore_device_put_replicated` puts back its documented meaning: ``x`` stacked along a
new leading axis, one copy per device, laid out one slice per device (what ``jax.pmap``
takes)."""

from __future__ import annotations

import logging
import os

import jax
import jax.numpy as jnp

__all__ = ["restore_device_put_replicated", "use_classic_cpu_fusion", "CPU_FUSION_FLAG"]

CPU_FUSION_FLAG = "--xla_cpu_use_fusion_emitters=false"
"""The XLA flag :func:`use_classic_cpu_fusion` adds. Measured on a 2-core CPU host
(``python scripts/benchmark.py --jax``): one agent step of ``RRR3TrackAFCAIL-v0`` for 1024
robots under ``jit(vmap(step))``, 6.9 s of CPU with XLA's default emitters, 0.07 s with
this flag (docs/jax.md). It concerns XLA's CPU compiler only (a GPU or TPU compile does not
read it)."""

_log = logging.getLogger("rrr3_gym.jax")


def use_classic_cpu_fusion() -> bool:
    """Add :data:`CPU_FUSION_FLAG` to ``XLA_FLAGS`` unless the user's ``XLA_FLAGS`` already
    says ``xla_cpu_use_fusion_emitters`` (the user's choice stands). XLA reads its flags
    once, when JAX starts its first backend: if that has happened already (this package
    imported after a computation), the flag cannot take effect; a log line says so.
    Returns whether the flag is in effect from this call on."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" in flags:
        return CPU_FUSION_FLAG in flags.split()
    from jax._src import xla_bridge

    if xla_bridge.backends_are_initialized():
        _log.warning(
            "rrr3_gym.jax imported after JAX started its backends: XLA's CPU physics runs "
            "10-100x slower than with XLA_FLAGS=%s set before the first JAX computation "
            "(import rrr3_gym.jax first, or set XLA_FLAGS)",
            CPU_FUSION_FLAG,
        )
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {CPU_FUSION_FLAG}".strip()
    return True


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
