"""Collision-avoidance shields after Hoffmann & Tomlin (CDC 2008), plus our robust law.

``import shield`` loads numpy only; :class:`ShieldWrapper` imports PettingZoo when first
used, and each law is imported when first run.
"""

from __future__ import annotations

from typing import Any

from shield.filter import LAWS, Shield, filter_accelerations, law_function
from shield.result import CapsuleRegions, ShieldResult


def __getattr__(name: str) -> Any:
    if name == "ShieldWrapper":
        from shield.wrapper import ShieldWrapper

        return ShieldWrapper
    raise AttributeError(f"module 'shield' has no attribute {name!r}")


__all__ = ["CapsuleRegions", "LAWS", "Shield", "ShieldResult", "ShieldWrapper", "filter_accelerations", "law_function"]
