"""Collision-avoidance shields after Hoffmann & Tomlin (CDC 2008), plus our robust law."""

from shield.filter import LAWS, filter_accelerations
from shield.result import ShieldResult

__all__ = ["LAWS", "ShieldResult", "filter_accelerations"]
