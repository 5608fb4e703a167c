"""Collision-avoidance shields after Hoffmann & Tomlin (CDC 2008), plus our robust law.

``import shield`` loads numpy only; :class:`ShieldWrapper` imports PettingZoo when first
used, and each law is imported when first run. Every law has a :class:`LawSpec`
(:mod:`shield.registry`); a user's law joins with :func:`register_law` or as a
``"module:function"`` string wherever a law name is taken (docs/user-laws.md).
"""

from __future__ import annotations

from typing import Any

from shield.filter import Shield, filter_accelerations
from shield.registry import LAWS, LawSpec, default_spec, law_function, law_spec, register_law, unregister_law
from shield.result import CapsuleRegions, ShieldResult


def __getattr__(name: str) -> Any:
    if name == "ShieldWrapper":
        from shield.wrapper import ShieldWrapper

        return ShieldWrapper
    raise AttributeError(f"module 'shield' has no attribute {name!r}")


__all__ = ["CapsuleRegions", "LAWS", "LawSpec", "Shield", "ShieldResult", "ShieldWrapper", "default_spec",
           "filter_accelerations", "law_function", "law_spec", "register_law", "unregister_law"]
