"""ParticleSet: every particle of a simulation as a structure of arrays."""

from dataclasses import dataclass, fields
from enum import IntEnum

import numpy as np


class Kind(IntEnum):
    """What a particle is (seed §3.4): fluid, a wall particle on the wall, or a dummy outside it."""

    FLUID = 0
    WALL = 1
    DUMMY = 2


@dataclass
class ParticleSet:
    """Particle state, one row per particle, 2D or 3D.

    ``fluid`` indexes ``fluid_names`` for fluid particles and is the fluid whose
    reference density walls take (the densest one) for wall and dummy particles.
    ``wall`` indexes ``wall_names`` for wall and dummy particles and is -1 for
    fluid. ``normal`` is the outward unit normal (out of the fluid, into the solid)
    of wall particles, zero elsewhere. ``nearest_wall`` is, for a dummy, the index
    of the wall particle its pressure is taken from; -1 elsewhere.
    ``initial_position`` and ``initial_normal`` are where a wall or dummy particle
    was, and its normal, at t = 0: a moving wall's particles are placed from them
    by its motion (:mod:`pycpm.motion`). ``ident``, in a run decomposed over processes, is each row's
    particle number in the whole run (None in one process); it moves with its row.
    """

    position: np.ndarray
    velocity: np.ndarray
    pressure: np.ndarray
    density: np.ndarray
    reference_density: np.ndarray
    mass: np.ndarray
    kind: np.ndarray
    fluid: np.ndarray
    wall: np.ndarray
    normal: np.ndarray
    nearest_wall: np.ndarray
    initial_position: np.ndarray
    initial_normal: np.ndarray
    fluid_names: tuple[str, ...] = ()
    wall_names: tuple[str, ...] = ()
    ident: np.ndarray | None = None

    def __post_init__(self):
        n = self.position.shape[0]
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray) and value.shape[0] != n:
                raise ValueError(f"ParticleSet.{f.name} has {value.shape[0]} rows, expected {n}")

    @property
    def dimensions(self) -> int:
        return self.position.shape[1]

    def __len__(self) -> int:
        return self.position.shape[0]

    def count(self, kind: Kind) -> int:
        return int(np.count_nonzero(self.kind == kind))

    def counts_by_kind(self) -> dict[str, int]:
        return {k.name.lower(): self.count(k) for k in Kind}

    def select(self, keep: np.ndarray) -> "ParticleSet":
        """A new set of the rows where ``keep`` is true; a dummy must keep its wall particle."""
        keep = np.asarray(keep, dtype=bool)
        dummies = np.flatnonzero(keep & (self.nearest_wall >= 0))
        if not keep[self.nearest_wall[dummies]].all():
            raise ValueError("select() would drop the wall particle of a kept dummy")
        new_index = np.cumsum(keep) - 1
        rows = {
            f.name: getattr(self, f.name)[keep] for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)
        }
        has_wall = rows["nearest_wall"] >= 0
        rows["nearest_wall"][has_wall] = new_index[rows["nearest_wall"][has_wall]]
        return ParticleSet(**rows, fluid_names=self.fluid_names, wall_names=self.wall_names)

    def remove(self, leaving: np.ndarray) -> None:
        """Drop the rows where ``leaving`` is true, in place (as :meth:`select` with the rest)."""
        kept = self.select(~np.asarray(leaving, dtype=bool))
        for f in fields(self):
            setattr(self, f.name, getattr(kept, f.name))

    def reorder(self, permutation: np.ndarray) -> None:
        """Permute all rows in place (e.g. by cell for locality), keeping cross references."""
        permutation = np.asarray(permutation)
        if permutation.shape != (len(self),):
            raise ValueError(f"permutation has shape {permutation.shape}, expected ({len(self)},)")
        inverse = np.empty_like(permutation)
        inverse[permutation] = np.arange(len(self))
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                setattr(self, f.name, value[permutation])
        has_wall = self.nearest_wall >= 0
        self.nearest_wall[has_wall] = inverse[self.nearest_wall[has_wall]]
