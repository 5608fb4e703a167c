"""The regions the robust law tested, to draw (:attr:`shield.ShieldResult.regions`): each threatened vehicle's
corridor on exact states (:class:`CorridorRegions`), and as each receiver believes them on received views
(:class:`ViewRegions`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from shield.result import CapsuleRegions

if TYPE_CHECKING:
    from shield.robust.stopping import State

#: The regions of a law call that tested none.
NO_REGIONS = CapsuleRegions.empty()


@dataclass(frozen=True)
class CorridorRegions:
    """The regions the law tested, to draw: each threatened vehicle's corridor ``W_i`` widened
    by ``d_min / 2 + rho_i``.

    Two such capsules overlap exactly when ``segment_distance(W_i, W_j) < d_min + rho_i +
    rho_j``, i.e. when the pair is in the avoid set ``A_ij``. The law keeps references to
    arrays it computed anyway; :meth:`select` builds the outlines only when asked.

    Attributes:
        state: the law's flat per-vehicle arrays.
        k, l: ``(P,)`` flat indices of the threat pairs.
        threats: ``(M,)`` threats per vehicle.
        n: vehicles per batch row.
        d_min: m.
    """

    state: State
    k: np.ndarray
    l: np.ndarray
    threats: np.ndarray
    n: int
    d_min: float

    def capsules(self) -> CapsuleRegions:
        """The corridors as :class:`shield.result.CapsuleRegions` for the whole batch."""
        owners = np.flatnonzero(self.threats)
        as_vectors = lambda values: np.stack([values.real, values.imag], axis=-1)  # noqa: E731
        n, state = self.n, self.state
        return CapsuleRegions(owners // n, as_vectors(state.position[owners]), as_vectors(state.corridor_end[owners]),
                              0.5 * self.d_min + state.rho[owners], self.k // n,
                              np.stack([self.k % n, self.l % n], axis=-1))

    def select(self, copy: int) -> tuple[list[np.ndarray], np.ndarray]:
        """``(outlines, pairs)`` of batch row ``copy`` (see :attr:`shield.ShieldResult.regions`)."""
        return self.capsules().select(copy)


@dataclass(frozen=True)
class ViewRegions:
    """The regions :func:`shield.robust.robust_view_law` tested, to draw: in copy b, each threatened
    vehicle i's own corridor (exact) and the corridors of its threats as i believes them
    (drawn from j's extrapolated message), each widened by ``d_min / 2 + rho + blur``
    (``blur`` 0 for i's own), so that two capsules of one view overlap exactly when i counts
    the pair as a threat. A neighbour threatened by several vehicles appears once per view.

    Attributes:
        rows: the :class:`CorridorRegions` over receiver rows ``(b, i)`` (row ``b N + i``).
        blur: ``(M,)`` m, or None (no compensation).
    """

    rows: CorridorRegions
    blur: np.ndarray | None

    def capsules(self) -> CapsuleRegions:
        """The corridors as :class:`shield.result.CapsuleRegions`, copy by copy (rows ``b N .. b N + N - 1`` of copy b)."""
        regions, n = self.rows, self.rows.n
        owners = np.flatnonzero(regions.threats)
        as_vectors = lambda values: np.stack([values.real, values.imag], axis=-1)  # noqa: E731
        radius = 0.5 * regions.d_min + regions.state.rho[owners] + (0.0 if self.blur is None else self.blur[owners])
        return CapsuleRegions(owners // n // n, as_vectors(regions.state.position[owners]),
                              as_vectors(regions.state.corridor_end[owners]), radius, regions.k // n // n,
                              np.stack([regions.k % n, regions.l % n], axis=-1))

    def select(self, copy: int) -> tuple[list[np.ndarray], np.ndarray]:
        """``(outlines, pairs)`` of copy ``copy`` (see :attr:`shield.ShieldResult.regions`); pairs ``(i, j)``: i's threats."""
        return self.capsules().select(copy)
