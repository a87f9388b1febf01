"""MJX backend: the same scene under ``jax.jit`` + ``jax.vmap`` (for GPUs; runs on the CPU too).

Shapes: qpos0 [B, nq]; controls [B, T, nbody * 6] or [T, nbody * 6] (one sequence shared by
every case, as in a friction sweep) -> qpos [B, T / record_every + 1, nq] (row 0 initial).
Per-case model arrays (``replay.case_model_fields``) are vmapped model fields. Precision: the
dtype JAX runs in (float64 when x64 is on, as jaxwaiter sets it; the GPU benchmark switches
x64 off and runs float32, stated there).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np


def batched_model(model, fields: dict[str, np.ndarray]):
    """(mjx.Model, dict of the per-case fields [B, ...] that differ from the model)."""
    from mujoco import mjx

    with jax.numpy_rank_promotion("allow"):
        mx = mjx.put_model(model, impl="jax")
    dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    varying = {}
    for name, v in fields.items():
        if not np.all(v == np.asarray(getattr(model, name))[None]):
            varying[name] = jnp.asarray(v, dtype=dtype)
    return mx, varying


@partial(jax.jit, static_argnames=("record_every", "n_chunks", "shared"))
def _run(mx, varying, qpos0, controls, record_every, n_chunks, shared):
    from mujoco import mjx

    nbody = mx.nbody

    def one(fields, q0, ctrl):
        m = mx.replace(**fields)
        d = mjx.make_data(m, impl="jax").replace(qpos=q0)
        ctrl = ctrl.reshape(n_chunks, record_every, -1)

        def step(d, xf):
            d = d.replace(xfrc_applied=xf.reshape(nbody, 6))
            return mjx.step(m, d), None

        def chunk(d, xs):
            d, _ = jax.lax.scan(step, d, xs)
            return d, d.qpos

        _, qs = jax.lax.scan(chunk, d, ctrl)
        return jnp.concatenate([q0[None], qs], axis=0)

    return jax.vmap(one, in_axes=(0, 0, None if shared else 0))(varying, qpos0, controls)


def rollout(model, fields, qpos0, controls, record_every: int = 1):
    """Run every case; returns qpos [B, T / record_every + 1, nq] (T padded up to a multiple of
    record_every by holding the last control)."""
    mx, varying = batched_model(model, fields)
    controls = np.asarray(controls)
    shared = controls.ndim == 2
    T = controls.shape[-2]
    pad = (-T) % record_every
    if pad:
        last = controls[..., -1:, :]
        controls = np.concatenate([controls, np.repeat(last, pad, axis=-2)], axis=-2)
    dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    B = qpos0.shape[0]
    if not varying:  # vmap needs one batched input with the batch axis
        varying = {"geom_friction": jnp.broadcast_to(jnp.asarray(model.geom_friction, dtype=dtype), (B,) + model.geom_friction.shape)}
    with jax.numpy_rank_promotion("allow"):  # MJX's own code relies on implicit rank promotion
        out = _run(
            mx, varying, jnp.asarray(qpos0, dtype=dtype), jnp.asarray(controls, dtype=dtype), record_every,
            controls.shape[-2] // record_every, shared,
        )
    return np.asarray(out, dtype=float)
