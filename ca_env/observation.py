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
"""

from __future__ import annotations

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


def observation_size(neighbors: int) -> int:
    """Length of one agent's observation with ``neighbors`` slots: ``4 + 5 K``."""
    return OWN_SIZE + SLOT_SIZE * neighbors


def neighbor_slots(observations: np.ndarray) -> np.ndarray:
    """``(..., 4 + 5 K) -> (..., K, 5)`` view of the neighbour slots (nearest first)."""
    slots = observations[..., OWN_SIZE:]
    return slots.reshape(slots.shape[:-1] + (-1, SLOT_SIZE))


def observation_bounds(neighbors: int) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 bounds of one observation: ``+-OBSERVATION_LIMIT``, masks in [0, 1]."""
    high = np.full(observation_size(neighbors), OBSERVATION_LIMIT, dtype=np.float32)
    low = -high
    neighbor_slots(low)[..., SLOT_MASK] = 0.0
    neighbor_slots(high)[..., SLOT_MASK] = 1.0
    return low, high
