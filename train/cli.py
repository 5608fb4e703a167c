"""One command-line mechanism for every console script: argparse parsers generated from dataclasses.

Each console script (``ca-eval``, ``ca-train``, ``ca-compare``, ``ca-validate``, ``ca-bench``,
``ca-envelope``, ``ca-search``; :mod:`train.cli_reference` lists them in ``docs/cli.md``) declares its arguments as a dataclass; every field is a flag, and the field's
``dataclasses.field(metadata=...)`` carries its help text and how to parse it:

``help``
    the help text (required for argument dataclasses; a foreign dataclass such as
    :class:`ca_env.EnvConfig` falls back to the field name);
``flag``
    the flag, when it is not ``--field-name`` (``--shield-option`` for ``shield_options``);
``argparse``
    keywords for ``add_argument`` (``type``, ``choices``, ``action``, ``metavar``, ...);
    without ``type`` or ``action`` they are inferred from the field's annotation (``int``,
    ``float``, ``bool``: ``--x/--no-x``, ``int | None`` / ``float | None``: ``none`` is accepted,
    ``Mapping``: a JSON object, ``list[int]``: a comma-separated list, ``float | Sequence[float]``:
    a number or a comma-separated list; with ``| None`` also ``none``).

Write fields with :func:`arg`, or with the shared flags below, which are declared only here
so that they are spelled, parsed and meant the same way in every command:

=================  ============================================================================
``--shield``       the shield law, a name of :data:`shield.LAWS` or a user's law as
                   ``module:function`` (:func:`shield_arg`); a comma-separated list where a
                   command runs several laws
``--seed``         the first seed (:func:`seed_arg`)
``--seeds``        a list of seeds, ``0,1,2`` or ``0-4`` (:func:`seeds_arg`): training seeds, or the
                   seeds of every cell of a grid; unset, the command's own from ``--seed``
``--n-agents``     swarm size(s) N: a comma-separated list where several make sense; where a
                   command takes one N, the same parser and more than one value is an error
                   (:func:`n_agents_arg`)
``--jobs``         worker processes (:func:`jobs_arg`)
``--out``          output folder (or run folder) of the command (:func:`out_arg`)
``--progress``     ``--progress/--no-progress``: progress bars (:func:`progress_arg`)
``--conditions``   the communication and sensing link, a preset or a JSON object of EnvConfig
                   condition fields (:func:`conditions_arg`)
``--episodes``     a count of evaluation episodes (:func:`episodes_arg`); in ``ca-eval``, episode k
                   has reset seed ``seed + k``
``--preset``       a named set of sizes, ``quick`` for a smoke run (:func:`preset_arg`)
``--dim``          the dimension D of the vehicles (``EnvConfig.dim``: 2 or 3), parsed as ``ca-eval``'s
                   EnvConfig flag; a comma-separated list where a command runs both (:func:`dim_arg`)
=================  ============================================================================

A list flag takes comma-separated values (``--n-agents 4,6``); space-separated tokens are
also accepted (``--n-agents 4 6``), which keeps the old ``nargs="+"`` spellings working.
A flag that was renamed is retired, not aliased: its old spelling exits with code 2 and one
line naming the replacement (:data:`RETIRED_FLAGS`, the one table of renames).

:func:`build_parser` makes the parser of one dataclass, or of subcommands (a mapping from
subcommand name to ``(dataclass, help)``); :func:`parse_into` parses ``argv`` into an
instance and runs its ``validate()`` (a ``ValueError`` there exits through
``parser.error``: code 2, one line naming the flag, never a traceback).
"""

from __future__ import annotations

import argparse
import atexit
import dataclasses
import contextlib
import json
import math
import os
import re
import signal
import sys
import threading
from pathlib import Path
from dataclasses import MISSING
from typing import Any, Callable, Mapping, Sequence

from ca_env.comms import CONDITION_KEYS, CONDITION_PRESETS, describe_preset
from shield import LAWS

#: Retired spellings, per command (a subcommand is "prog sub"): old flag -> what to write instead. An old
#: spelling is no alias: giving it exits with code 2 and one line naming its replacement (:class:`RetiredFlag`);
#: the generated CLI reference (train.cli_reference, docs/cli.md) lists them. The one table of renames.
RETIRED_FLAGS: dict[str, dict[str, str]] = {
    "ca-eval": {"--seeds": "--episodes COUNT (with --seed S, episode k has seed S + k)"},
    "ca-train": {"--run-dir": "--out", "--env-conditions": "--conditions"},
    "ca-compare": {"--env-conditions": "--conditions"},
    "ca-validate": {"--laws": "--shield", "--quick": "--preset quick"},
    "ca-envelope": {"--laws": "--shield", "--quick": "--preset quick"},
    "ca-bench laws": {"--quick": "--preset quick"},
    "ca-bench shield": {"--law": "--shield", "--sizes": "--n-agents",
                        "--engine": "--shield-option engine=ENGINE (a JSON list for several)"},
    "ca-bench pettingzoo": {"--engine": "--shield-option engine=ENGINE (a JSON list for several)"},
    "ca-bench scale": {"--engine": "--shield-option engine=ENGINE (a JSON list for several)"},
    "ca-bench swarm": {"--engine": "--shield-option engine=ENGINE"},
}
#: BooleanOptionalAction appends "(default: ...)" to its help itself before Python 3.11.
_BOOLEAN_HELP_LACKS_DEFAULT = sys.version_info >= (3, 11)
#: Namespace key of the chosen subcommand.
COMMAND_DEST = "command"


# --- value parsers ------------------------------------------------------------------------------

def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _int_at_least(text, 1)


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    return _int_at_least(text, 0)


def _int_at_least(text: str, minimum: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {text!r}")
    return value


def number(minimum: float | None = None, maximum: float | None = None, *, min_open: bool = False,
           max_open: bool = False, allow_inf: bool = False, name: str | None = None) -> Callable[[str], float]:
    """A parser of a number in a range: never NaN, finite unless ``allow_inf``.

    ``minimum``/``maximum`` bound it (``min_open``/``max_open``: the bound itself is excluded);
    the error says what was expected (``must be a finite number > 0, got 'nan'``).
    """
    bounds = []
    if minimum is not None and maximum is not None:
        bounds.append(f"in {'(' if min_open else '['}{minimum:g}, {maximum:g}{')' if max_open else ']'}")
    elif minimum is not None:
        bounds.append(f"{'>' if min_open else '>='} {minimum:g}")
    elif maximum is not None:
        bounds.append(f"{'<' if max_open else '<='} {maximum:g}")
    expected = ("a number" if allow_inf else "a finite number") + (" " + bounds[0] if bounds else "")

    def parser(text: str) -> float:
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"must be {expected}, got {text!r}") from None
        if math.isnan(value) or (math.isinf(value) and not allow_inf):
            raise argparse.ArgumentTypeError(f"must be {expected}, got {text!r}")
        if minimum is not None and (value < minimum or (min_open and value == minimum)):
            raise argparse.ArgumentTypeError(f"must be {expected}, got {text!r}")
        if maximum is not None and (value > maximum or (max_open and value == maximum)):
            raise argparse.ArgumentTypeError(f"must be {expected}, got {text!r}")
        return value

    parser.__name__ = name or "number"
    return parser


#: A finite number (``nan``, ``inf`` rejected).
finite_float = number(name="finite number")
#: A finite number > 0.
positive_float = number(0.0, min_open=True, name="positive number")
#: A finite number >= 0.
non_negative_float = number(0.0, name="non-negative number")
#: A number in (0, 1] (a discount factor, GAE lambda).
unit_interval = number(0.0, 1.0, min_open=True, name="number in (0, 1]")
#: Any number but NaN (``inf`` allowed; the dataclass decides its range): the inferred type of a float field.
not_nan_float = number(allow_inf=True, name="number")


def check_finite(value: float, flag: str, *, minimum: float | None = None, min_open: bool = False,
                 maximum: float | None = None) -> None:
    """``ValueError`` naming ``flag`` unless ``value`` is a finite number in range (the Python API's check)."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and minimum is not None:
        ok = value > minimum if min_open else value >= minimum
    if ok and maximum is not None:
        ok = value <= maximum
    if not ok:
        bound = "" if minimum is None else f" {'>' if min_open else '>='} {minimum:g}"
        bound += "" if maximum is None else f"{' and' if bound else ''} <= {maximum:g}"
        raise ValueError(f"argument {flag}: must be a finite number{bound}, got {value!r}")


def optional(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    """``parse``, except that ``none`` / ``null`` give ``None``."""
    def parser(text: str):
        return None if text.lower() in ("none", "null") else parse(text)

    parser.__name__ = getattr(parse, "__name__", "value")
    return parser


def comma_list(item: Callable[[str], Any] = str, *, what: str = "values", choices: Sequence[Any] | None = None,
               minimum: float | None = None, allow_none: bool = False) -> Callable[[str], list]:
    """A parser of ``"a,b,c"`` into ``[item(a), item(b), item(c)]``, each in ``choices`` and ``>= minimum``.

    With ``allow_none``, ``"none"`` gives ``[None]`` (a single-valued flag whose value may be unset).
    """
    def parser(text: str) -> list:
        if allow_none and text.strip().lower() in ("none", "null"):
            return [None]
        parts = [part.strip() for part in text.split(",")]
        if not all(parts):
            raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}")
        values = []
        for part in parts:
            try:
                value = item(part)
            except (TypeError, ValueError, argparse.ArgumentTypeError):
                raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}") from None
            if choices is not None and value not in choices:
                raise argparse.ArgumentTypeError(
                    f"invalid choice: {part!r} (choose from {', '.join(str(c) for c in choices)})")
            if minimum is not None and value < minimum:
                raise argparse.ArgumentTypeError(f"values must be >= {minimum:g}, got {text!r}")
            values.append(value)
        return values

    parser.__name__ = what
    return parser


def _has_nan(value: Any) -> bool:
    if isinstance(value, float):
        return math.isnan(value)
    if isinstance(value, dict):
        return any(_has_nan(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return any(_has_nan(v) for v in value)
    return False


def one_law_options(shield: Sequence[str] | None, options: Any, dts: Sequence[float]) -> dict[str, Any]:
    """``--shield-option`` of a command that runs several laws: the options as a dict (argparse's append gives
    ``(key, value)`` pairs), for the one law given with ``--shield``, checked against that law at every control
    period ``dts`` (``d_min`` 2 m). ``ValueError`` naming ``--shield-option`` otherwise."""
    options = dict(options or [])
    if options:
        if not shield or len(shield) != 1:
            raise ValueError("argument --shield-option: give exactly one law with --shield")
        from shield import Shield

        for dt in dts:
            try:
                Shield(shield[0], 2.0, dt, options)
            except (ValueError, TypeError) as error:
                raise ValueError(f"argument --shield-option: {error}") from None
    return options


def key_value(text: str) -> tuple[str, Any]:
    """``KEY=VALUE``, VALUE parsed as JSON when possible; dashes in KEY become underscores.

    ``nan``, ``inf`` and ``-inf`` (any case) are numbers, not strings; a NaN anywhere in VALUE is an error.
    """
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    if raw.strip().lower() in ("nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"):
        value: Any = float(raw)
    else:
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
    if _has_nan(value):
        raise argparse.ArgumentTypeError(f"{key.strip()}: NaN is not a valid value, got {text!r}")
    return key.strip().replace("-", "_"), value


def _reject_constant(name: str):
    raise ValueError(f"{name} is not a valid number here")


def env_conditions(text: str | None, flag: str) -> dict[str, Any]:
    """A ``PRESET|JSON`` flag of real-world conditions as EnvConfig fields (:func:`ca_env.comms.parse_conditions`;
    ``{}`` for None), or ``ValueError`` naming ``flag``."""
    from ca_env.comms import parse_conditions

    try:
        return parse_conditions(text)
    except ValueError as error:
        raise ValueError(f"argument {flag}: {error}") from None


def check_conditions(fields: Mapping[str, Any], flag: str) -> None:
    """``ValueError`` naming ``flag`` unless the condition ``fields`` are in EnvConfig's ranges (on its default
    scenario; ``non_cooperative``, a count or a mask of N, is checked against the N of each run that uses it)."""
    from ca_env.config import EnvConfig

    link = {key: value for key, value in fields.items() if key != "non_cooperative"}
    try:
        EnvConfig(**link)
    except (ValueError, TypeError) as error:
        raise ValueError(f"argument {flag}: {error}") from None


def json_object(text: str) -> dict[str, Any]:
    """A JSON object, strict: ``NaN``/``Infinity`` and numbers too large for a float are errors."""
    try:
        value = json.loads(text, parse_constant=_reject_constant,
                           parse_float=lambda s: _finite_json_number(s))
    except ValueError as error:  # JSONDecodeError is a ValueError
        raise argparse.ArgumentTypeError(f"not valid JSON ({error}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object like '{{\"radius\": 20}}', got {text!r}")
    return value


def _finite_json_number(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} is too large for a float")
    return value


def float_or_list(text: str) -> float | tuple[float, ...]:
    """A number, or a comma-separated list of numbers (a tuple); NaN is an error."""
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or a comma-separated list of numbers, got {text!r}") from None
    if any(math.isnan(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected numbers, got NaN in {text!r}")
    return values[0] if len(values) == 1 else values


_float = not_nan_float  # a float field's inferred type: NaN never parses, the dataclass rejects what else it must


class ListAction(argparse.Action):
    """Store a comma-separated list flag: tokens are flattened (``4,6`` and ``4 6`` both give ``[4, 6]``).

    With ``single=True`` the flag takes exactly one value and stores it as a scalar; more
    than one is an error naming the flag.
    """

    def __init__(self, option_strings, dest, single: bool = False, **kwargs):
        self.single = single
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        chunks = values if self.nargs == "+" else [values]
        flat = [value for chunk in chunks for value in chunk]
        if self.single:
            if len(flat) != 1:
                raise argparse.ArgumentError(self, f"takes exactly one value, got {len(flat)}: "
                                                   f"{','.join(str(v) for v in flat)}")
            setattr(namespace, self.dest, flat[0])
        else:
            setattr(namespace, self.dest, flat)


class RetiredFlag(argparse.Action):
    """A retired spelling: using it exits with code 2 and one line naming its replacement (no usage text)."""

    def __init__(self, option_strings, dest, replacement: str = "", **kwargs):
        self.replacement = replacement
        super().__init__(option_strings, dest, nargs="*", default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        parser.exit(2, f"{parser.prog}: error: argument {option_string} was retired; use {self.replacement}\n")


def add_retired(parser: argparse.ArgumentParser, command: str) -> None:
    """The retired spellings of ``command`` (:data:`RETIRED_FLAGS`) as :class:`RetiredFlag` flags of ``parser``."""
    for old, new in RETIRED_FLAGS.get(command, {}).items():
        parser.add_argument(old, dest=f"retired:{old}", action=RetiredFlag, replacement=new)


# --- fields -------------------------------------------------------------------------------------

def arg(default: Any = MISSING, *, factory: Any = MISSING, help: str, flag: str | None = None, **argparse_kwargs: Any):
    """A dataclass field that is also a command-line flag (``flag`` defaults to ``--field-name``).

    ``argparse_kwargs`` go to ``add_argument``; without ``type`` or ``action`` among them, those
    are inferred from the annotation.
    """
    metadata = {"help": help, "flag": flag, "argparse": argparse_kwargs}
    if factory is not MISSING:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def list_arg(default: Sequence[Any] | None, *, item: Callable[[str], Any] = str, help: str, what: str = "values",
             choices: Sequence[Any] | None = None, minimum: float | None = None, metavar: str | None = None,
             flag: str | None = None):
    """A comma-separated list flag (``None`` as default: the command's own choice when unset)."""
    kwargs = dict(type=comma_list(item, what=what, choices=choices, minimum=minimum), action=ListAction, nargs="+",
                  metavar=metavar)
    if default is None:
        return arg(None, help=help, flag=flag, **kwargs)
    values = list(default)
    return arg(factory=lambda: list(values), help=help, flag=flag, **kwargs)


def law_name(choices: Sequence[str] | None = None) -> Callable[[str], str]:
    """A parser of one shield law: a built-in name among ``choices`` (default: every law of
    :data:`shield.LAWS`), a law :func:`shield.register_law` registered in this process, or a user's law
    as ``module:function`` (a ``shield.LawSpec`` or a law function; the module imported now), so that
    a bad one fails at parse time (exit 2, one line naming the flag)."""
    offered = None if choices is None else tuple(choices)

    def parser(text: str) -> str:
        from shield.registry import LAWS as laws, is_builtin, law_spec

        names = offered if offered is not None else tuple(law for law in laws if is_builtin(law))
        if is_builtin(text) or (":" not in text and text not in laws):
            if text in names:
                return text
            raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {', '.join(names)}, a law "
                                             f"registered with shield.register_law, or module:function)")
        try:
            law_spec(text)
        except ValueError as error:
            raise argparse.ArgumentTypeError(" ".join(str(error).split())) from None
        return text

    parser.__name__ = "shield law"
    return parser


def law_list(choices: Sequence[str] | None = None) -> Callable[[str], list[str]]:
    """A parser of comma-separated shield laws, each as :func:`law_name` parses one."""
    split, one = comma_list(str, what="law names"), law_name(choices)

    def parser(text: str) -> list[str]:
        return [one(law) for law in split(text)]

    parser.__name__ = "law names"
    return parser


def shield_arg(default: str | Sequence[str] | None = "none", *, many: bool = False, choices: Sequence[str] = LAWS,
               help: str | None = None):
    """``--shield``: the shield law (:func:`law_name`: one of the built-in ``choices``, from
    :data:`shield.LAWS`, a law registered in this process, or ``module:function``); with ``many``,
    a comma-separated list of laws (a list; ``default`` a list, or ``None``: all)."""
    choices = tuple(choices)
    also = "or a user's law as module:function (docs/user-laws.md)"
    if many:
        kwargs = dict(flag="--shield", type=law_list(choices), action=ListAction, nargs="+", metavar="LAW",
                      help=f"{help or 'comma-separated shield laws'}; laws: {', '.join(choices)}, {also}")
        if default is None:
            return arg(None, **kwargs)
        values = list(default)
        return arg(factory=lambda: list(values), **kwargs)
    return arg(default, flag="--shield", type=law_name(choices), metavar="LAW",
               help=f"{help or 'shield law between the policy and the vehicles'}; laws: {', '.join(choices)}, {also}")


def seed_arg(default: int = 0, *, help: str | None = None):
    """``--seed``: the first seed (an integer >= 0)."""
    return arg(default, flag="--seed", type=non_negative_int, metavar="S", help=help or "first seed")


def seed_list_type(text: str) -> list[int]:
    """``--seeds``' parser: :func:`train.seeds.parse_seeds` (``0,1,2``, ``0-4``), argparse's error on bad text."""
    from train.seeds import parse_seeds

    try:
        return parse_seeds(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def seeds_arg(*, help: str):
    """``--seeds``: a list of seeds, ``0,1,2`` or ``0-4`` or both (``1-3,7``); unset (None): the command's own,
    named in ``help``, counted from ``--seed``."""
    return arg(None, flag="--seeds", type=seed_list_type, metavar="LIST",
               help=help + "; LIST is comma-separated seeds and ranges, e.g. 0,1,2 or 0-4")


def seed_list(seed: int, count: int) -> list[int]:
    """``[S, S + 1, ..., S + COUNT - 1]`` (:func:`train.seeds.seed_range`): a command's default seeds."""
    from train.seeds import seed_range

    return seed_range(seed, count)


def n_agents_arg(default: int | Sequence[int] | None, *, many: bool = True, help: str | None = None):
    """``--n-agents``: swarm sizes N (integers >= 1), comma-separated.

    With ``many`` the value is a list; otherwise the command takes exactly one N (an int;
    ``none`` gives ``None`` when ``default`` is ``None``) and several values are an error.
    """
    if many:
        return list_arg(default, item=int, what="integers", minimum=1, metavar="N", flag="--n-agents",
                        help=help or "comma-separated swarm sizes N")
    parse = comma_list(int, what="integers", minimum=1, allow_none=default is None)
    return arg(default, flag="--n-agents", type=parse, action=ListAction, single=True, metavar="N",
               help=help or "swarm size N (one value)")


def jobs_arg(default: int = 2, *, help: str | None = None):
    """``--jobs``: worker processes (an integer >= 1)."""
    return arg(default, flag="--jobs", type=positive_int, metavar="J", help=help or "worker processes")


def out_arg(default: str, *, help: str):
    """``--out``: the command's output folder (or run folder, or file prefix: ``help`` says which)."""
    return arg(default, flag="--out", metavar="PATH", help=help)


def progress_arg(default: bool = True, *, help: str | None = None):
    """``--progress/--no-progress``: progress bars."""
    return arg(default, flag="--progress", action=argparse.BooleanOptionalAction, help=help or "progress bars")


def conditions_arg(*, help: str | None = None):
    """``--conditions``: the communication and sensing link, ``PRESET|JSON`` (:func:`env_conditions` parses it)."""
    return arg(None, flag="--conditions", metavar="PRESET|JSON",
               help=(help or "the communication and sensing link") + ": a preset ("
               + "; ".join(f"{name}: {describe_preset(name)}" for name in CONDITION_PRESETS)
               + ") or a JSON object of EnvConfig condition fields (" + ", ".join(CONDITION_KEYS)
               + "); unset: the ideal link")


def episodes_arg(default: int | None, *, help: str | None = None):
    """``--episodes``: a count of evaluation episodes (an integer >= 1; ``None``: the command's own choice)."""
    return arg(default, flag="--episodes", type=positive_int, metavar="COUNT", help=help or "evaluation episodes")


def preset_arg(default: str, choices: Sequence[str], *, help: str):
    """``--preset``: a named set of sizes, one of ``choices`` (``quick``: a smoke run)."""
    return arg(default, flag="--preset", choices=list(choices), help=help)


def dim_arg(*, many: bool = False, help: str | None = None):
    """``--dim``: ``EnvConfig.dim`` (2 or 3), with that field's parsing and help text (the flag ``ca-eval``
    generates from it); ``many``: a comma-separated list of dimensions (default ``[2]``)."""
    from ca_env.config import DIMS, EnvConfig

    field = EnvConfig.__dataclass_fields__["dim"]
    text = help or field.metadata["help"]
    if many:
        return list_arg([field.default], item=int, what="dimensions", choices=DIMS, metavar="D", flag="--dim",
                        help=text)
    return arg(field.default, flag="--dim", help=text, **field.metadata["argparse"])


# --- the parser ---------------------------------------------------------------------------------

def flag_name(name: str) -> str:
    """``field_name`` -> ``--field-name``."""
    return "--" + name.replace("_", "-")


def field_flag(cls: type, name: str) -> str:
    """The flag of field ``name`` of the argument dataclass ``cls``."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f.metadata.get("flag") or flag_name(name)
    raise KeyError(name)


def field_default(f: dataclasses.Field) -> Any:
    return f.default_factory() if f.default_factory is not MISSING else f.default


def _plain(text: str | None) -> str | None:
    """Plain text for a help screen: reST markup dropped (``x`` -> x, :data:`x` -> x) and so are the
    tracker's issue numbers ("(issue 11)"), which mean nothing to a user."""
    if text is None:
        return None
    text = re.sub(r":\w+:`([^`]*)`", r"\1", text).replace("``", "")
    text = re.sub(r"\s*\((?:see )?issues? \d+(?:, \d+)*\)", "", text)
    return re.sub(r",? issue \d+\b", "", text)


def infer_kwargs(f: dataclasses.Field) -> dict[str, Any]:
    """argparse keywords for a field without an explicit ``type`` or ``action``, from its annotation."""
    annotation = str(f.type)
    words = set(re.findall(r"\w+", annotation))
    is_optional = "None" in words
    if words & {"Sequence", "list", "tuple"}:
        if re.match(r"^\s*(float|int)\s*\|", annotation):
            return {"type": optional(float_or_list) if is_optional else float_or_list, "metavar": "A|A1,A2,..."}
        item = int if "int" in words else float if "float" in words else str
        return {"type": comma_list(item), "action": ListAction, "nargs": "+"}
    if words & {"Mapping", "dict"}:
        return {"type": json_object, "metavar": "JSON"}
    if words == {"bool"}:
        return {"action": argparse.BooleanOptionalAction}
    for name, parse, metavar in (("int", int, "INT"), ("float", _float, "FLOAT")):
        if name in words:
            return {"type": optional(parse) if is_optional else parse, "metavar": metavar}
    return {"type": str}  # "none" stays a string: it may be a file name


def _format_default(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return ",".join(str(v) for v in value)
    return str(value)


def add_fields(parser, cls: type, *, prefix: str = "", skip: Sequence[str] = (),
               overrides: Mapping[str, Any] | None = None, suppress_defaults: bool = False,
               default_label: str = "default") -> None:
    """Add one flag per field of dataclass ``cls`` to ``parser`` (a parser or an argument group).

    Args:
        prefix: prepended to each destination (``"config."``: the namespace keeps them apart).
        skip: fields that are not flags.
        overrides: ``{field: Field or metadata dict}`` replacing a field's parsing metadata (the
            field's own help text is kept), e.g. a shared flag for a foreign dataclass's field.
        suppress_defaults: unset flags are absent from the namespace (the dataclass applies its
            own default).
        default_label: the help text shows ``(<default_label>: <default>)``.
    """
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        meta = dict(f.metadata)
        override = (overrides or {}).get(f.name)
        if override is not None:
            extra = dict(override.metadata if isinstance(override, dataclasses.Field) else override)
            if meta.get("help"):
                extra.pop("help", None)  # the field's own help text wins
            meta.update(extra)
        kwargs = dict(meta.get("argparse") or {})
        if "type" not in kwargs and "action" not in kwargs:
            kwargs = {**infer_kwargs(f), **kwargs}  # explicit keywords (metavar, choices) win
        if kwargs.get("type") is str and "choices" not in kwargs:
            kwargs.setdefault("metavar", "TEXT")  # not argparse's dest, which names a namespace key ("CONFIG.X")
        flag = meta.get("flag") or flag_name(f.name)
        default = field_default(f)
        help_text = _plain(meta.get("help") or f.name)
        action = kwargs.get("action")
        if action == "append":
            default = None
        elif action in ("store_true", "store_false"):
            pass  # the flag's presence is the value
        elif action is argparse.BooleanOptionalAction:
            if suppress_defaults or _BOOLEAN_HELP_LACKS_DEFAULT:
                help_text += f" ({default_label}: {default})"
        elif default is not None:
            help_text += f" ({default_label}: {_format_default(default)})"
        dest = prefix + f.name
        parser.add_argument(flag, dest=dest, default=argparse.SUPPRESS if suppress_defaults else default,
                            help=help_text.replace("%", "%%"), **kwargs)


def _not_flags(cls: type) -> list[str]:
    """Fields of an argument dataclass that are not flags: those without help metadata (a nested config)."""
    return [f.name for f in dataclasses.fields(cls) if "help" not in f.metadata]


def retired_epilog(command: str) -> str | None:
    """The help's last line: the retired spellings of ``command`` and their replacements (None without)."""
    retired = RETIRED_FLAGS.get(command)
    if not retired:
        return None
    return "retired flags (exit 2): " + "; ".join(f"{old}, now {new}" for old, new in retired.items())


def build_parser(spec: type | Mapping[str, tuple[type, str]], *, prog: str, description: str | None = None,
                 formatter_class=argparse.HelpFormatter) -> argparse.ArgumentParser:
    """The parser of ``spec``: an argument dataclass, or ``{subcommand: (dataclass, help)}``.

    With subcommands the chosen name is stored under :data:`COMMAND_DEST`, and each
    subparser is kept in ``parser.subcommand_parsers`` (its ``error`` names the subcommand).
    """
    if not isinstance(spec, Mapping):
        parser = argparse.ArgumentParser(prog=prog, description=_plain(description), formatter_class=formatter_class,
                                         epilog=retired_epilog(prog))
        add_fields(parser, spec, skip=_not_flags(spec))
        add_retired(parser, prog)
        return parser
    parser = argparse.ArgumentParser(prog=prog, description=_plain(description), formatter_class=formatter_class)
    sub = parser.add_subparsers(dest=COMMAND_DEST, required=True, metavar="{" + ",".join(spec) + "}")
    parser.subcommand_parsers = {}
    for name, (cls, help_text) in spec.items():
        command = f"{prog} {name}"
        child = sub.add_parser(name, help=_plain(help_text), description=_plain(help_text),
                               epilog=retired_epilog(command))
        add_fields(child, cls, skip=_not_flags(cls))
        add_retired(child, command)
        parser.subcommand_parsers[name] = child
    return parser


def parse_into(parser: argparse.ArgumentParser, spec: type | Mapping[str, tuple[type, str]],
               argv: Sequence[str] | None = None, *, check: Callable[[Any], None] | None = None):
    """Parse ``argv`` into an instance of ``spec``'s dataclass (the chosen subcommand's), then check it.

    ``check`` (default: the instance's ``validate()`` method, if any) may raise ``ValueError``;
    its message goes to ``parser.error`` (exit code 2), so it should name the flag.
    """
    namespace = vars(parser.parse_args(argv))
    error = parser.error
    if isinstance(spec, Mapping):
        name = namespace.pop(COMMAND_DEST)
        cls = spec[name][0]
        error = parser.subcommand_parsers[name].error
    else:
        cls = spec
    args = cls(**namespace)
    if check is None:
        check = getattr(cls, "validate", None)
    if check is not None:
        try:
            check(args)
        except ValueError as problem:
            error(str(problem))
    return args


def parse(spec: type | Mapping[str, tuple[type, str]], argv: Sequence[str] | None = None, *, prog: str,
          description: str | None = None, formatter_class=argparse.HelpFormatter,
          check: Callable[[Any], None] | None = None):
    """:func:`build_parser` then :func:`parse_into`."""
    parser = build_parser(spec, prog=prog, description=description, formatter_class=formatter_class)
    return parse_into(parser, spec, argv, check=check)


# --- outputs: checked before the work, written atomically ---------------------------------------

def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest existing ancestor."""
    current = path
    while not current.exists() and current != current.parent:
        current = current.parent
    return current


def _check_creatable(path: Path, flag: str, what: str) -> None:
    """The folder ``path`` exists or can be created, and is writable."""
    if path.exists():
        if not path.is_dir():
            raise ValueError(f"argument {flag}: {str(path)!r} is not a folder, so the {what} cannot go there")
        if not os.access(path, os.W_OK | os.X_OK):
            raise ValueError(f"argument {flag}: folder {str(path)!r} is not writable")
        return
    ancestor = _nearest_existing(path)
    if not ancestor.is_dir():
        raise ValueError(f"argument {flag}: {str(ancestor)!r} is a file, so folder {str(path)!r} cannot be created")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ValueError(f"argument {flag}: cannot create {str(path)!r}: {str(ancestor)!r} is not writable")


def check_output_file(path: str | os.PathLike | None, flag: str) -> None:
    """``ValueError`` naming ``flag`` unless a file can be written at ``path`` (``None``: nothing to check).

    The path must not be a folder (nor end in a separator); its folder must exist or be
    creatable and be writable; an existing file must be writable. Nothing is created.
    """
    if path is None:
        return
    text = os.fspath(path)
    if not text or text.endswith(("/", os.sep)):
        raise ValueError(f"argument {flag}: expected a file path, got {text!r}")
    path = Path(text)
    if path.is_dir():
        raise ValueError(f"argument {flag}: {text!r} is a folder; give a file path")
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"argument {flag}: file {text!r} is not writable")
    _check_creatable(path.parent if str(path.parent) else Path("."), flag, f"file {text!r}")


def check_output_dir(path: str | os.PathLike, flag: str) -> None:
    """``ValueError`` naming ``flag`` unless ``path`` is a writable folder or can be created as one."""
    text = os.fspath(path)
    if not text:
        raise ValueError(f"argument {flag}: expected a folder path, got ''")
    _check_creatable(Path(text), flag, "outputs")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and ``os.replace``."""
    with atomic_open(path) as handle:
        handle.write(data)


def read_json(path: str | os.PathLike, flag: str) -> Any:
    """The JSON value of the file at ``path``, or ``ValueError`` naming ``flag`` where it cannot be read or parsed."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise ValueError(f"argument {flag}: cannot read {path}: {error}") from None


def shown_command(argv: Sequence[str] | None, texts: Sequence[str]) -> list[str]:
    """The words of a command line (``sys.argv[1:]`` where ``argv`` is None) with each word that is one of ``texts``
    (free text the page prints itself, such as a note) shown as ``TEXT``: the provenance names the command, not
    the paragraph twice."""
    words = list(sys.argv[1:] if argv is None else argv)
    return [("TEXT" if word in texts else word) for word in words]


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    atomic_write_bytes(path, text.encode("utf-8"))


_UMASK = os.umask(0o022)
os.umask(_UMASK)

#: Temporary files of :func:`atomic_open` and :func:`atomic_path` not yet replaced or removed, with the process
#: that made them. A signal can land between a temporary file's creation and the ``try`` that would remove it (or
#: inside a library that swallows it), so at exit this process removes whatever of its own is left here.
_PENDING: dict[str, int] = {}


def _remove_pending() -> None:
    for name, pid in list(_PENDING.items()):
        if pid == os.getpid():  # a forked child inherits the table but must not touch its parent's files
            with contextlib.suppress(OSError):
                os.unlink(name)
            _PENDING.pop(name, None)


atexit.register(_remove_pending)


def _temporary(folder: Path, prefix: str, suffix: str) -> tuple[int, str]:
    """A new file ``folder/prefix<random>suffix`` opened for writing (its fd and name), registered in
    :data:`_PENDING` before it exists, with the mode ``open()`` would give it."""
    for _ in range(100):
        name = str(folder / f"{prefix}{os.urandom(6).hex()}{suffix}")
        _PENDING[name] = os.getpid()
        try:
            return os.open(name, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666), name  # the umask applies
        except FileExistsError:
            _PENDING.pop(name, None)
        except BaseException:
            _PENDING.pop(name, None)
            raise
    raise FileExistsError(f"no free temporary name in {folder}")


def _done(tmp: str, path: Path | None) -> None:
    """Replace ``path`` by ``tmp`` (or, with ``path`` None, remove ``tmp``) and forget ``tmp``."""
    try:
        if path is None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        else:
            os.replace(tmp, path)
    finally:
        if path is None or not os.path.exists(tmp):
            _PENDING.pop(tmp, None)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike):
    """A binary file handle whose contents replace ``path`` only if the block finishes.

    The temporary file lies in the same folder (so ``os.replace`` is atomic) and is
    removed if the block raises (an interrupt included): ``path`` then keeps its old contents.
    One that a signal strands anyway is removed when the process exits.
    """
    check_interrupted()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _temporary(path.parent, f".{path.name}.", ".tmp")
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        _done(tmp, path)
    except BaseException:
        _done(tmp, None)
        raise


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """A temporary path beside ``path``, with the same suffix, for a writer that takes a file name
    (matplotlib, PIL); it replaces ``path`` only if the block finishes, and is removed otherwise
    (or, stranded by a signal, when the process exits)."""
    check_interrupted()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _temporary(path.parent, f".{path.stem}.", path.suffix)
    try:
        os.close(fd)
        yield Path(tmp)
        _done(tmp, path)
    except BaseException:
        _done(tmp, None)
        raise


# --- signals: SIGTERM like Ctrl-C, none while saving ---------------------------------------------

def exit_code(signum: int) -> int:
    """Exit code of a command stopped by signal ``signum``: 128 + its number (130 SIGINT, 143 SIGTERM)."""
    return 128 + int(signum)


class Interrupted(KeyboardInterrupt):
    """The ``KeyboardInterrupt`` a :class:`SignalGuard` raises for SIGINT or SIGTERM (``signum``)."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def interrupt_signum(error: BaseException) -> int:
    """The signal behind a ``KeyboardInterrupt`` (SIGINT unless it is an :class:`Interrupted`)."""
    return getattr(error, "signum", int(signal.SIGINT))


def signal_name(signum: int) -> str:
    """The signal's name, e.g. ``"SIGTERM"`` for 15."""
    return signal.Signals(signum).name


#: The guards inside whose ``with`` block the program is, innermost last (:func:`check_interrupted`).
_ACTIVE_GUARDS: list["SignalGuard"] = []


def _inside_numba_callback(frame) -> bool:
    """Whether ``frame`` runs inside numba's call from compiled code back into Python.

    Compiled code calls ``numba.core.serialize`` for a Python object it needs (the array class when it
    returns arrays, an exception to raise). A signal that arrives while compiled code runs is handled at
    the first Python line, which is there; an exception raised there comes out of the compiled function
    as a ``SystemError`` ("returned a result with an exception set"), not as the interrupt.
    """
    module = sys.modules.get("numba.core.serialize")
    callback = getattr(module, "__file__", None)
    while callback is not None and frame is not None:
        if frame.f_code.co_filename == callback:
            return True
        frame = frame.f_back
    return False


def check_interrupted() -> None:
    """:meth:`SignalGuard.check` of every active guard: ``Interrupted`` if a signal was raised and its exception lost."""
    for guard in reversed(_ACTIVE_GUARDS):
        guard.check()


class SignalGuard:
    """SIGINT and SIGTERM as a ``KeyboardInterrupt`` (:class:`Interrupted`), but never during a save.

    Inside ``with guard:`` the first signal raises :class:`Interrupted`; inside
    ``with guard.deferring():`` (a save) signals are held back and the first one is raised
    when the save has finished. After :meth:`stop` (the work was interrupted and what it
    did is being saved), every further signal is ignored, with a note on stderr. Outside
    the main thread, where Python cannot set handlers, the guard does nothing.

    A signal that arrives while compiled (numba) code runs is raised at the first Python call
    after numba's callback into Python (:func:`_inside_numba_callback`), through a profile hook
    (not when another profiler is set); one still waiting when the block ends goes to the
    handler outside it.
    """

    def __init__(self, name: str):
        self.name = name
        self.received: list[int] = []
        self._mode = "raise"  # "raise" | "defer" | "ignore"
        self._pending: int | None = None
        self._raised: int | None = None  # the signal raised as Interrupted, in case Python dropped it (check)
        self._waiting: int | None = None  # a signal received inside numba's callback, acted on once out of it
        self._unraisable_hook = None
        self._previous: dict[int, Any] = {}

    def _handler(self, signum, frame):
        self.received.append(int(signum))
        if self._mode == "raise" and _inside_numba_callback(frame) and sys.getprofile() in (None, self._after_callback):
            # Not here (it would come out as a SystemError): at the first call or return outside the callback.
            if self._waiting is None:
                self._waiting = int(signum)
                sys.setprofile(self._after_callback)
            return
        self._act(int(signum))

    def _after_callback(self, frame, event, arg) -> None:
        """Profile hook while a signal waits for numba's callback to end: acts on it at the first event outside."""
        if _inside_numba_callback(frame):
            return
        sys.setprofile(None)
        signum, self._waiting = self._waiting, None
        if signum is not None:
            self._act(signum)

    def _act(self, signum: int) -> None:
        if self._mode == "raise":
            self._raised = int(signum)
            raise Interrupted(signum)
        if self._mode == "defer":
            if self._pending is None:
                self._pending = int(signum)
            print(f"{self.name}: {signal.Signals(signum).name} received while saving; stopping once the save is done",
                  file=sys.stderr, flush=True)
        else:
            print(f"{self.name}: {signal.Signals(signum).name} ignored while saving", file=sys.stderr, flush=True)

    def __enter__(self) -> "SignalGuard":
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handler) for s in (signal.SIGINT, signal.SIGTERM)}
        _ACTIVE_GUARDS.append(self)
        # An Interrupted that Python drops (a finalizer, a weakref callback) is raised again by check();
        # it is not printed as "Exception ignored ... Traceback".
        self._unraisable_hook = sys.unraisablehook
        sys.unraisablehook = self._unraisable
        return self

    def _unraisable(self, unraisable) -> None:
        if not (isinstance(unraisable.exc_value, Interrupted) and unraisable.exc_value.signum == self._raised):
            self._unraisable_hook(unraisable)

    def __exit__(self, *exc) -> None:
        waiting, self._waiting = self._waiting, None
        if waiting is not None and sys.getprofile() == self._after_callback:
            sys.setprofile(None)
        for s, old in self._previous.items():
            signal.signal(s, old)
        self._previous = {}
        if self in _ACTIVE_GUARDS:
            _ACTIVE_GUARDS.remove(self)
        if getattr(self, "_unraisable_hook", None) is not None:
            sys.unraisablehook, self._unraisable_hook = self._unraisable_hook, None
        if waiting is not None:  # the block ended before the signal could act: it goes to the handler outside
            signal.raise_signal(waiting)

    def check(self) -> None:
        """Raise :class:`Interrupted` again for a signal whose exception was lost.

        A signal's handler runs wherever the main thread is, and Python drops an exception
        raised inside a finalizer or a weakref callback ("Exception ignored in ..."): the work
        would then run on as if no signal had come. Every atomic write calls this first
        (:func:`check_interrupted`), so no file is written after such a signal.
        """
        if self._mode == "raise" and self._raised is not None:
            raise Interrupted(self._raised)

    def stop(self) -> None:
        """From now on signals are ignored (the interrupted work is being saved)."""
        self._mode = "ignore"

    @contextlib.contextmanager
    def deferring(self):
        """A block that no signal cuts short; a signal received inside is raised after it."""
        mode, self._mode = self._mode, ("defer" if self._mode == "raise" else self._mode)
        try:
            yield
        finally:
            self._mode = mode
        pending, self._pending = self._pending, None
        if pending is not None and mode == "raise":
            raise Interrupted(pending)


def given_dests(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> set[str]:
    """The destinations of the flags given on the command line ``argv`` (not their defaults)."""
    saved = [(action, action.default) for action in parser._actions]
    try:
        for action, _ in saved:
            action.default = argparse.SUPPRESS
        namespace, _ = parser.parse_known_args(argv)
    finally:
        for action, default in saved:
            action.default = default
    return set(vars(namespace))
