"""The base of every scripted policy: :meth:`ArrayPolicy.act` on top of ``act_array``."""

from __future__ import annotations

import numpy as np


class ArrayPolicy:
    """Base class: implements :meth:`act` on top of :meth:`act_array`."""

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """``(..., D)`` observations -> ``(..., 2)`` actions in the unit disk."""
        raise NotImplementedError

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if not observations:
            return {}
        agents = list(observations)
        actions = self.act_array(np.stack([observations[a] for a in agents]))
        return {agent: actions[i].astype(np.float32) for i, agent in enumerate(agents)}
