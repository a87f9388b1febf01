"""The constraint layout: which rows of the node constraints belong to which group.

A node constraint row is named ``group:member`` (``slip:cup1``, ``tau_pos:j2``,
``clearance:tray0/wall``). Every consumer that needs a group's
rows (the start's margins, the Newton-Euler curvature, the slosh-aware rows, the solution's
margins and the CLI's tables) asks the layout instead of computing offsets, so adding a group
(``problem.NODE_ROW_FAMILIES``) changes one place.

The layout is plain Python (static under ``jit``): it depends on the problem's structure (joints,
cups, obstacles, extra stage-dynamics rows), never on traced numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RowGroup:
    """One group of node constraint rows."""

    name: str
    """Group name (``slip``, ``tau_pos``, ``clearance``, ...)."""
    index: tuple
    """Row of each member, increasing (a problem's own groups are contiguous; rows that nonlinear
    stage dynamics add under an existing group's name join it)."""
    members: tuple
    """Member of each row (joint, cup, body/obstacle pair), in row order."""
    unit: str = ""
    """Physical quantity that one normalised unit of the group's rows stands for ('' where not stated)."""

    @property
    def rows(self) -> np.ndarray:
        """The group's rows (indices)."""
        return np.asarray(self.index, dtype=int)


@dataclass(frozen=True)
class ConstraintLayout:
    """The node constraint rows, group by group."""

    groups: tuple
    """``RowGroup`` of each group, in the order of their first rows; every row in exactly one."""

    @classmethod
    def from_names(cls, names, units=None) -> "ConstraintLayout":
        """The layout of rows named ``group:member`` (a name without ':' is its own group with
        member ''); ``units``: group name -> unit."""
        index: dict[str, list[int]] = {}
        members: dict[str, list[str]] = {}
        for i, name in enumerate(names):
            group, _, member = str(name).partition(":")
            index.setdefault(group, []).append(i)
            members.setdefault(group, []).append(member)
        units = units or {}
        return cls(tuple(RowGroup(g, tuple(index[g]), tuple(members[g]), units.get(g, "")) for g in index))

    def __post_init__(self):
        rows = sorted(i for g in self.groups for i in g.index)
        if rows != list(range(len(rows))):
            raise ValueError("constraint layout: every row from 0 to the last must be in exactly one group")
        names = [g.name for g in self.groups]
        if len(set(names)) != len(names):
            raise ValueError(f"constraint layout: a group name appears twice: {names}")

    @property
    def size(self) -> int:
        """Number of node constraint rows."""
        return sum(len(g.index) for g in self.groups)

    @property
    def names(self) -> tuple:
        """``group:member`` of every row, in row order."""
        out = [""] * self.size
        for g in self.groups:
            for i, m in zip(g.index, g.members):
                out[i] = f"{g.name}:{m}" if m else g.name
        return tuple(out)

    @property
    def units(self) -> dict:
        """Group name -> unit (groups with a stated unit)."""
        return {g.name: g.unit for g in self.groups if g.unit}

    @property
    def group_names(self) -> tuple:
        """The groups' names, in row order."""
        return tuple(g.name for g in self.groups)

    def __contains__(self, name) -> bool:
        return any(g.name == name for g in self.groups)

    def group(self, name: str) -> RowGroup:
        """The group ``name`` (a ``KeyError`` names the groups there are)."""
        for g in self.groups:
            if g.name == name:
                return g
        raise KeyError(f"no constraint group {name!r}; groups: {', '.join(self.group_names)}")

    def indices(self, *names: str) -> np.ndarray:
        """Row indices of the named groups, increasing (groups absent from the layout contribute none)."""
        idx = [i for g in self.groups if g.name in names for i in g.index]
        return np.asarray(sorted(idx), dtype=int)

    def mask(self, *names: str) -> np.ndarray:
        """[size] bool: True on the rows of the named groups."""
        out = np.zeros((self.size,), bool)
        out[self.indices(*names)] = True
        return out

    def row(self, group: str, member: str) -> int:
        """The first row of ``member`` in ``group``."""
        g = self.group(group)
        try:
            return g.index[g.members.index(member)]
        except ValueError:
            raise KeyError(f"constraint group {group!r} has no member {member!r}; members: {', '.join(g.members)}") from None

    def extended(self, names) -> "ConstraintLayout":
        """This layout followed by rows named ``names`` (``group:member``), e.g. the node rows of
        nonlinear stage dynamics (a row under an existing group's name joins that group)."""
        return ConstraintLayout.from_names(self.names + tuple(names), self.units)

    def worst(self, margins) -> dict:
        """Largest margin of every group over the rows (and leading axes, e.g. the nodes) of
        ``margins`` [..., size] (<= 0 holds)."""
        m = np.asarray(margins)
        if m.shape[-1] != self.size:
            raise ValueError(f"margins have {m.shape[-1]} rows; the constraint layout has {self.size}")
        return {g.name: float(np.max(m[..., g.rows])) for g in self.groups}

    def active_fractions(self, margins, tol: float = 1e-4) -> dict:
        """Fraction of the nodes (first axis of ``margins`` [N+1, size]) at which each group is
        active (some row's margin > -tol)."""
        m = np.asarray(margins)
        return {g.name: float(np.mean(np.any(m[:, g.rows] > -tol, axis=1))) for g in self.groups}


__all__ = ["ConstraintLayout", "RowGroup"]
