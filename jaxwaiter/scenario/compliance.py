"""The scenario's ``[compliance]`` table: flexible joints (``Compliance``; the model: ``dynamics.compliance``).

    [compliance]
    stiffness = [1.5e5, 2.0e5, 5.0e4, 1500, 1000, 500]   # N m/rad per joint (or one number for all)
    damping = [200, 300, 40, 1.5, 1.0, 0.5]              # N m s/rad per joint (or one number)
    residual_acc_max = 0.5                               # m/s^2, the cups' acceleration after the stop
    substeps = 12                                        # RK4 steps per interval (optional; default: chosen by the solve)
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from .._pytree import pytree_dataclass, static_field
from ..errors import field_error


@pytree_dataclass
class Compliance:
    """Per-joint stiffness and damping between motor and link, and the residual vibration limit."""

    stiffness: Any
    """[n] torsional stiffness K of each joint (gear and shaft) (N m/rad, > 0)."""
    damping: Any
    """[n] damping D across each joint's spring (N m s/rad, >= 0)."""
    residual_acc_max: Any
    """[] the largest amplitude of the cups' linear acceleration after the stop (m/s^2, > 0)."""
    substeps: int | None = static_field(default=None)
    """RK4 steps per shooting interval for the deflection (None: chosen by the solve from its
    start's final time, ``solver.compliant.auto_substeps``)."""


COMPLIANCE_KEYS = {"stiffness", "damping", "residual_acc_max", "substeps"}


def _per_joint(value, field: str, n: int, valid: str, low: float, strict: bool) -> np.ndarray:
    if isinstance(value, bool) or not isinstance(value, (int, float, list, tuple)):
        raise field_error(field, value, f"one number or a list of {n} numbers, {valid}")
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0 else np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise field_error(field, value, f"one number or a list of {n} numbers (one per joint), {valid}")
    bad = ~np.isfinite(arr) | ((arr <= low) if strict else (arr < low))
    if np.any(bad):
        j = int(np.where(bad)[0][0])
        raise field_error(f"{field}[{j}]", float(arr[j]), valid)
    return arr.copy()


def parse_compliance(table, n: int) -> Compliance | None:
    """The ``Compliance`` of a ``[compliance]`` table for n joints (None for no table)."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise field_error("compliance", table, "a table with stiffness, damping and residual_acc_max")
    unknown = sorted(set(table) - COMPLIANCE_KEYS)
    if unknown:
        raise field_error(f"compliance.{unknown[0]}", table[unknown[0]], f"a key in {sorted(COMPLIANCE_KEYS)}")
    for key in ("stiffness", "damping", "residual_acc_max"):
        if key not in table:
            raise field_error(f"compliance.{key}", None, "required in a [compliance] table")
    k = _per_joint(table["stiffness"], "compliance.stiffness", n, "a finite stiffness > 0 (N m/rad)", 0.0, True)
    d = _per_joint(table["damping"], "compliance.damping", n, "a finite damping >= 0 (N m s/rad)", 0.0, False)
    a = table["residual_acc_max"]
    if isinstance(a, bool) or not isinstance(a, (int, float)) or not np.isfinite(a) or a <= 0:
        raise field_error("compliance.residual_acc_max", a, "a finite acceleration > 0 (m/s^2)")
    sub = table.get("substeps")
    if sub is not None and (isinstance(sub, bool) or not isinstance(sub, int) or not 1 <= sub <= 64):
        raise field_error("compliance.substeps", sub, "an integer in [1, 64] (RK4 steps per interval)")
    return Compliance(stiffness=jnp.asarray(k), damping=jnp.asarray(d), residual_acc_max=jnp.asarray(float(a)), substeps=sub)


def compliance_to_dict(c: Compliance) -> dict:
    """The ``[compliance]`` table of a ``Compliance``."""
    out = {"stiffness": np.asarray(c.stiffness).tolist(), "damping": np.asarray(c.damping).tolist(),
           "residual_acc_max": float(c.residual_acc_max)}
    if c.substeps is not None:
        out["substeps"] = int(c.substeps)
    return out
