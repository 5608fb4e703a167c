"""Collision-avoidance shields after Hoffmann & Tomlin (CDC 2008), plus our robust law."""

from shield.filter import LAWS, filter_accelerations
from shield.result import ShieldResult
from shield.wrapper import ShieldWrapper

__all__ = ["LAWS", "ShieldResult", "ShieldWrapper", "filter_accelerations"]
