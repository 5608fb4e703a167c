"""The observation layout: one description that the core, the observation space and the agents read.

One agent's observation is a flat float32 vector of ``4 + 5 K`` entries, independent of N
(``P = position_scale``, ``V = velocity_scale``, ``K = neighbors_observed``):

| index | content | unit |
|---|---|---|
| 0:2 | goal minus own position | / P |
| 2:4 | own velocity | / V |
| 4+5k : 6+5k | position of k-th nearest neighbour minus own | / P |
| 6+5k : 8+5k | velocity of k-th nearest neighbour minus own | / V |
| 8+5k | 1.0 if neighbour slot k is valid, else 0.0 | - |

Neighbours are sorted nearest first; slots beyond N - 1 or beyond ``sensing_radius`` are
all zeros, mask included. Entries are clipped to ``+-OBSERVATION_LIMIT``.

**Search task** (``EnvConfig(task="search")``, :mod:`ca_env.search`): entries 0:2 hold the
vehicle's own position (relative to the search region's centre, the origin) instead of the
goal offset, and ``T = n_targets`` belief slots of 6 follow the neighbour slots, so the
length is ``4 + 5 K + 6 T``, still independent of N. Belief slot t, from index
``4 + 5 K + 6 t``:

| offset | content | unit |
|---|---|---|
| 0:2 | belief mean of target t minus own position | / P |
| 2:4 | standard deviations of the belief along x and y | / P |
| 4 | correlation coefficient of the belief | - (in [-1, 1]) |
| 5 | 1.0 once target t is localised (entropy <= threshold) | - |

**Three dimensions** (``EnvConfig(dim=3)``, issue 26): every vector block has D = 3 entries
(x, y, z) instead of 2, so one observation has ``2 D + (2 D + 1) K`` entries: the goal offset at
0:3, the own velocity at 3:6, and neighbour slots of 7 (relative position 0:3, relative velocity
3:6, mask 6). :func:`layout` gives the slices for either dimension; the module constants are
the planar ones. The search task is planar.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Observations are clipped to +-this (in scaled units: 1 km and 300 m/s at the default
#: scales) so that the observation space is a finite box.
OBSERVATION_LIMIT = 100.0
GOAL_OFFSET = slice(0, 2)
OWN_VELOCITY = slice(2, 4)
#: Entries before the first neighbour slot.
OWN_SIZE = 4
#: Entries per neighbour slot, and their meaning within a slot.
SLOT_SIZE = 5
SLOT_POSITION = slice(0, 2)
SLOT_VELOCITY = slice(2, 4)
SLOT_MASK = 4


#: Search task: own position (relative to the region's centre) in place of the goal offset.
OWN_POSITION = GOAL_OFFSET
#: Entries per belief slot (search task), and their meaning within a slot.
BELIEF_SLOT_SIZE = 6
BELIEF_MEAN_OFFSET = slice(0, 2)
BELIEF_STD = slice(2, 4)
BELIEF_CORRELATION = 4
BELIEF_LOCALISED = 5


@dataclass(frozen=True)
class Layout:
    """The observation's slices for vehicles in ``dim`` dimensions (the module constants are ``layout(2)``'s).

    Attributes:
        dim: D, 2 or 3.
        goal_offset, own_velocity: slices of the own block (``own_size = 2 D`` entries).
        slot_size: entries per neighbour slot, ``2 D + 1``.
        slot_position, slot_velocity: slices within a slot; slot_mask: the mask's index within a slot.
    """

    dim: int
    goal_offset: slice
    own_velocity: slice
    own_size: int
    slot_size: int
    slot_position: slice
    slot_velocity: slice
    slot_mask: int


def layout(dim: int = 2) -> Layout:
    """The :class:`Layout` of ``dim``-dimensional vehicles; ``ValueError`` naming ``dim`` unless 2 or 3."""
    if dim not in (2, 3) or isinstance(dim, bool):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    return Layout(dim, slice(0, dim), slice(dim, 2 * dim), 2 * dim, 2 * dim + 1, slice(0, dim), slice(dim, 2 * dim),
                  2 * dim)


def observation_size(neighbors: int, targets: int = 0, dim: int = 2) -> int:
    """Length of one agent's observation with ``neighbors`` slots and ``targets`` belief slots in ``dim``
    dimensions: ``2 D + (2 D + 1) K + 6 T`` (``4 + 5 K + 6 T`` in the plane)."""
    shape = layout(dim)
    return shape.own_size + shape.slot_size * neighbors + BELIEF_SLOT_SIZE * targets


def neighbor_slots(observations: np.ndarray, targets: int = 0, dim: int = 2) -> np.ndarray:
    """``(..., 2 D + (2 D + 1) K + 6 T) -> (..., K, 2 D + 1)`` view of the neighbour slots (nearest first)."""
    shape = layout(dim)
    slots = observations[..., shape.own_size: observations.shape[-1] - BELIEF_SLOT_SIZE * targets]
    return slots.reshape(slots.shape[:-1] + (-1, shape.slot_size))


def belief_slots(observations: np.ndarray, targets: int) -> np.ndarray:
    """``(..., 4 + 5 K + 6 T) -> (..., T, 6)`` view of the belief slots (search task)."""
    slots = observations[..., observations.shape[-1] - BELIEF_SLOT_SIZE * targets:]
    return slots.reshape(slots.shape[:-1] + (targets, BELIEF_SLOT_SIZE))


def observation_bounds(neighbors: int, targets: int = 0, dim: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 bounds of one observation: ``+-OBSERVATION_LIMIT``, masks and flags in [0, 1],
    correlations in [-1, 1]."""
    high = np.full(observation_size(neighbors, targets, dim), OBSERVATION_LIMIT, dtype=np.float32)
    low = -high
    mask = layout(dim).slot_mask
    neighbor_slots(low, targets, dim)[..., mask] = 0.0
    neighbor_slots(high, targets, dim)[..., mask] = 1.0
    if targets:
        belief_slots(low, targets)[..., BELIEF_STD] = 0.0
        belief_slots(low, targets)[..., BELIEF_CORRELATION] = -1.0
        belief_slots(high, targets)[..., BELIEF_CORRELATION] = 1.0
        belief_slots(low, targets)[..., BELIEF_LOCALISED] = 0.0
        belief_slots(high, targets)[..., BELIEF_LOCALISED] = 1.0
    return low, high
