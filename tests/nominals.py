"""Nominal policies shared by the tests of non-cooperative vehicles (not a test module)."""

from __future__ import annotations

from agents import GoalSeeker


class Coasting:
    """GoalSeeker for the cooperative vehicles; the non-cooperative ones fly a constant velocity (zero input)."""

    def __init__(self, config):
        self.seeker, self.free = GoalSeeker.for_config(config), config.non_cooperative_mask

    def act_array(self, observations):
        actions = self.seeker.act_array(observations)
        actions[..., self.free, :] = 0.0
        return actions
