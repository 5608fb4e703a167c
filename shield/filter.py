"""Functional entry point: one call that filters a batch, and the shield object (the laws: :mod:`shield.registry`)."""

from __future__ import annotations

import inspect
import math
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from ca_env.config import (
    A_MAX_RANGE, D_MIN_RANGE, DT_RANGE, NOMINAL_LIMIT, POSITION_LIMIT, VELOCITY_LIMIT, Flag, Range, exact_key,
    real_array, within_bound,
)
from ca_env.dynamics import project_to_disk
from shield.geometry import pair_mask
from shield.registry import (  # noqa: F401 -- the registries' read-only views, here as before
    CERTIFIED_STARTS, LAW_N_AGENTS, LAW_OPTIONS, LAW_REQUIRES, LAWS, PEER_LAWS, LawSpec, check_law_dim, is_builtin,
    law_function, law_spec,
)
from shield.result import CapsuleRegions, ShieldResult


_NO_REGIONS = CapsuleRegions.empty()


def passthrough(positions, velocities, nominal_accelerations, *, d_min, a_max, dt) -> ShieldResult:
    """Law ``"none"``: the nominal accelerations, projected onto ``|a| <= a_max``."""
    nominal = project_to_disk(nominal_accelerations, a_max)
    shape = nominal.shape[:-1]
    return ShieldResult(nominal, np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.int64), nominal, _NO_REGIONS)


_D_MIN = Range(D_MIN_RANGE[0], D_MIN_RANGE[1], low_open=True, high_open=False, unit="m")
_DT = Range(DT_RANGE[0], DT_RANGE[1], low_open=False, high_open=False, unit="s")
_A_MAX = Range(A_MAX_RANGE[0], A_MAX_RANGE[1], low_open=False, high_open=False, unit="m/s^2")
_ARRAY_INPUTS = (("positions", POSITION_LIMIT, "m"), ("velocities", VELOCITY_LIMIT, "m/s"),
                 ("nominal_accelerations", NOMINAL_LIMIT, "m/s^2"))
_ARRAY_NAMES = tuple(name for name, _, _ in _ARRAY_INPUTS)
_POSITION_BOUND, _VELOCITY_BOUND, _NOMINAL_BOUND = (float(limit) for _, limit, _ in _ARRAY_INPUTS)


def _check_options(law: str, spec: LawSpec, options: Mapping[str, Any]) -> None:
    """``ValueError`` naming the law and option for an unknown option or a bad value.

    Options declared in the law's :class:`LawSpec` are checked against their check; an option
    the law's function takes but the spec does not declare passes unchecked (a test keeps the
    built-in specs and functions in step).
    """
    names, any_option = spec.accepted_options
    accepted = sorted(names)
    unknown = sorted((name for name in options if name not in names), key=repr)
    if unknown and not any_option:
        removed = getattr(spec.law_function, "removed_options", {})  # options a law has dropped, by name
        for name in unknown:
            if name in removed:
                raise ValueError(f"shield law {law!r}: option {name} was removed ({removed[name]})")
        if not accepted:
            raise ValueError(f"law {law!r} takes no options, got {unknown}")
        raise ValueError(f"shield law {law!r}: unexpected keyword option(s) {unknown}; accepted: {', '.join(accepted)}")
    for name, value in options.items():
        check = spec.options.get(name)
        if check is not None:
            check.check(f"shield law {law!r}: option {name}", value)


def _within_bounds(positions, velocities, nominal, a_max, position_limit, velocity_limit, nominal_limit, a_low,
                   a_high):  # pragma: no cover - compiled by _bounds_kernel
    # Whether every coordinate is within its limit and every a_max within [a_low, a_high], NaN failing (the predicate
    # of within_bound and of _checked_arrays' a_max test), over flat float64 arrays: one pass, no numpy reduction.
    for k in range(positions.size):
        if not abs(positions[k]) <= position_limit:
            return False
    for k in range(velocities.size):
        if not abs(velocities[k]) <= velocity_limit:
            return False
    for k in range(nominal.size):
        if not abs(nominal[k]) <= nominal_limit:
            return False
    for k in range(a_max.size):
        if not (a_max[k] >= a_low and a_max[k] <= a_high):
            return False
    return True


_BOUNDS_KERNEL: list = []
_FLOAT64 = np.dtype(np.float64)


def _bounds_kernel():
    """:func:`_within_bounds` compiled (numba, machine code cached on disk where numba can write), on first use."""
    if not _BOUNDS_KERNEL:
        import numba

        try:
            _BOUNDS_KERNEL.append(numba.njit(cache=True)(_within_bounds))
        except RuntimeError:  # no writable cache location: compile each time
            _BOUNDS_KERNEL.append(numba.njit(_within_bounds))
    return _BOUNDS_KERNEL[0]


def _accepted_arrays(positions, velocities, nominal_accelerations, a_max):
    """``(positions, velocities, nominal_accelerations, a_max)`` as :func:`_checked_arrays` returns them where one
    compiled pass accepts them, else None (then :func:`_checked_arrays`' own checks decide, and name the input).

    Only the common case, which those checks return unchanged: float64 arrays, C-contiguous and writeable (one
    compiled signature), of the shapes they accept, ``a_max`` of shape ``(..., N)``; and only where numba is already
    loaded (a law that compiles loaded it: ``import shield`` and the paper's laws do not load it). The pass tests the
    same predicate as the checks (every ``|x|`` within its limit, each ``a_max`` in :data:`A_MAX_RANGE`, NaN
    failing), so it accepts exactly what they accept; it only skips their dozen numpy calls.
    """
    if "numba" not in sys.modules:
        return None
    for array in (positions, velocities, nominal_accelerations, a_max):
        # float64 in native byte order: numpy's own descriptor, or an equal one of another identity (an unpickled
        # array's); flags once, since each access builds a flags object
        if type(array) is not np.ndarray or (array.dtype is not _FLOAT64 and array.dtype != _FLOAT64):
            return None
        flags = array.flags
        if not (flags.c_contiguous and flags.writeable):
            return None
    shape = positions.shape
    if (positions.ndim < 2 or shape[-1] not in (2, 3) or positions.size == 0 or velocities.shape != shape
            or nominal_accelerations.shape != shape or a_max.shape != shape[:-1]):
        return None
    if not _bounds_kernel()(positions.reshape(-1), velocities.reshape(-1), nominal_accelerations.reshape(-1),
                            a_max.reshape(-1), _POSITION_BOUND, _VELOCITY_BOUND, _NOMINAL_BOUND, A_MAX_RANGE[0],
                            A_MAX_RANGE[1]):
        return None
    return positions, velocities, nominal_accelerations, a_max


def _checked_arrays(positions, velocities, nominal_accelerations, a_max):
    """The array inputs of :func:`filter_accelerations` as float arrays, or ``ValueError`` naming the input."""
    accepted = _accepted_arrays(positions, velocities, nominal_accelerations, a_max)
    if accepted is not None:
        return accepted
    names = _ARRAY_NAMES
    arrays = (real_array(names[0], positions), real_array(names[1], velocities),
              real_array(names[2], nominal_accelerations))
    positions = arrays[0]
    shape = positions.shape
    if positions.ndim < 2 or shape[-1] not in (2, 3):
        raise ValueError(f"positions must have shape (..., N, 2) or, in space, (..., N, 3), got {shape}")
    if positions.size == 0:
        raise ValueError(f"positions has shape {shape}: need at least one vehicle in at least one copy "
                         f"(N >= 1, every batch axis >= 1)")
    if arrays[1].shape != shape or arrays[2].shape != shape:
        for (name, _, _), array in zip(_ARRAY_INPUTS[1:], arrays[1:]):
            if array.shape != shape:
                raise ValueError(f"{name} has shape {array.shape}, expected {shape} like positions")
    for (name, limit, unit), array in zip(_ARRAY_INPUTS, arrays):
        within_bound(name, array, limit, unit)
    a_max = real_array("a_max", a_max)
    vehicles = positions.shape[:-1]
    if a_max.shape != vehicles:
        try:
            a_max = np.broadcast_to(a_max, vehicles)
        except ValueError:
            raise ValueError(f"a_max has shape {a_max.shape}, expected a scalar or shape {vehicles} (one value per "
                             f"vehicle, or any shape broadcasting to it), for positions of shape {positions.shape}") from None
    # The extremes decide (NaN makes both tests False); the offending value is looked up only on failure.
    if not (A_MAX_RANGE[0] <= np.minimum.reduce(a_max, axis=None) and np.maximum.reduce(a_max, axis=None) <= A_MAX_RANGE[1]):
        inside = (a_max >= A_MAX_RANGE[0]) & (a_max <= A_MAX_RANGE[1])  # False for NaN
        raise ValueError(f"a_max must be finite, each {_A_MAX.describe()}, got {float(a_max[~inside].flat[0])!r}")
    return (*arrays, a_max)


def filter_accelerations(
    positions: np.ndarray,
    velocities: np.ndarray,
    nominal_accelerations: np.ndarray,
    *,
    d_min: float,
    a_max: np.ndarray | float,
    dt: float,
    law: str = "robust",
    **options: Any,
) -> ShieldResult:
    """Replace nominal accelerations by collision-avoiding ones where a law requires it.

    Args:
        positions: ``(..., N, D)`` m: D = 2 (the plane), or 3 (space) for a law whose ``LawSpec.dims`` has 3.
        velocities: ``(..., N, D)`` m/s.
        nominal_accelerations: ``(..., N, D)`` m/s^2 proposed by the policy.
        d_min: minimum separation, m.
        a_max: scalar or ``(..., N)`` acceleration bound, m/s^2.
        dt: control period, s.
        law: a name of :data:`LAWS`: ``"none"``, ``"two-vehicle"`` (N = 2 only),
            ``"many-vehicle"``, ``"robust"``, the peer filters ``"cbf"`` (safety barrier
            certificates, :mod:`shield.cbf`) and ``"orca"`` (RVO2, :mod:`shield.orca`,
            extra ``peers``), or a name given to :func:`shield.register_law`; or a user's law as
            ``"module:function"`` (a :class:`shield.LawSpec` or a law function, :mod:`shield.registry`).
        **options: passed to the law (e.g. ``alpha_mode`` or ``combination``); the accepted
            ones and their values are the law's ``LawSpec.options`` (:data:`LAW_OPTIONS`).

    Every input is checked here, once, before the law runs. The arrays must hold real
    numbers (ints or floats; bools and complex numbers are refused), have the shapes above
    with ``N >= 1``, and stay within the model's magnitude bounds
    (:mod:`ca_env.config`): each coordinate ``|p| <= 1e9`` m, ``|v| <= 1e6`` m/s,
    ``|nominal| <= 1e9`` m/s^2, and ``1e-6 <= a_max <= 1e6`` m/s^2, ``1e-6 <= dt <= 1e3`` s,
    ``0 < d_min <= 1e6`` m (real numbers, not bools). Every law's arithmetic is a low-degree
    polynomial or ratio of these (``v^2 / a``, ``a dt^2``, ``v / dt``, ``|p| / window``), so
    within the bounds nothing comes near float overflow; beyond them a law could overflow
    (``|v| ~ 1e154`` squares to inf) and return NaN or fail deep inside numpy. A user's law's
    output is checked too: a :class:`ShieldResult` of the right shapes, finite, within ``a_max``.

    Returns:
        A :class:`ShieldResult`; its accelerations are finite and within ``a_max``.

    Raises:
        ValueError: unknown law or option, a bad option value (naming the law and option),
            non-numeric, bool or complex arrays, mismatched shapes, N = 0, a non-finite or
            out-of-bounds value, a bad ``d_min``/``dt``, or a user's law that returned a bad result.
    """
    spec, implementation = _checked_law(law, d_min, dt, options)
    return _filter(implementation, law, spec, positions, velocities, nominal_accelerations, a_max, d_min, dt, options)


#: The built-in laws' accepted inputs of :func:`_checked_law`: ``exact_key(law, d_min, dt, options) -> spec``. The
#: checks are pure functions of these values, so an input accepted once is accepted again without them (a refused
#: one is never stored: it is checked, and refused, every time).
_ACCEPTED: dict[tuple, LawSpec] = {}
#: The most entries :data:`_ACCEPTED` keeps (a caller sweeping options empties it, not grows it without bound).
_ACCEPTED_SIZE = 256


def _checked_law(law: str, d_min, dt, options: Mapping[str, Any]) -> tuple[LawSpec, Callable[..., ShieldResult]]:
    """The law's spec and function, once its options, ``d_min`` and ``dt`` are checked (``ValueError`` otherwise).

    A built-in law's options, ``d_min`` and ``dt`` that passed these checks before, exactly (:func:`exact_key`: same
    types, same bits) and for the same spec, are not checked again.
    """
    spec = law_spec(law)
    key = exact_key((law, d_min, dt, *options, *options.values())) if is_builtin(law) else None
    if key is not None and _ACCEPTED.get(key) is spec:
        return spec, spec.law_function
    implementation = spec.law_function
    _check_options(law, spec, options)
    _D_MIN.check("d_min", d_min)
    _DT.check("dt", dt)
    if key is not None:
        if len(_ACCEPTED) >= _ACCEPTED_SIZE:
            _ACCEPTED.clear()
        _ACCEPTED[key] = spec
    return spec, implementation


#: Slack on a user's law's ``|a| <= a_max`` (relative): rounding of a projection onto the disk.
_A_MAX_SLACK = 1e-9


def _checked_result(law: str, result: Any, shape: tuple[int, ...], a_max: np.ndarray) -> ShieldResult:
    """A user's law's result, or ``ValueError`` naming the law: never a NaN or an out-of-bounds input passed on."""
    if not isinstance(result, ShieldResult):
        raise ValueError(f"shield law {law!r} returned {type(result).__name__}, not a ShieldResult "
                         f"(ShieldResult.from_accelerations builds one)")
    for name, expected in (("accelerations", shape), ("nominal", shape), ("active", shape[:-1]),
                           ("threats", shape[:-1])):
        value = np.shape(getattr(result, name))
        if value != expected:
            raise ValueError(f"shield law {law!r} returned {name} of shape {value}, expected {expected}")
    accelerations = np.asarray(result.accelerations)
    if accelerations.dtype.kind not in "fiu" or not np.all(np.isfinite(accelerations)):
        raise ValueError(f"shield law {law!r} returned non-finite or non-numeric accelerations")
    if np.any(np.sqrt(np.sum(accelerations * accelerations, axis=-1)) > a_max * (1.0 + _A_MAX_SLACK)):
        raise ValueError(f"shield law {law!r} returned accelerations beyond a_max")
    return result


def _filter(implementation, law, spec, positions, velocities, nominal_accelerations, a_max, d_min, dt,
            options) -> ShieldResult:
    """Check the arrays, then run the (already checked) law."""
    positions, velocities, nominal_accelerations, a_max = _checked_arrays(positions, velocities, nominal_accelerations, a_max)
    check_law_dim(law, positions.shape[-1], spec)
    builtin = is_builtin(law)
    if not builtin and spec.n_agents is not None and positions.shape[-2] != spec.n_agents:
        raise ValueError(f"shield law {law!r} is defined for N = {spec.n_agents} only, got positions of shape "
                         f"{positions.shape} (N = {positions.shape[-2]})")
    try:
        result = implementation(positions, velocities, nominal_accelerations, d_min=d_min, a_max=a_max, dt=dt, **options)
    except TypeError as error:
        if "unexpected keyword" in str(error):
            raise ValueError(f"shield law {law!r}: {error}") from None
        raise
    return result if builtin else _checked_result(law, result, positions.shape, a_max)


@dataclass(frozen=True)
class Shield:
    """A law with its parameters, as the callable that every stepping path takes.

    ``shield(positions, velocities, nominal, a_max)`` is :func:`filter_accelerations` with
    this law, ``d_min``, ``dt`` and options: the form :func:`ca_env.episode.shielded_step`,
    the SB3 adapter and the PettingZoo wrapper expect. The law, its options, ``d_min`` and
    ``dt`` are checked once, here; each call checks only the arrays.

    With communication and sensing conditions on (``EnvConfig.has_conditions``),
    :func:`ca_env.episode.shielded_step` calls :meth:`filter_view` instead: each vehicle's
    law sees only its received view (:class:`ca_env.comms.ReceivedView`).

    Args:
        law: a name of :data:`LAWS` (built in, or given to :func:`shield.register_law`), or a
            user's law as ``"module:function"`` (:mod:`shield.registry`).
        d_min: minimum separation, m.
        dt: control period, s.
        options: keyword options of the law.
        compensate: in :meth:`filter_view`, whether a law with a view law (``LawSpec.view_law``:
            ``robust``) treats each neighbour through the set its message allows
            (:func:`shield.robust.robust_view_law`); False takes messages as exact current states
            (for comparison). Other laws never compensate.
        dim: D, the dimension of the vehicles it filters (``EnvConfig.dim``): 2, or 3 for a law whose
            ``LawSpec.dims`` has 3.

    Raises:
        ValueError: unknown law or option, bad ``d_min``/``dt``, or a law not defined in ``dim`` dimensions
            (checked at construction).
    """

    law: str
    d_min: float
    dt: float
    options: Mapping[str, Any] = field(default_factory=dict)
    compensate: bool = True
    dim: int = 2

    def __post_init__(self) -> None:
        Flag().check("Shield.compensate", self.compensate)
        if not isinstance(self.options, Mapping):
            raise ValueError(f"shield options must be a dict, got {type(self.options).__name__}")
        object.__setattr__(self, "options", dict(self.options))
        spec, implementation = _checked_law(self.law, self.d_min, self.dt, self.options)
        if self.dim not in (2, 3) or isinstance(self.dim, bool):
            raise ValueError(f"Shield.dim must be 2 or 3, got {self.dim!r}")
        check_law_dim(self.law, self.dim, spec)
        object.__setattr__(self, "spec", spec)
        object.__setattr__(self, "_implementation", implementation)
        # Fail now, not at the first step, for a bad law, option, d_min or dt: a dry run on
        # vehicles at rest, far apart: the law's one N, else two (every law accepts N = 2), or
        # as many as a per-vehicle option (a sequence, e.g. robust's v_max) lists.
        n = spec.n_agents or max([len(value) for value in self.options.values() if isinstance(value, (tuple, list))] + [2])
        # Within 1e4 m of the origin, inside every law's position range (the robust law's is 1e5 m: a mask of 64
        # vehicles 2 km apart was refused there).
        spacing = (min(1e3 * self.d_min, POSITION_LIMIT / max(n - 1, 1), 1e4 / max(n - 1, 1))
                   if math.isfinite(self.d_min) else 0.0)
        rest = np.stack([spacing * np.arange(n)] + [np.zeros(n)] * (self.dim - 1), axis=-1)
        self(rest, np.zeros((n, self.dim)), np.zeros((n, self.dim)), np.ones(n))

    @classmethod
    def for_config(cls, law: str, config, compensate: bool = True, **options: Any) -> "Shield":
        """The shield for an :class:`ca_env.EnvConfig`'s ``d_min``, ``dt`` and ``dim``, with the options the law's
        ``LawSpec.bind`` takes from the config (``options`` named here take precedence): the ``robust``
        law gets the env's ``v_max``, so that it certifies what the vehicles fly, and, with exact states
        (no communication and sensing conditions), the env's non-cooperative mask as its
        ``non_cooperative`` option (docs/robust-law.md, "Non-cooperative vehicles")."""
        spec = law_spec(law)
        dim = getattr(config, "dim", 2)
        check_law_dim(law, dim, spec)  # before bind: a planar law's options may not fit a 3-D config
        if spec.bind is not None:
            options = dict(spec.bind(config, dict(options)))
        # With a separation ellipsoid (EnvConfig.d_min_z) the law keeps the ball that holds it, radius
        # max(d_min, d_min_z): conservative, and what every law that keeps a ball apart can honour.
        d_min = getattr(config, "separation_radius", config.d_min)
        return cls(law, d_min, config.dt, options, compensate, dim)

    def filter_view(self, view, nominal_accelerations, a_max) -> ShieldResult:
        """Filter a batch where each vehicle knows only its received view.

        Args:
            view: a :class:`ca_env.comms.ReceivedView` over ``(B, N, N)`` receivers x senders.
            nominal_accelerations: ``(B, N, D)`` m/s^2.
            a_max: ``(B, N)`` m/s^2 (every vehicle knows every bound).

        Returns:
            A :class:`ShieldResult` over ``(B, N)``: vehicle i's output is the law's output for
            vehicle i on i's view. A law with a view law (``LawSpec.view_law``; ``robust``:
            :func:`shield.robust.robust_view_law`) runs it, forming only each receiver's own pairs;
            the other laws run on the views as a batch of ``B N`` swarms and keep each receiver's own row.
        """
        positions = real_array("view positions", view.positions)
        velocities = real_array("view velocities", view.velocities)
        nominal = real_array("nominal_accelerations", nominal_accelerations)
        b, n = nominal.shape[:2]
        d = nominal.shape[-1] if nominal.ndim == 3 else 2
        if positions.shape != (b, n, n, d) or velocities.shape != positions.shape:
            raise ValueError(f"view positions/velocities have shapes {positions.shape}/{velocities.shape}, expected "
                             f"{(b, n, n, d)} for nominal accelerations of shape {nominal.shape}")
        check_law_dim(self.law, d, self.spec)
        view_law = self.spec.resolved("view_law")
        if view_law is not None:
            view_check = self.spec.resolved("view_check")
            if view_check is not None:
                view_check(b, n)  # before the checks below copy the views
            _checked_arrays(positions.reshape(b * n, n, d), velocities.reshape(b * n, n, d),
                            np.broadcast_to(nominal[:, None], (b, n, n, d)).reshape(b * n, n, d),
                            np.broadcast_to(np.asarray(a_max, dtype=float)[:, None], (b, n, n)).reshape(b * n, n))
            return view_law(positions, velocities, view.ages, nominal, d_min=self.d_min, a_max=a_max,
                            dt=self.dt, position_noise=view.position_noise,
                            velocity_noise=view.velocity_noise, compensate=self.compensate, **self.options)
        a = np.broadcast_to(np.asarray(a_max, dtype=float), (b, n))
        rows = self(positions.reshape(b * n, n, d), velocities.reshape(b * n, n, d),
                    np.broadcast_to(nominal[:, None], (b, n, n, d)).reshape(b * n, n, d),
                    np.broadcast_to(a[:, None], (b, n, n)).reshape(b * n, n))
        owners = np.arange(b * n) * n + np.tile(np.arange(n), b)
        pick = lambda values: np.asarray(values).reshape((b * n * n,) + np.shape(values)[2:])[owners].reshape(  # noqa: E731
            (b, n) + np.shape(values)[2:])
        engaged = None if rows.engaged is None else pick(rows.engaged)
        counters = None if rows.counters is None else {name: pick(values) for name, values in rows.counters.items()}
        return ShieldResult(pick(rows.accelerations), pick(rows.active), pick(rows.threats), pick(rows.nominal),
                            _NO_REGIONS, engaged=engaged, counters=counters)

    def __call__(self, positions, velocities, nominal_accelerations, a_max) -> ShieldResult:
        return _filter(self._implementation, self.law, self.spec, positions, velocities, nominal_accelerations, a_max,
                       self.d_min, self.dt, self.options)

    def uncertified_pairs(self, positions, velocities, a_max) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The pairs outside the law's certified start condition (``LawSpec.certified_start``), as
        ``(copy, i, j)`` int arrays (``i < j``, sorted; ``copy`` indexes the flattened batch axes of
        ``positions`` ``(..., N, 2)``), or None for a law that states none. :func:`ca_env.episode.check_starts`
        enforces it; it needs no ``N x N`` array for ``robust`` (swarm scale)."""
        condition = self.spec.resolved("certified_start")
        if condition is None:
            return None
        # The condition takes those of the shield's options it names (robust's non_cooperative option
        # changes its start condition: the invariant against rays); an unset (None) one is left out.
        parameters = inspect.signature(condition).parameters
        extra = {name: value for name, value in self.options.items()
                 if name in parameters and name not in ("positions", "velocities", "d_min", "a_max", "dt")
                 and value is not None}
        return condition(positions, velocities, d_min=self.d_min, a_max=a_max, dt=self.dt, **extra)

    def certified_start(self, positions, velocities, a_max) -> np.ndarray | None:
        """``(..., N, N)`` bool: the law's certified start condition per pair (:meth:`uncertified_pairs`
        as a matrix), or None for a law that states none."""
        pairs = self.uncertified_pairs(positions, velocities, a_max)
        if pairs is None:
            return None
        positions = np.asarray(positions)
        return pair_mask(positions.shape[:-2], positions.shape[-2], pairs)
