"""The shield law registry: one :class:`LawSpec` per law, and the public plug-in API.

A law is a function ``f(positions, velocities, nominal_accelerations, *, d_min, a_max, dt, **options)
-> ShieldResult`` (shapes and units: :func:`shield.filter_accelerations`) plus what the rest of the
package needs to know about it: its options and their accepted values, the swarm sizes it is defined
for, the optional library it needs, its certified start condition, its law on received views, whether
it is a peer method, and how it takes its settings from an :class:`ca_env.EnvConfig`. A
:class:`LawSpec` holds all of that; every registry and every law-name special case reads it.

Where the specs live: the built-in laws' specs are declared here, in one place, with their functions,
certified starts and view laws as ``"module:function"`` strings imported on first use. The law modules
are not imported by ``import shield`` (the robust law pulls numba), and one place keeps what was six
parallel tables (``LAWS``, ``LAW_N_AGENTS``, ``PEER_LAWS``, ``LAW_REQUIRES``, ``CERTIFIED_STARTS``,
``LAW_OPTIONS``) as one: those names remain as read-only views derived from the specs. Tests check that
each spec's options match its function's keyword parameters and the choices its module's constants.

A user's law joins in two ways, accepted wherever a law name is (:func:`shield.filter_accelerations`,
:class:`shield.Shield`, ``ShieldWrapper``, the SB3 and RLlib adapters, ``--shield`` of every command):

* ``"module:function"``: a module on ``sys.path`` and an attribute of it, either a :class:`LawSpec`
  or a law function (which gets :func:`default_spec`);
* a name given to :func:`register_law` (in this process).

docs/user-laws.md has a worked example.
"""

from __future__ import annotations

import importlib
import inspect
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property
from types import MappingProxyType
from typing import Any, Callable, Iterator

from ca_env.config import V_MAX, Flag, OneOf, PerVehicle, Range

#: The law's state arguments: three positional arrays and three keywords.
STATE_ARGUMENTS = ("positions", "velocities", "nominal_accelerations", "d_min", "a_max", "dt")
_POSITIONAL = STATE_ARGUMENTS[:3]
_KEYWORDS = STATE_ARGUMENTS[3:]
_FINITE = Range()


def resolve_reference(reference: str, what: str = "shield law") -> Any:
    """The object a ``"module:attribute"`` string names (``attribute`` may be dotted).

    Raises:
        ValueError: not of that form, the module does not import, or it has no such attribute
            (the message names ``what`` and the reference).
    """
    if not isinstance(reference, str):
        raise ValueError(f"{what} must be a 'module:function' string, got {reference!r}")
    module_name, sep, attribute = reference.partition(":")
    if not sep or not module_name.strip() or not attribute.strip() or ":" in attribute:
        raise ValueError(f"{what} {reference!r}: expected 'module:function' (a module on sys.path and a name in it)")
    try:
        module = importlib.import_module(module_name)
    except Exception as error:  # any failure of a user's module to import: refused, never a traceback
        raise ValueError(f"{what} {reference!r}: cannot import module {module_name!r} "
                         f"({type(error).__name__}: {error})") from None
    target: Any = module
    for part in attribute.split("."):
        try:
            target = getattr(target, part)
        except AttributeError:
            raise ValueError(f"{what} {reference!r}: module {module_name!r} has no attribute {attribute!r}") from None
    return target


def _callable_or_reference(name: str, value: Any) -> None:
    if value is not None and not callable(value) and not isinstance(value, str):
        raise ValueError(f"LawSpec.{name} must be None, a callable or a 'module:function' string, got {value!r}")
    if isinstance(value, str) and value.count(":") != 1:
        raise ValueError(f"LawSpec.{name} must be a 'module:function' string, got {value!r}")


@dataclass(frozen=True, eq=False)
class LawSpec:
    """What the package needs to know about one shield law.

    Attributes:
        function: the law, ``f(positions, velocities, nominal_accelerations, *, d_min, a_max, dt,
            **options) -> ShieldResult``, or its ``"module:function"`` (imported on first use).
        options: option name -> its accepted values (an object with ``check(where, value)``:
            :class:`ca_env.config.Range`, ``Flag``, ``OneOf``, ``PerVehicle``), or None for an option
            passed unchecked. Keyword parameters of ``function`` not listed here are accepted unchecked;
            a function with ``**options`` accepts any option.
        n_agents: the one swarm size N the law is defined for, or None (any N >= 1).
        requires: ``(module, extra)`` of an optional library the law imports when it runs
            (``pip install "quadswarm-shield[extra]"``), or None.
        certified_start: the pairs outside the law's certified start condition, ``f(positions,
            velocities, *, d_min, a_max, dt, **options) -> (copy, i, j)`` int arrays (``i < j``, sorted;
            ``copy`` indexes the flattened batch axes), taking those of the shield's options it names as
            keyword parameters; or its ``"module:function"``; None: the law states no condition.
        view_law: the law on received views (communication and sensing conditions), ``f(positions,
            velocities, ages, nominal_accelerations, *, d_min, a_max, dt, position_noise, velocity_noise,
            compensate, **options) -> ShieldResult`` over ``(B, N, N, 2)`` views (as
            :func:`shield.robust.robust_view_law`); None: the law runs on each receiver's view as a
            swarm of its own and compensates nothing.
        view_compensates: with ``view_law``, whether it compensates for the messages' age and error (``robust``,
            ``bvc``: the envelope runs it compensated); False: it takes the messages as exact current states and
            only spares computing the other vehicles of each view (``orca``, ``cbf``).
        view_check: with ``view_law``, ``f(copies, n)`` raising ``ValueError`` before the views of
            ``copies`` swarms of ``n`` vehicles are checked or copied (a memory bound), or None.
        peer: a published method of others, implemented to compare ours against (the leaderboard
            runs it; the validation suite runs the project's own laws unless asked).
        bind: ``f(config, options) -> options``: the options the law takes from an
            :class:`ca_env.EnvConfig` (:meth:`shield.Shield.for_config`), options the caller names
            taking precedence; None: nothing.
        dims: the dimensions D the law is defined for (``EnvConfig.dim``, the last axis of its arrays): ``(2,)``
            (planar, the default: a law says it works in space by declaring ``(2, 3)``) or ``(2, 3)``; any other D
            is refused before the law runs (:func:`check_law_dim`), with one line naming the law and dim.

    Raises:
        ValueError: a field of the wrong kind (naming it).
    """

    function: str | Callable[..., Any]
    options: Mapping[str, Any] = field(default_factory=dict)
    n_agents: int | None = None
    requires: tuple[str, str] | None = None
    certified_start: str | Callable[..., Any] | None = None
    view_law: str | Callable[..., Any] | None = None
    view_check: str | Callable[..., Any] | None = None
    view_compensates: bool = True
    peer: bool = False
    bind: Callable[[Any, dict], dict] | None = None
    dims: tuple[int, ...] = (2,)

    def __post_init__(self) -> None:
        if self.function is None:
            raise ValueError("LawSpec.function must be a callable or a 'module:function' string, got None")
        for name in ("function", "certified_start", "view_law", "view_check"):
            _callable_or_reference(name, getattr(self, name))
        if not isinstance(self.options, Mapping):
            raise ValueError(f"LawSpec.options must be a mapping of option name -> check, got {self.options!r}")
        for name, check in self.options.items():
            if not isinstance(name, str) or not name.isidentifier() or name in STATE_ARGUMENTS:
                raise ValueError(f"LawSpec.options: {name!r} is not a valid option name")
            if check is not None and not callable(getattr(check, "check", None)):
                raise ValueError(f"LawSpec.options[{name!r}] must be None or have check(where, value), got {check!r}")
        object.__setattr__(self, "options", MappingProxyType(dict(self.options)))
        if self.n_agents is not None and not (isinstance(self.n_agents, numbers.Integral)
                                              and not isinstance(self.n_agents, bool) and self.n_agents >= 1):
            raise ValueError(f"LawSpec.n_agents must be None or an integer >= 1, got {self.n_agents!r}")
        if self.requires is not None and not (isinstance(self.requires, tuple) and len(self.requires) == 2
                                              and all(isinstance(x, str) and x for x in self.requires)):
            raise ValueError(f"LawSpec.requires must be None or a (module, extra) pair of strings, got {self.requires!r}")
        if not isinstance(self.view_compensates, bool):
            raise ValueError(f"LawSpec.view_compensates must be a bool, got {self.view_compensates!r}")
        if not isinstance(self.peer, bool):
            raise ValueError(f"LawSpec.peer must be a bool, got {self.peer!r}")
        if self.bind is not None and not callable(self.bind):
            raise ValueError(f"LawSpec.bind must be None or a callable f(config, options) -> options, got {self.bind!r}")
        if self.view_check is not None and self.view_law is None:
            raise ValueError("LawSpec.view_check needs a view_law")
        if not (isinstance(self.dims, tuple) and self.dims and all(type(d) is int and d in (2, 3) for d in self.dims)):
            raise ValueError(f"LawSpec.dims must be a non-empty tuple of 2 and/or 3, got {self.dims!r}")

    def __reduce__(self):
        # A mapping proxy does not pickle: rebuild from the fields (specs travel to worker processes).
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["options"] = dict(self.options)
        return (_rebuild_spec, (values,))

    @cached_property
    def law_function(self) -> Callable[..., Any]:
        """The law's function (imported from its ``"module:function"`` on first use)."""
        return _resolved_callable(self.function, "law function")

    @cached_property
    def accepted_options(self) -> tuple[frozenset[str], bool]:
        """``(names, any)``: the options the law accepts (declared or keyword parameters of its function),
        and whether its function takes ``**options`` (then any other passes unchecked too)."""
        parameters = _parameters(self.law_function)
        names = set(self.options) | {p.name for p in parameters.values() if p.name not in STATE_ARGUMENTS
                                      and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
                                      and list(parameters).index(p.name) >= _positional_count(parameters)}
        return frozenset(names), any(p.kind is p.VAR_KEYWORD for p in parameters.values())

    def resolved(self, name: str) -> Callable[..., Any] | None:
        """Field ``name`` (``certified_start``, ``view_law``, ``view_check``) as a callable, or None."""
        value = getattr(self, name)
        return None if value is None else _resolved_callable(value, f"LawSpec.{name}")


def _rebuild_spec(values: dict) -> LawSpec:
    return LawSpec(**values)


def _resolved_callable(value: Any, what: str) -> Callable[..., Any]:
    target = resolve_reference(value, what) if isinstance(value, str) else value
    if not callable(target):
        raise ValueError(f"{what} {value!r} is not callable (got {type(target).__name__})")
    return target


def _parameters(function: Callable[..., Any]) -> Mapping[str, inspect.Parameter]:
    try:
        return inspect.signature(function).parameters
    except (TypeError, ValueError):
        raise ValueError(f"shield law function {function!r} has no inspectable signature") from None


def _positional_count(parameters: Mapping[str, inspect.Parameter]) -> int:
    """How many leading parameters take the three positional arrays (at most 3)."""
    count = 0
    for p in parameters.values():
        if count == 3 or p.kind not in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD):
            break
        count += 1
    return count


def _default_check(parameter: inspect.Parameter) -> Any:
    """The simple rule of :func:`default_spec`: a bool default takes a bool, a number default a finite number."""
    default = parameter.default
    if isinstance(default, bool):
        return Flag()
    if isinstance(default, numbers.Real) and math.isfinite(default):
        return _FINITE
    return None


def default_spec(function: Callable[..., Any]) -> LawSpec:
    """The spec of a plain law function: any N, no certified start, no view law, not a peer.

    Its options are its keyword parameters beyond the state, each checked by a simple rule from
    its default: a bool default accepts only a bool, a finite number default only a finite real
    number; any other option (and any taken through ``**options``) passes unchecked.

    Raises:
        ValueError: ``function`` is not callable, or does not take ``(positions, velocities,
            nominal_accelerations, *, d_min, a_max, dt)``.
    """
    if isinstance(function, LawSpec) or not callable(function):
        raise ValueError(f"shield law function must be callable, got {function!r}")
    parameters = _parameters(function)
    kinds = [p.kind for p in parameters.values()]
    takes_kwargs = inspect.Parameter.VAR_KEYWORD in kinds
    positional = _positional_count(parameters)
    if positional < 3 and inspect.Parameter.VAR_POSITIONAL not in kinds:
        raise ValueError(f"shield law function {getattr(function, '__qualname__', function)!r} must take "
                         f"(positions, velocities, nominal_accelerations, *, d_min, a_max, dt, **options); "
                         f"it takes {positional} positional argument(s)")
    missing = [k for k in _KEYWORDS if not takes_kwargs and (k not in parameters or parameters[k].kind
                                                            is inspect.Parameter.POSITIONAL_ONLY)]
    if missing:
        raise ValueError(f"shield law function {getattr(function, '__qualname__', function)!r} must take the keyword "
                         f"argument(s) {', '.join(missing)} (f(positions, velocities, nominal_accelerations, *, d_min, "
                         f"a_max, dt, **options))")
    names = list(parameters)
    options = {name: _default_check(p) for name, p in parameters.items()
               if names.index(name) >= positional and name not in STATE_ARGUMENTS
               and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    return LawSpec(function=function, options=options)


# --- the built-in laws ------------------------------------------------------------------------

def _bind_robust(config, options: dict) -> dict:
    """The robust law certifies what the vehicles fly: the env's ``v_max``, and with exact states (no
    communication and sensing conditions) the env's non-cooperative mask as ``non_cooperative``
    (docs/robust-law.md, "Non-cooperative vehicles"), a 3-D scene on the ground its plane z = 0 as ``ground``
    (docs/robust-law.md, "The ground plane"), and the env's vertical speed limit as ``v_max_z``
    (docs/robust-law.md, "A vertical speed limit"; exact states and received views); options the caller names take
    precedence."""
    if getattr(config, "v_max_z", None) is not None:
        # The law certifies its inputs under the env's cylinder (its option v_max_z, docs/robust-law.md, "A vertical
        # speed limit"), on received views too (shield.robust.robust_view_law: the senders' top speed is the cylinder's).
        options = {"v_max_z": config.v_max_z, **options}
    if config.v_max is not None:
        options = {"v_max": config.v_max, **options}
    if not config.has_conditions and config.non_cooperative_mask.any():
        options = {"non_cooperative": tuple(bool(x) for x in config.non_cooperative_mask), **options}
    return _bind_bvc(config, options)  # a 3-D scene on the ground: its plane z = 0, as bvc gets it


def _bind_bvc(config, options: dict) -> dict:
    """A 3-D scene on the ground (``scenario_params`` ``ground=True``, :mod:`ca_env.scenarios`) gives ``bvc`` (and
    ``cbf``) its ground plane z = 0 as the ``ground`` option; options the caller names take precedence."""
    if config.ground_plane is not None:
        options = {"ground": config.ground_plane, **options}
    return options


_BUILTIN: dict[str, LawSpec] = {
    "none": LawSpec("shield.filter:passthrough", dims=(2, 3)),
    "two-vehicle": LawSpec(
        "shield.two_vehicle:two_vehicle_law",
        options={
            "alpha_mode": OneOf(("single", "cooperative")),  # shield.two_vehicle.ALPHA_MODES
            "margin": Flag(),
            "paper_angle": Flag(),
        },
        n_agents=2,
    ),
    "many-vehicle": LawSpec(
        "shield.many_vehicle:many_vehicle_law",
        options={
            "combination": OneOf(("paper", "centroid", "largest")),  # shield.many_vehicle.COMBINATIONS
            "margin": Flag(),
        },
    ),
    "robust": LawSpec(
        "shield.robust:robust_law",
        options={
            "turn": _FINITE,
            "keep_moving": Flag(),
            "creep_speed": Range(0.0, math.inf, low_open=False, high_open=True, unit="m/s"),
            "recover_speed": Range(0.0, math.inf, low_open=True, high_open=True, unit="m/s"),
            "v_max": PerVehicle(V_MAX, none="no speed limit"),  # one value, or one per vehicle
            "separate": Flag(),
            "separate_moving": Flag(),
            "non_cooperative": PerVehicle(Flag(), none="every vehicle runs the law"),  # one bool, or one per vehicle
            "engine": OneOf(("numpy", "compiled")),  # shield.robust.ENGINES
            "certificate": OneOf(("stopping", "timed")),  # shield.robust.CERTIFICATES
            "ground": Range(-1e5, 1e5, low_open=False, high_open=False, none="no ground plane", unit="m"),
            "v_max_z": Range(0.0, math.inf, low_open=True, high_open=True, none="no vertical speed limit", unit="m/s"),
        },
        certified_start="shield.robust:uncertified_pairs",
        view_law="shield.robust:robust_view_law",
        view_check="shield.robust:check_view_memory",
        bind=_bind_robust,
        dims=(2, 3),
    ),
    "cbf": LawSpec(
        "shield.cbf:cbf_law",
        options={
            "gamma": Range(0.0, 1e6, low_open=True, high_open=False, unit="s/m^2"),
            "margin": Range(0.0, 1e6, low_open=False, high_open=False, unit="m"),
            "sides": Range(3, 1024, low_open=False, high_open=False, integer=True),
            "max_neighbors": Range(1, 1000, low_open=False, high_open=False, integer=True),
            "solver": OneOf(("exact", "osqp")),  # shield.cbf.SOLVERS
            "ground": Range(-1e9, 1e9, low_open=False, high_open=False, none="no ground plane", unit="m"),
        },
        view_law="shield.cbf:cbf_view_law",  # each receiver's own QP only, the same output as its view's swarm
        view_compensates=False,
        peer=True,
        dims=(2, 3),
        bind=_bind_bvc,  # a 3-D scene on the ground: its plane z = 0, as bvc gets it
    ),
    "orca": LawSpec(
        "shield.orca:orca_law",
        options={
            "margin": Range(0.0, 1e6, low_open=False, high_open=False, unit="m"),
            "time_horizon": Range(0.0, 1e4, low_open=True, high_open=False, unit="s"),
            "neighbor_dist": Range(0.0, 1e9, low_open=False, high_open=False, unit="m"),
            "max_neighbors": Range(0, 1000, low_open=False, high_open=False, integer=True),
        },
        requires=("pyrvo", "peers"),
        view_law="shield.orca:orca_view_law",  # RVO2 solves each receiver alone, the same output as its view's swarm
        view_compensates=False,
        peer=True,
    ),
    "bvc": LawSpec(
        "shield.bvc:bvc_law",
        options={
            "horizon": Range(0.0, 1e4, low_open=True, high_open=False, unit="s"),
            "margin": Range(0.0, 1e6, low_open=False, high_open=False, unit="m"),
            "sidestep": Range(0.0, 1e3, low_open=False, high_open=False, unit="vehicle radii"),
            "max_speed": Range(0.0, math.inf, low_open=True, high_open=False, unit="m/s"),
            "position_error": Range(0.0, 1e6, low_open=False, high_open=False, unit="m"),
            "max_neighbors": Range(1, 1000, low_open=False, high_open=False, integer=True),
            "ground": Range(-1e9, 1e9, low_open=False, high_open=False, none="no ground plane", unit="m"),
        },
        view_law="shield.bvc:bvc_view_law",
        peer=True,
        dims=(2, 3),
        bind=_bind_bvc,
    ),
}
# The robust law with its separate_moving option always on, under its own name (shield/separating.py): its own
# leaderboard and envelope rows, the robust law's options less the two it fixes, its certified start and bind.
_BUILTIN["robust-separating"] = LawSpec(
    "shield.separating:robust_separating_law",
    options={name: check for name, check in _BUILTIN["robust"].options.items()
             if name not in ("separate", "separate_moving")},  # shield.separating.FIXED_OPTIONS
    certified_start="shield.robust:uncertified_pairs",
    view_law="shield.separating:robust_separating_view_law",
    view_check="shield.robust:check_view_memory",
    dims=(2, 3),  # in space too (shield.separation, "In D dimensions")
    bind=_bind_robust,
)
#: The built-in laws' names, in order.
BUILTIN_LAWS: tuple[str, ...] = tuple(_BUILTIN)

_SPECS: dict[str, LawSpec] = dict(_BUILTIN)  # built-ins, then registered laws in order
_REFERENCES: dict[str, LawSpec] = {}  # "module:function" -> its spec, resolved once per process


# --- the plug-in API --------------------------------------------------------------------------

def _as_spec(value: Any, what: str) -> LawSpec:
    """``value`` (a :class:`LawSpec`, a law function, or a ``"module:function"`` naming either) as a spec whose
    function is imported, or ``ValueError`` starting with ``what``."""
    if isinstance(value, str):
        target = resolve_reference(value, what)
        if not isinstance(target, LawSpec) and not callable(target):
            raise ValueError(f"{what}: {value!r} is a {type(target).__name__}, not a LawSpec or a law function: "
                             f"it must be callable")
        return _as_spec(target, what)
    if isinstance(value, LawSpec):
        spec = value
    elif callable(value):
        try:
            spec = default_spec(value)
        except ValueError as error:
            raise ValueError(f"{what}: {error}") from None
    else:
        raise ValueError(f"{what} must be a LawSpec, a law function or a 'module:function' string, got {value!r} "
                         f"(it must be callable)")
    try:
        # Import it now, and check that it takes the law's arguments: a bad one fails here, not at the first step.
        default_spec(spec.law_function)
    except ValueError as error:
        raise ValueError(f"{what}: {error}") from None
    return spec


def register_law(name: str, spec_or_function: LawSpec | Callable[..., Any] | str, *, replace: bool = False) -> LawSpec:
    """Register a law under ``name`` for this process: then ``name`` works wherever a law name does.

    Args:
        name: the new name: letters, digits, ``-``, ``_`` and ``.``; not a built-in law's.
        spec_or_function: a :class:`LawSpec`, a law function (given :func:`default_spec`), or a
            ``"module:function"`` string naming either.
        replace: allow replacing a law registered before under ``name`` (never a built-in).

    Returns:
        The registered spec.

    Raises:
        ValueError: a bad or taken ``name``, or a ``spec_or_function`` that is none of the above
            (an unimportable module, a missing attribute, not callable, a function without the
            law's arguments), each naming the argument.
    """
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "-_." for c in name):
        raise ValueError(f"register_law: name must be a non-empty string of letters, digits, '-', '_' and '.' "
                         f"(no ':', ',' or spaces), got {name!r}")
    if name in _BUILTIN:
        raise ValueError(f"register_law: name {name!r} is a built-in law; choose another name")
    if name in _SPECS and not replace:
        raise ValueError(f"register_law: name {name!r} is already registered; pass replace=True to replace it")
    spec = _as_spec(spec_or_function, "register_law: spec_or_function")
    _SPECS[name] = spec
    return spec


def unregister_law(name: str) -> None:
    """Remove a law :func:`register_law` registered (``ValueError`` for a built-in or unknown name)."""
    if name in _BUILTIN:
        raise ValueError(f"unregister_law: name {name!r} is a built-in law")
    if not isinstance(name, str) or name not in _SPECS:
        raise ValueError(f"unregister_law: no registered law named {name!r}")
    del _SPECS[name]


def is_builtin(law: str) -> bool:
    """Whether ``law`` names one of the package's own laws."""
    return isinstance(law, str) and law in _BUILTIN


def law_spec(law: str) -> LawSpec:
    """The spec of ``law``: a name of :data:`LAWS` or a ``"module:function"`` string (naming a
    :class:`LawSpec` or a law function).

    Raises:
        ValueError: an unknown name, or a reference that does not resolve to a law.
    """
    if isinstance(law, str):
        if law in _SPECS:
            return _SPECS[law]
        if ":" in law:
            spec = _REFERENCES.get(law)
            if spec is None:
                spec = _REFERENCES[law] = _as_spec(law, "shield law")
            return spec
    raise ValueError(f"unknown shield law {law!r}; choose one of {list(_SPECS)} or give 'module:function'")


def law_function(name: str) -> Callable[..., Any]:
    """The function of law ``name`` (:func:`law_spec`).

    Raises:
        ValueError: unknown law.
    """
    return law_spec(name).law_function


def check_law_dim(law: str, dim: int, spec: LawSpec | None = None) -> None:
    """``ValueError`` naming ``law`` and ``dim`` unless the law is defined for vehicles in ``dim`` dimensions
    (``LawSpec.dims``): one line, before the law's arithmetic meets arrays of a shape it does not take.

    Raises:
        ValueError: unknown law, or a ``dim`` outside the law's dims.
    """
    spec = law_spec(law) if spec is None else spec
    if dim not in spec.dims:
        kind = "planar (dim 2)" if spec.dims == (2,) else f"defined for dim {' and '.join(map(str, spec.dims))}"
        others = [name for name, other in _SPECS.items() if dim in other.dims]
        raise ValueError(f"law {law!r} is {kind}, got dim = {dim}; the laws for dim {dim}: {', '.join(others)}")


def claims_safety(law: str) -> bool:
    """Whether ``law`` states a certified start condition, i.e. claims safety from it (0 violations);
    False for a law that does not resolve (a user's law named in an older results file)."""
    try:
        return law_spec(law).certified_start is not None
    except ValueError:
        return False


def law_n_agents(law: str) -> int | None:
    """The one swarm size ``law`` is defined for (``LawSpec.n_agents``), or None for any N.

    Raises:
        ValueError: unknown law.
    """
    return law_spec(law).n_agents


# --- read-only views of the specs (the tables of earlier versions) -----------------------------

class _SpecView(Mapping):
    """A live read-only mapping law name -> ``value(spec)``, over the laws where it is not None."""

    def __init__(self, value: Callable[[LawSpec], Any], doc: str):
        self._value = value
        self.__doc__ = doc

    def _items(self) -> dict[str, Any]:
        return {name: v for name, spec in _SPECS.items() if (v := self._value(spec)) is not None}

    def __getitem__(self, name: str) -> Any:
        return self._items()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items())

    def __len__(self) -> int:
        return len(self._items())

    def __repr__(self) -> str:
        return repr(self._items())


class _PeerNames(Sequence):
    """The names of the peer laws, live, as a read-only sequence."""

    def _names(self) -> tuple[str, ...]:
        return tuple(name for name, spec in _SPECS.items() if spec.peer)

    def __getitem__(self, index):
        return self._names()[index]

    def __len__(self) -> int:
        return len(self._names())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and not isinstance(other, str) and tuple(self) == tuple(other)

    def __hash__(self) -> int:
        return hash(self._names())

    def __repr__(self) -> str:
        return repr(self._names())


#: Every law, name -> :class:`LawSpec`: the built-in ones (``none``, ``two-vehicle``, ``many-vehicle``,
#: ``robust``, the peers ``cbf``, ``orca`` and ``bvc``, ``robust-separating``), then any :func:`register_law` added
#: (a live, read-only view).
LAWS: Mapping[str, LawSpec] = MappingProxyType(_SPECS)
#: Laws defined for one swarm size only: name -> N (the others take any N >= 1). From ``LawSpec.n_agents``.
LAW_N_AGENTS: Mapping[str, int] = _SpecView(lambda spec: spec.n_agents, "name -> the one N the law is defined for")
#: Published methods of others, implemented as laws to compare ours against. From ``LawSpec.peer``.
PEER_LAWS: Sequence[str] = _PeerNames()
#: Laws that need an optional library: name -> (module, extra). From ``LawSpec.requires``.
LAW_REQUIRES: Mapping[str, tuple[str, str]] = _SpecView(lambda spec: spec.requires, "name -> (module, extra)")
#: Laws whose safety claim holds from a certified start: name -> its condition (``LawSpec.certified_start``).
CERTIFIED_STARTS: Mapping[str, Any] = _SpecView(lambda spec: spec.certified_start, "name -> certified start")
#: The dimensions each law is defined for: name -> ``(2,)`` or ``(2, 3)``. From ``LawSpec.dims``.
LAW_DIMS: Mapping[str, tuple[int, ...]] = _SpecView(lambda spec: spec.dims, "name -> the dims D the law takes")
#: Every law's options with their accepted values. From ``LawSpec.options``.
LAW_OPTIONS: Mapping[str, Mapping[str, Any]] = _SpecView(lambda spec: spec.options, "name -> {option: check}")
