"""The value every shield law returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ShieldResult:
    """Output of :func:`shield.filter_accelerations`.

    Attributes:
        accelerations: ``(..., N, 2)`` applied accelerations, m/s^2, ``|a_i| <= a_max_i``.
        active: ``(..., N)`` bool, True where the law overrode the nominal acceleration.
        threats: ``(..., N)`` int, number of neighbours whose avoid set the vehicle is in.
        nominal: ``(..., N, 2)`` the nominal (proposed) accelerations after projection onto
            the disk ``|a| <= a_max``, m/s^2.
    """

    accelerations: np.ndarray
    active: np.ndarray
    threats: np.ndarray
    nominal: np.ndarray

    @property
    def correction(self) -> np.ndarray:
        """``(..., N)`` magnitude of the override ``|applied - proposed|``, m/s^2."""
        return np.linalg.norm(self.accelerations - self.nominal, axis=-1)
