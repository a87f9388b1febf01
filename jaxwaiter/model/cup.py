"""The carried object: a rigid cup standing on a circular footprint on the tray.

A ``Cup`` holds arrays only, so a list of cups stacks into one ``Cup`` whose fields have a
leading axis k (``stack_cups``); functions map over that axis with ``jax.vmap``.
"""

from __future__ import annotations

from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass


@pytree_dataclass
class Cup:
    """A rigid object on the tray (fields of shape [...] for one cup, [k, ...] when stacked)."""

    position: Any
    """[2] footprint centre P in the tray frame E (x, y on the tray surface) (m)."""
    mass: Any
    """[] mass m (kg)."""
    com_height: Any
    """[] height h_c of the centre of mass above the footprint, along the tray normal (m)."""
    inertia: Any
    """[3, 3] rotational inertia about the centre of mass, tray-frame axes (kg m^2)."""
    footprint_radius: Any
    """[] radius r0 of the circular footprint (m)."""
    mu0: Any
    """[] static friction coefficient of the cup on the tray (-)."""

    @property
    def com_tray(self):
        """[3] centre of mass in the tray frame E."""
        return jnp.concatenate([self.position, self.com_height[..., None]], axis=-1)


def cylinder_inertia(mass: float, radius: float, height: float) -> np.ndarray:
    """Inertia [3, 3] of a solid upright cylinder about its centre of mass."""
    ixx = mass * (3.0 * radius**2 + height**2) / 12.0
    return np.diag([ixx, ixx, mass * radius**2 / 2.0])


def make_cup(
    position: Sequence[float],
    mass: float,
    footprint_radius: float,
    mu0: float,
    *,
    height: float | None = None,
    com_height: float | None = None,
    inertia: Any = None,
) -> Cup:
    """A cup. Defaults: a solid cylinder of radius r0 and ``height``, centre of mass at half
    height. ``inertia`` may be [3] (diagonal) or [3, 3]. Validation is the scenario loader's job."""
    if com_height is None:
        if height is None:
            raise ValueError("make_cup needs height or com_height")
        com_height = height / 2.0
    if inertia is None:
        if height is None:
            raise ValueError("make_cup needs height (or inertia) for the default cylinder inertia")
        inertia = cylinder_inertia(mass, footprint_radius, height)
    inertia = np.asarray(inertia, dtype=float)
    if inertia.shape == (3,):
        inertia = np.diag(inertia)
    f = lambda x: jnp.asarray(x, dtype=jnp.float64)  # noqa: E731
    return Cup(f(position), f(mass), f(com_height), f(inertia), f(footprint_radius), f(mu0))


def stack_cups(cups: Sequence[Cup]) -> Cup:
    """Stack k cups into one ``Cup`` with a leading axis k."""
    if len(cups) == 0:
        return Cup(jnp.zeros((0, 2)), jnp.zeros(0), jnp.zeros(0), jnp.zeros((0, 3, 3)), jnp.zeros(0), jnp.zeros(0))
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *cups)
