"""Accepted values, declared once so that a check and its error message come from the same place
(:class:`Range`, :class:`Flag`, :class:`OneOf`), and the model's magnitude bounds.

Kept apart from :mod:`ca_env.config`, which re-exports every name here, so that the modules
whose parameters :class:`ca_env.config.EnvConfig` checks (:mod:`ca_env.scenarios`,
:mod:`ca_env.search`) declare them without importing that module back.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

# Magnitude bounds. Every law's arithmetic is a low-degree polynomial or ratio of these
# quantities (v^2 / a, a dt^2, v / dt, |p| / window in the robust law's sweep keys), so
# within them no intermediate value comes near float overflow (1.8e308: the largest are
# the sweep keys, below 1e40 per batch row); outside them a law can overflow (|v| ~ 1e154
# squares to inf) and return NaN or raise from deep inside numpy. The bounds are far
# beyond any quadrotor: a d_min of 1000 km or a speed of 1000 km/s is a unit error.
POSITION_LIMIT = 1e9  #: m, each coordinate of a position or goal
VELOCITY_LIMIT = 1e6  #: m/s, each coordinate of a velocity
NOMINAL_LIMIT = 1e9  #: m/s^2, each coordinate of a nominal acceleration (projected onto a_max before use)
A_MAX_RANGE = (1e-6, 1e6)  #: m/s^2, closed interval for every a_max
N_AGENTS_LIMIT = 1_000_000  #: the most vehicles one env copy may hold (its arrays are sized by N)
NEIGHBORS_LIMIT = 1_000  #: the most neighbours one observation may list (its length is 4 + 5 K)
DT_RANGE = (1e-6, 1e3)  #: s, closed interval for the control period
D_MIN_RANGE = (0.0, 1e6)  #: m, d_min in (0, 1e6]


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number: a Python or numpy int or float, not a bool (nor complex, str, None)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_integer(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy integer, not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def format_number(x: float) -> str:
    """``x`` in short form for messages: ``1e9``, ``0.5``, ``inf``."""
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


#: The types besides float whose values :func:`exact_key` keys: equal values of one of these types are the same.
_KEYED = (str, bool, int, type(None))


def exact_key(values) -> tuple | None:
    """A dict key for ``values`` (a sequence) under which two calls are the same input, bit for bit, or None.

    Each value is keyed with its exact type (``True`` and ``1`` differ) and floats by their bits (``0.0`` and
    ``-0.0`` differ). None, not a key, for a NaN or a value of any other type (a numpy scalar, a list): the
    caller then checks the input as always. For memos of pure checks (:func:`shield.filter_accelerations`'
    accepted options).
    """
    key = []
    for value in values:
        kind = type(value)
        if kind is float:
            if value != value:
                return None
            key.append(value.hex())
        elif kind in _KEYED:
            key.append((kind, value))
        else:
            return None
    return tuple(key)


@dataclass(frozen=True)
class Range:
    """Accepted values: real numbers (or integers) in an interval, optionally also ``None``.

    Attributes:
        low, high: the interval's ends (either may be infinite).
        low_open, high_open: whether that end is excluded; a closed infinite end accepts
            ``inf`` itself (``sensing_radius``). NaN is never accepted.
        integer: accept integers only (Python or numpy, not bool).
        none: when set, ``None`` is also accepted and this text says what it means.
        unit: shown after the interval in messages.
    """

    low: float = -math.inf
    high: float = math.inf
    low_open: bool = True
    high_open: bool = True
    integer: bool = False
    none: str | None = None
    unit: str = ""

    def describe(self) -> str:
        """The accepted values, in words, for error messages and docs."""
        if self.integer:
            if self.high == math.inf:
                text = f"an integer >= {format_number(self.low)}" if self.low > -math.inf else "an integer"
            else:
                text = f"an integer in [{format_number(self.low)}, {format_number(self.high)}]"
        else:
            left = "(" if self.low_open else "["
            right = ")" if self.high_open else "]"
            finite = self.low_open and self.high_open and self.low == -math.inf and self.high == math.inf
            text = "a finite number" if finite else f"a number in {left}{format_number(self.low)}, {format_number(self.high)}{right}"
        if self.unit:
            text += f" {self.unit}"
        return f"None ({self.none}) or {text}" if self.none is not None else text

    def accepts(self, value: Any) -> bool:
        if value is None:
            return self.none is not None
        if not (is_integer(value) if self.integer else is_real(value)):
            return False
        if self.integer:
            x = int(value)  # compared exactly, however large
        else:
            try:
                x = float(value)
            except (OverflowError, ValueError):  # an int beyond float's range
                return False
            if math.isnan(x):
                return False
        above = x > self.low if self.low_open else x >= self.low
        below = x < self.high if self.high_open else x <= self.high
        return above and below

    def check(self, where: str, value: Any) -> Any:
        """``value`` as ``int``/``float`` (or None); ``ValueError`` naming ``where`` and the range otherwise."""
        if not self.accepts(value):
            raise ValueError(f"{where} must be {self.describe()}, got {value!r}")
        return None if value is None else int(value) if self.integer else float(value)


@dataclass(frozen=True)
class Flag:
    """Accepted values: ``True`` or ``False`` (numpy's bool too), nothing else."""

    def describe(self) -> str:
        return "a bool (True or False)"

    def accepts(self, value: Any) -> bool:
        return isinstance(value, (bool, np.bool_))

    def check(self, where: str, value: Any) -> bool:
        if not self.accepts(value):
            raise ValueError(f"{where} must be {self.describe()}, got {value!r}")
        return bool(value)


@dataclass(frozen=True)
class OneOf:
    """Accepted values: one of ``choices`` (compared with ``==``, by type too)."""

    choices: tuple

    def describe(self) -> str:
        return "one of " + ", ".join(repr(c) for c in self.choices)

    def accepts(self, value: Any) -> bool:
        return any(type(value) is type(c) and value == c for c in self.choices)

    def check(self, where: str, value: Any) -> Any:
        if not self.accepts(value):
            raise ValueError(f"{where} must be {self.describe()}, got {value!r}")
        return value
