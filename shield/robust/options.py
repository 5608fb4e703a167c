"""The robust law's options: the one options dataclass, the removed options, and the checks of its inputs.

:class:`RobustOptions` holds the scalar options of :func:`shield.robust.robust_law` (the per-vehicle ones,
``v_max`` and ``non_cooperative``, are arrays over the swarm: :func:`flat_limit`, :func:`flat_mask`), refuses an
unknown engine or certificate, and declares which options each engine and each certificate covers
(:data:`UNCOVERED`). :class:`Certificate` is the interface the two certificates implement
(:mod:`shield.robust.stopping`, :mod:`shield.robust.timed`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

# Candidate fan around a vehicle's heading: 16 directions at full and at half authority,
# as complex factors on the unit heading.
FAN = np.repeat([1.0, 0.5], 16) * np.exp(1j * np.tile(np.arange(16) * np.pi / 8, 2))
#: The candidate fan in space (dim 3; docs/robust-law.md, "In D dimensions"): ``(68, 3)`` directions times authority,
#: as coefficients on the heading's frame (heading, right, up: :func:`shield.robust.compiled.turned_d_kernel`). The
#: planar fan lifted (its 32 entries in the horizontal plane of the frame, in its order), then at full and at half
#: authority two rings of 8 directions 45 degrees above and below it and the two poles (straight up and down along
#: the frame): 34 directions. A fixed, deterministic set that holds every planar candidate (so a vehicle in space
#: keeps every manoeuvre of the plane), the climbs and descents that separate vertically, and leaves no direction
#: farther than about 26 degrees from one of them (tests/test_robust_three_d.py measures it).
FAN_SPACE = np.concatenate([np.stack([FAN.real, -FAN.imag, np.zeros(FAN.size)], axis=-1)] + [
    authority * np.array([[np.cos(elevation) * np.cos(k * np.pi / 4), -np.cos(elevation) * np.sin(k * np.pi / 4),
                           np.sin(elevation)] for elevation in (np.pi / 4, -np.pi / 4) for k in range(8)]
                         + [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]) for authority in (1.0, 0.5)])
#: Floating-point slack on every certificate comparison, m (docs/robust-law.md, "Why it is safe").
SLACK = 1e-9
#: Which implementation runs the law (robust_law's ``engine``).
ENGINES = ("numpy", "compiled")
#: The certificates of ``robust_law(certificate=...)``: the stopping corridors of :mod:`shield.robust.stopping` and
#: the time-aware certificate of :mod:`shield.robust.timed` (the default since 2026-12-24 (commit 8aa497a)).
CERTIFICATES = ("stopping", "timed")
#: The robust law's default certificate (``robust_law``'s ``certificate``; the law ``robust-separating`` keeps
#: ``"stopping"``: :mod:`shield.separating`).
DEFAULT_CERTIFICATE = "timed"
#: What each engine and certificate does not cover: ``(option, value) -> options refused with it``. Every other
#: combination is covered (both engines, both certificates; exact states and received views).
UNCOVERED = {("certificate", "timed"): ()}  # nothing since 2026-12-24 (separate, separate_moving, v_max_z: covered)
#: Options of robust_law that measured worse than the default and were removed from the code on 2026-12-23:
#: name -> what it did. Passing one raises ``ValueError`` (:func:`check_removed_options`).
REMOVED_OPTIONS = {name: f"{what}; removed on 2026-12-23: it measured worse than the default (its figures are in "
                          "docs/robust-selection.md)" for name, what in (
    ("selection", "selection='least-change', the certified input closest to the nominal"),
    ("aim_weight", "least change's weight on the right-of-way aim"),
    ("refine", "least change's bisection steps"),
    ("yield_priority", "the give-way priority by index"),
    ("yield_turn", "the give-way priority's turn"),
    ("horizon", "the early corrections for pairs on a collision course"),
    ("horizon_margin", "the early corrections' miss distance"))}


@dataclass(frozen=True)
class RobustOptions:
    """The robust law's scalar options (:func:`shield.robust.robust_law`'s arguments of the same names).

    Construction refuses an engine or a certificate that does not exist (``ValueError``); :meth:`check_coverage`
    refuses the options an engine or certificate does not cover (:data:`UNCOVERED`).

    Attributes:
        turn: rad; keep_moving: bool; creep_speed, recover_speed: m/s; separate: bool.
        engine: one of :data:`ENGINES`; certificate: one of :data:`CERTIFICATES`.
        separate_moving: bool (:mod:`shield.separation`; off by default).
        ground: the altitude of the ground plane every vehicle keeps, m, or None (none; docs/robust-law.md, "The
            ground plane"): a finite number within :data:`POSITION_RANGE` of 0, in space only (:meth:`check_dim`).
        v_max_z: the env's vertical speed limit, m/s, or None (none; docs/robust-law.md, "A vertical speed limit"):
            a finite speed > 0, in space only, under either certificate, on exact states and received views.
    """

    turn: float
    keep_moving: bool
    creep_speed: float
    recover_speed: float
    separate: bool
    engine: str
    certificate: str
    separate_moving: bool = False
    ground: float | None = None
    v_max_z: float | None = None

    def __post_init__(self):
        if self.engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {self.engine!r}")
        if self.certificate not in CERTIFICATES:
            raise ValueError(f"certificate must be one of {CERTIFICATES}, got {self.certificate!r}")
        object.__setattr__(self, "ground", checked_ground(self.ground))
        if self.v_max_z is not None:
            if isinstance(self.v_max_z, (bool, np.bool_)) or not isinstance(
                    self.v_max_z, (int, float, np.integer, np.floating)) or not 0.0 < float(self.v_max_z) < np.inf:
                raise ValueError(f"robust law: v_max_z must be None or a finite vertical speed > 0 m/s, got "
                                 f"{self.v_max_z!r}")
            object.__setattr__(self, "v_max_z", float(self.v_max_z))

    def check_coverage(self, non_cooperative: bool) -> None:
        """``ValueError`` where the certificate or the engine does not cover ``separate`` or (``non_cooperative``:
        some vehicle is marked) non-cooperative vehicles, or where both are asked for."""
        asked = {"separate": self.separate, "separate_moving": self.separate_moving, "non_cooperative": non_cooperative,
                 "v_max_z": self.v_max_z is not None}
        others = {"certificate": {"stopping": "timed", "timed": "stopping"}, "engine": {"numpy": "compiled",
                                                                                         "compiled": "numpy"}}
        for (option, value), refused in UNCOVERED.items():
            uncovered = [name for name in refused if asked[name]]
            if getattr(self, option) == value and uncovered:
                raise ValueError(f"robust law: {option}={value!r} does not cover {', '.join(uncovered)}; "
                                 f"use {option}={others[option][value]!r} for them")
        if non_cooperative and (self.separate or self.separate_moving):
            name = "separate_moving" if self.separate_moving else "separate"
            raise ValueError(f"robust law: the {name} option does not cover non-cooperative vehicles; "
                             "use one or the other")


    def check_dim(self, dim: int, non_cooperative: bool) -> None:
        """``ValueError`` in one line where an option does not cover vehicles in ``dim`` dimensions
        (:data:`PLANAR_ONLY`, empty since 2026-12-24: in space both certificates run, and under the stopping
        certificate ``separate``, ``separate_moving`` (:mod:`shield.separation`, "In D dimensions") and non-cooperative
        vehicles (docs/robust-law.md, "In D dimensions")); in the plane (dim 2) ``ground``, a plane ``z = ground``, has
        no altitude to keep. ``non_cooperative``: whether some vehicle is marked (both certificates cover
        non-cooperative vehicles in the plane and in space: :mod:`shield.robust.timed`, "Non-cooperative vehicles")."""
        if dim == 2 and self.ground is not None:
            raise ValueError(f"robust law: ground is a plane z = ground and needs dim = 3, got dim = {dim}")
        if dim == 2 and self.v_max_z is not None:
            raise ValueError(f"robust law: v_max_z bounds the vertical speed and needs dim = 3, got dim = {dim}")


#: What the law covers only in the plane (dim 2): :meth:`RobustOptions.check_dim` refuses these at dim 3 (none since
#: 2026-12-24).
PLANAR_ONLY = ()


def aim_coefficients(rotation: complex) -> np.ndarray:
    """The right-of-way aim in the heading's frame (:data:`FAN_SPACE`'s coefficients) for the planar turn factor
    ``rotation`` (:func:`shield.robust.compiled.right_of_way_turn`): ``exp(-i turn)`` is ``cos(turn)`` along the
    heading and ``sin(turn)`` to its right."""
    return np.array([rotation.real, -rotation.imag, 0.0])


class Decision(NamedTuple):
    """What a certificate decides for the flat ``(M,)`` vehicles of one law call."""

    accelerations: np.ndarray  # (M,) complex, the applied inputs, m/s^2
    engaged: np.ndarray  # (M,) bool, where the switching rule chose the input
    threats: np.ndarray  # (M,) int64, threats per vehicle
    regions: Any  # shield.robust.regions.CorridorRegions, or NO_REGIONS


class Certificate(Protocol):
    """One certificate of the robust law (:data:`CERTIFICATES`): the stopping corridors
    (:class:`shield.robust.stopping.StoppingCertificate`) or the time-aware one
    (:class:`shield.robust.timed.TimedCertificate`).

    :meth:`decide` takes the flat complex state of ``B`` batch rows of ``n`` vehicles (``M = B n``): positions
    and velocities (m, m/s), each vehicle's own input ``steer`` (m/s^2, on the disk and speed-limited),
    ``a_max`` ``(M,)`` m/s^2, ``v_max`` (None, a float or ``(M,)`` m/s), the options, and for received views the
    receiver rows (``owners``), the corridors' ``blur`` and ``rho_speed`` and the sets' ``radii``; ``free`` is the
    non-cooperative mask ``(M,)`` or None.
    """

    name: str

    def decide(self, position, velocity, steer, a_max, v_max, n: int, *, d_min: float, dt: float,
               options: RobustOptions, free=None, owners=None, blur=None, rho_speed=None, radii=None) -> Decision:
        ...


def check_removed_options(options) -> None:
    """``ValueError`` naming the first option of ``options`` (names) that was removed (:data:`REMOVED_OPTIONS`)."""
    for name in options:
        if name in REMOVED_OPTIONS:
            raise ValueError(f"robust law: option {name} was removed ({REMOVED_OPTIONS[name]})")


def refusing_removed(law):
    """``law`` that first refuses the options of :data:`REMOVED_OPTIONS` by name (its signature is ``law``'s, and
    its ``removed_options`` attribute lets :func:`shield.filter_accelerations` say so before the call)."""
    @functools.wraps(law)
    def checked(*args, **options):
        check_removed_options(options)
        return law(*args, **options)

    checked.removed_options = REMOVED_OPTIONS
    return checked


#: The largest magnitude of a position coordinate, m, for which the law's floating-point slack (1e-9 m, on every
#: certificate comparison) covers the rounding of the law's own arithmetic and of the env's integration of the
#: positions: one ulp at 1e5 m is 1.5e-11 m, 68 of them to the slack. At the model's bound of 1e9 m
#: (:data:`ca_env.config.POSITION_LIMIT`) one ulp is 1.2e-7 m, and pairs ratcheted inside d_min by rounding (the
#: certified start accepted). The law, its start condition and :func:`shield.robust.compensated_claim` hold within it; the law's
#: entry points refuse positions beyond it (the law is translation-invariant: move the scene nearer the origin).
POSITION_RANGE = 1e5


def check_positions(positions, where: str = "positions") -> None:
    """``ValueError`` naming ``where`` unless every coordinate of ``positions`` is finite and within
    :data:`POSITION_RANGE` of the origin."""
    values = np.asarray(positions, dtype=float)
    worst = np.maximum.reduce(np.abs(values), axis=None, initial=0.0)  # NaN if any is NaN
    if not worst <= POSITION_RANGE:
        if not np.isfinite(values).all():
            raise ValueError(f"robust law: {where} contains NaN or inf")
        raise ValueError(f"robust law: {where} has a coordinate of magnitude {worst:.6g} m, beyond the {POSITION_RANGE:g} m "
                         "within which the law's 1e-9 m slack covers floating-point rounding (shield.robust.POSITION_RANGE); "
                         "translate the scene nearer the origin")


def checked_ground(ground, where: str = "robust law"):
    """The ``ground`` option (docs/robust-law.md, "The ground plane") as None or a float altitude, m; ``ValueError``
    naming ``where``'s ``ground`` unless it is None or a finite number within :data:`POSITION_RANGE` of 0 (where the
    law's slack covers rounding)."""
    if ground is None:
        return None
    if isinstance(ground, (bool, np.bool_)) or not isinstance(ground, (int, float, np.integer, np.floating)):
        raise ValueError(f"{where}: ground must be None (no ground plane) or an altitude, m, got {ground!r}")
    if not abs(float(ground)) <= POSITION_RANGE:  # NaN included
        raise ValueError(f"{where}: ground must be a finite altitude within {POSITION_RANGE:g} m of 0 "
                         f"(shield.robust.POSITION_RANGE), got {ground!r}")
    return float(ground)


def per_vehicle(name: str, values: np.ndarray, vehicles: tuple) -> np.ndarray:
    """``values`` broadcast to the ``vehicles`` shape ``(..., N)``, flat; ``ValueError`` naming ``name`` unless it has
    one value per vehicle: its last axis N, its other axes broadcasting (a length-1 sequence for N > 1 is refused,
    not broadcast to every vehicle)."""
    if values.ndim > len(vehicles) or values.shape[-1] != vehicles[-1]:
        raise ValueError(f"robust law: {name} has shape {values.shape}, expected a scalar or one value per vehicle "
                         f"(shape (..., {vehicles[-1]}) broadcasting to {vehicles})")
    try:
        return np.broadcast_to(values, vehicles).reshape(-1)
    except ValueError:
        raise ValueError(f"robust law: {name} has shape {values.shape}, expected a scalar or one value per vehicle "
                         f"(broadcasting to {vehicles})") from None


def flat_limit(v_max, vehicles):
    """``v_max`` as None, a float, or flat ``(M,)`` over the ``vehicles`` shape; ``ValueError`` naming ``v_max`` for
    a value that is not a finite positive speed or a wrong shape (:func:`per_vehicle`)."""
    if v_max is None:
        return None
    try:
        limit = np.asarray(v_max, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"robust law: v_max must be None, a speed or one speed per vehicle (m/s), got {v_max!r}") from None
    if not (np.isfinite(limit).all() and (limit > 0.0).all()):
        raise ValueError(f"robust law: v_max must be finite and > 0 m/s (each vehicle's), got {v_max!r}")
    if limit.ndim == 0:
        return float(limit)
    return per_vehicle("v_max", limit, vehicles)


def flat_mask(mask, vehicles):
    """The ``non_cooperative`` option as a flat ``(M,)`` bool mask over the ``vehicles`` shape, or None when it is
    None or marks no vehicle (then the law's outputs are exactly those without it). One bool marks every vehicle
    (the option's documented form); a sequence needs one bool per vehicle (:func:`per_vehicle`)."""
    if mask is None:
        return None
    values = np.asarray(mask)
    if values.dtype != bool:
        raise ValueError(f"robust law: non_cooperative must be bools (one per vehicle), got dtype {values.dtype}")
    flat = np.broadcast_to(values, vehicles).reshape(-1) if values.ndim == 0 else per_vehicle(
        "non_cooperative", values, vehicles)
    return flat if flat.any() else None

