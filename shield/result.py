"""The value every shield law returns, and the avoid regions it tested."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ca_env.dynamics import project_to_disk, vector_length


@dataclass(frozen=True)
class CapsuleRegions:
    """Capsule-shaped avoid regions a law tested, in world coordinates, for a whole batch.

    A capsule is every point within ``radius`` of the segment ``[start, end]``. Leading
    batch axes are flattened: ``copy`` names the batch row of each capsule and of each
    threat pair, and vehicle indices are local to their row.

    Attributes:
        copy: ``(C,)`` int, batch row of each capsule.
        start, end: ``(C, 2)`` segment ends, m.
        radius: ``(C,)`` m.
        pair_copy: ``(P,)`` int, batch row of each threat pair.
        pairs: ``(P, 2)`` int ``(i, j)``: vehicle ``i`` is in an avoid set with ``j``.
    """

    copy: np.ndarray
    start: np.ndarray
    end: np.ndarray
    radius: np.ndarray
    pair_copy: np.ndarray
    pairs: np.ndarray

    @classmethod
    def empty(cls) -> "CapsuleRegions":
        """No regions (nothing was near enough to test)."""
        none = np.zeros(0, dtype=np.int64)
        return cls(none, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), none, np.zeros((0, 2), dtype=np.int64))

    def select(self, copy: int) -> tuple[list[np.ndarray], np.ndarray]:
        """``(outlines, pairs)`` of batch row ``copy``: ``(M, 2)`` polygons (m) and ``(P, 2)`` pairs."""
        from ca_env.rendering import capsule_polygons

        mine = self.copy == copy
        polygons = capsule_polygons(self.start[mine], self.end[mine], self.radius[mine])
        return list(polygons), self.pairs[self.pair_copy == copy]


@dataclass(frozen=True)
class ShieldResult:
    """Output of :func:`shield.filter_accelerations`.

    Attributes:
        accelerations: ``(..., N, 2)`` applied accelerations, m/s^2, ``|a_i| <= a_max_i``.
        active: ``(..., N)`` bool, True exactly where the applied acceleration differs from
            the (projected) nominal one: the law overrode it.
        threats: ``(..., N)`` int, number of neighbours whose avoid set the vehicle is in.
        nominal: ``(..., N, 2)`` the nominal (proposed) accelerations after projection onto
            the disk ``|a| <= a_max``, m/s^2.
        regions: the avoid regions the law tested: an object with ``select(copy) ->
            (outlines, pairs)`` giving, for batch row ``copy`` (leading axes flattened), the
            world-coordinate outlines ``(M, 2)`` of the regions that made a vehicle a threat
            and the threat pairs ``(P, 2)`` (both empty when nothing was near). Laws build it
            from arrays they computed anyway; outlines are made only when ``select`` is
            called (for drawing).
        engaged: ``(..., N)`` bool or None: where the law's switching rule chose the input,
            whether or not it differs from the nominal (the robust law's right-of-way rule
            for slow threatened vehicles may choose the nominal itself). None for laws
            where that is ``active``.
        counters: the law's own failure counters for this step, ``{name: (..., N) int}``
            (for example ``orca_projection_binds``, ``cbf_infeasible``), or None for a law
            that keeps none; :class:`ca_env.episode.EpisodeTally` sums them into the
            episode metrics.
    """

    accelerations: np.ndarray
    active: np.ndarray
    threats: np.ndarray
    nominal: np.ndarray
    regions: Any = None
    engaged: np.ndarray | None = None
    counters: Mapping[str, np.ndarray] | None = None

    @property
    def correction(self) -> np.ndarray:
        """``(..., N)`` magnitude of the override ``|applied - proposed|``, m/s^2."""
        return vector_length(self.accelerations - self.nominal)

    @classmethod
    def from_accelerations(cls, accelerations, nominal_accelerations, a_max, *, threats=None,
                           counters: Mapping[str, np.ndarray] | None = None) -> "ShieldResult":
        """The result of a law that chose ``accelerations``: the helper for a user's law.

        Both arrays are projected onto ``|a| <= a_max``; ``active`` is where the applied
        acceleration differs from the projected nominal one.

        Args:
            accelerations: ``(..., N, 2)`` the law's accelerations, m/s^2.
            nominal_accelerations: ``(..., N, 2)`` the nominal ones the law was given, m/s^2.
            a_max: scalar or ``(..., N)`` m/s^2.
            threats: ``(..., N)`` int, or None: 1 where active, else 0.
            counters: the law's own failure counters, ``{name: (..., N) int}``, or None.
        """
        nominal = project_to_disk(np.asarray(nominal_accelerations, dtype=float), a_max)
        applied = project_to_disk(np.asarray(accelerations, dtype=float), a_max)
        if applied.shape != nominal.shape:
            raise ValueError(f"accelerations has shape {applied.shape}, expected {nominal.shape} like "
                             f"nominal_accelerations")
        active = np.any(applied != nominal, axis=-1)
        threats = active.astype(np.int64) if threats is None else np.asarray(threats, dtype=np.int64)
        return cls(applied, active, threats, nominal, CapsuleRegions.empty(), counters=counters)
