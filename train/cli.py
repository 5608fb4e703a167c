"""One command-line mechanism for every console script: argparse parsers generated from dataclasses.

Each console script (``ca-eval``, ``ca-train``, ``ca-compare``, ``ca-validate``, ``ca-bench``)
declares its arguments as a dataclass; every field is a flag, and the field's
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
    a number or a comma-separated list).

Write fields with :func:`arg`, or with the shared flags below, which are declared only here
so that they are spelled, parsed and meant the same way in every command:

=================  ============================================================================
``--shield``       the shield law, a name of :data:`shield.LAWS` (:func:`shield_arg`); a
                   comma-separated list where a command runs several laws
``--seed``         the first seed (:func:`seed_arg`)
``--seeds``        a count of seeds: the seeds are ``seed, seed + 1, ...`` (:func:`seeds_arg`)
``--n-agents``     swarm size(s) N: a comma-separated list where several make sense; where a
                   command takes one N, the same parser and more than one value is an error
                   (:func:`n_agents_arg`)
``--jobs``         worker processes (:func:`jobs_arg`)
``--out``          output folder (or run folder) of the command (:func:`out_arg`)
``--progress``     ``--progress/--no-progress``: progress bars (:func:`progress_arg`)
=================  ============================================================================

A list flag takes comma-separated values (``--n-agents 4,6``); space-separated tokens are
also accepted (``--n-agents 4 6``), which keeps the old ``nargs="+"`` spellings working.
Flags that were renamed keep their old spelling as a hidden alias (:data:`RENAMED_FLAGS`).

:func:`build_parser` makes the parser of one dataclass, or of subcommands (a mapping from
subcommand name to ``(dataclass, help)``); :func:`parse_into` parses ``argv`` into an
instance and runs its ``validate()`` (a ``ValueError`` there exits through
``parser.error``: code 2, one line naming the flag, never a traceback).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from dataclasses import MISSING
from typing import Any, Callable, Mapping, Sequence

from shield import LAWS

#: Old spelling -> new flag, per command (a subcommand is "prog sub"). The old spellings
#: still parse (hidden aliases); the README's "Command line" section lists them.
RENAMED_FLAGS: dict[str, dict[str, str]] = {
    "ca-eval": {"--episodes": "--seeds"},
    "ca-train": {"--run-dir": "--out"},
    "ca-validate": {"--laws": "--shield"},
    "ca-bench shield": {"--law": "--shield", "--sizes": "--n-agents"},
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


def key_value(text: str) -> tuple[str, Any]:
    """``KEY=VALUE``, VALUE parsed as JSON when possible; dashes in KEY become underscores."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    return key.strip().replace("-", "_"), value


def json_object(text: str) -> dict[str, Any]:
    """A JSON object."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"not valid JSON ({error}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object like '{{\"radius\": 20}}', got {text!r}")
    return value


def float_or_list(text: str) -> float | tuple[float, ...]:
    """A number, or a comma-separated list of numbers (a tuple)."""
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or a comma-separated list of numbers, got {text!r}") from None
    return values[0] if len(values) == 1 else values


def _float(text: str) -> float:
    return float(text)  # accepts "inf"; the dataclass rejects what it must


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


def shield_arg(default: str | Sequence[str] | None = "none", *, many: bool = False, choices: Sequence[str] = LAWS,
               help: str | None = None):
    """``--shield``: the shield law (one of ``choices``, from :data:`shield.LAWS`); with ``many``,
    a comma-separated list of laws (a list; ``default`` a list, or ``None``: all)."""
    choices = tuple(choices)
    if many:
        return list_arg(default, item=str, what="law names", choices=choices, metavar="LAW", flag="--shield",
                        help=f"{help or 'comma-separated shield laws'}; laws: {', '.join(choices)}")
    return arg(default, flag="--shield", choices=choices,
               help=help or "shield law between the policy and the vehicles")


def seed_arg(default: int = 0, *, help: str | None = None):
    """``--seed``: the first seed (an integer >= 0)."""
    return arg(default, flag="--seed", type=non_negative_int, metavar="S", help=help or "first seed")


def seeds_arg(default: int | None, *, help: str | None = None):
    """``--seeds``: a count of seeds; the seeds are ``seed, seed + 1, ...`` (an integer >= 1)."""
    return arg(default, flag="--seeds", type=positive_int, metavar="COUNT",
               help=help or "number of seeds: seed, seed + 1, ...")


def seed_list(seed: int, count: int) -> list[int]:
    """The seeds ``--seed S --seeds COUNT`` mean: ``[S, S + 1, ..., S + COUNT - 1]``."""
    return [seed + k for k in range(count)]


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


def _plain(text: str) -> str:
    """Drop reST markup: ``x`` -> x, :data:`x` -> x."""
    return re.sub(r":\w+:`([^`]*)`", r"\1", text).replace("``", "")


def infer_kwargs(f: dataclasses.Field) -> dict[str, Any]:
    """argparse keywords for a field without an explicit ``type`` or ``action``, from its annotation."""
    annotation = str(f.type)
    words = set(re.findall(r"\w+", annotation))
    is_optional = "None" in words
    if words & {"Sequence", "list", "tuple"}:
        if re.match(r"^\s*(float|int)\s*\|", annotation):
            return {"type": float_or_list, "metavar": "A|A1,A2,..."}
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


def add_fields(parser, cls: type, *, command: str | None = None, prefix: str = "", skip: Sequence[str] = (),
               overrides: Mapping[str, Any] | None = None, suppress_defaults: bool = False,
               default_label: str = "default") -> None:
    """Add one flag per field of dataclass ``cls`` to ``parser`` (a parser or an argument group).

    Args:
        command: the command's name, for its hidden old spellings in :data:`RENAMED_FLAGS`.
        prefix: prepended to each destination (``"config."``: the namespace keeps them apart).
        skip: fields that are not flags.
        overrides: ``{field: Field or metadata dict}`` replacing a field's parsing metadata (the
            field's own help text is kept), e.g. a shared flag for a foreign dataclass's field.
        suppress_defaults: unset flags are absent from the namespace (the dataclass applies its
            own default).
        default_label: the help text shows ``(<default_label>: <default>)``.
    """
    renamed = {new: old for old, new in RENAMED_FLAGS.get(command or "", {}).items()}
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
        if flag in renamed:
            parser.add_argument(renamed[flag], dest=dest, default=argparse.SUPPRESS, help=argparse.SUPPRESS, **kwargs)


def _not_flags(cls: type) -> list[str]:
    """Fields of an argument dataclass that are not flags: those without help metadata (a nested config)."""
    return [f.name for f in dataclasses.fields(cls) if "help" not in f.metadata]


def _renamed_epilog(command: str) -> str | None:
    renamed = RENAMED_FLAGS.get(command)
    if not renamed:
        return None
    return "renamed flags (the old spelling still works): " + ", ".join(f"{old} -> {new}" for old, new in renamed.items())


def build_parser(spec: type | Mapping[str, tuple[type, str]], *, prog: str, description: str | None = None,
                 formatter_class=argparse.HelpFormatter) -> argparse.ArgumentParser:
    """The parser of ``spec``: an argument dataclass, or ``{subcommand: (dataclass, help)}``.

    With subcommands the chosen name is stored under :data:`COMMAND_DEST`, and each
    subparser is kept in ``parser.subcommand_parsers`` (its ``error`` names the subcommand).
    """
    if not isinstance(spec, Mapping):
        parser = argparse.ArgumentParser(prog=prog, description=description, formatter_class=formatter_class,
                                         epilog=_renamed_epilog(prog))
        add_fields(parser, spec, command=prog, skip=_not_flags(spec))
        return parser
    parser = argparse.ArgumentParser(prog=prog, description=description, formatter_class=formatter_class)
    sub = parser.add_subparsers(dest=COMMAND_DEST, required=True, metavar="{" + ",".join(spec) + "}")
    parser.subcommand_parsers = {}
    for name, (cls, help_text) in spec.items():
        command = f"{prog} {name}"
        child = sub.add_parser(name, help=help_text, description=help_text, epilog=_renamed_epilog(command))
        add_fields(child, cls, command=command, skip=_not_flags(cls))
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
