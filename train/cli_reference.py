"""The command-line reference, generated from the argument dataclasses: ``python -m train.cli_reference``.

Writes ``docs/cli.md`` (atomically): every console script and subcommand, each flag with its
metavar, default and help text as ``--help`` shows them, and the retired spellings
(:data:`train.cli.RETIRED_FLAGS`) with their replacements. ``--check`` compares the committed
file with the generated text instead (exit 1 when they differ).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import Sequence

from train import cli

#: Console script -> the module whose ``build_parser()`` makes its parser (pyproject's [project.scripts]).
COMMANDS = {
    "ca-train": "train.train",
    "ca-eval": "train.evaluate",
    "ca-compare": "train.compare",
    "ca-validate": "train.validate",
    "ca-bench": "train.bench",
    "ca-envelope": "train.envelope",
    "ca-search": "train.search_study",
}
#: Where the reference is committed, from the repository root.
REFERENCE = Path("docs") / "cli.md"


def parsers() -> dict[str, argparse.ArgumentParser]:
    """``{command: parser}`` for every console script, a subcommand as ``"prog sub"``, in :data:`COMMANDS` order."""
    out: dict[str, argparse.ArgumentParser] = {}
    for command, module in COMMANDS.items():
        parser = importlib.import_module(module).build_parser()
        out[command] = parser
        for name, child in getattr(parser, "subcommand_parsers", {}).items():
            out[f"{command} {name}"] = child
    return out


def _cell(text: str) -> str:
    return " ".join(text.split()).replace("|", "\\|")


def _flag(action: argparse.Action) -> str:
    flags = ", ".join(action.option_strings)
    if action.nargs == 0:
        return flags
    metavar = action.metavar or (action.dest.upper() if action.choices is None else None)
    if metavar is None:
        metavar = "{" + ",".join(str(c) for c in action.choices) + "}"
    return f"{flags} {metavar}"


def _help(action: argparse.Action) -> str:
    text = (action.help or "") % {"default": action.default, "prog": ""} if action.help else ""
    if action.choices is not None and action.metavar is not None and not isinstance(action.choices, dict):
        listed = ", ".join(str(c) for c in action.choices)
        if listed not in text:
            text += f" (one of: {listed})"
    return text


def reference() -> str:
    """The Markdown text of ``docs/cli.md``."""
    lines = ["# Command-line reference", "",
             "Written by `python -m train.cli_reference` from the argument dataclasses of `train/` "
             "(do not edit by hand; a test checks that this file is what the code generates). Every flag's "
             "text is the one `--help` prints.", ""]
    retired = [(command, old, new) for command, table in cli.RETIRED_FLAGS.items() for old, new in table.items()]
    for command, parser in parsers().items():
        lines += [f"## {command}", ""]
        if getattr(parser, "subcommand_parsers", None):
            lines += ["Subcommands: " + ", ".join(f"`{command} {name}`" for name in parser.subcommand_parsers), ""]
            continue
        description = (parser.description or "").strip().split("\n\n")[0]
        if description:
            lines += [" ".join(description.split()), ""]
        lines += ["| flag | help |", "| --- | --- |"]
        for action in parser._actions:
            if action.help == argparse.SUPPRESS or not action.option_strings or isinstance(action, argparse._HelpAction):
                continue
            lines.append(f"| `{_cell(_flag(action))}` | {_cell(_help(action))} |")
        lines.append("")
    lines += ["## Retired flags", "",
              "A retired spelling exits with code 2 and one line naming its replacement.", "",
              "| command | retired | use instead |", "| --- | --- | --- |"]
    lines += [f"| {command} | `{old}` | `{new}` |" for command, old, new in retired]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m train.cli_reference [--out PATH] [--check]``. Exit codes: 0 written or equal, 1 differs, 2 bad
    arguments."""
    parser = argparse.ArgumentParser(prog="python -m train.cli_reference", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default=str(REFERENCE), metavar="PATH", help=f"the file (default: {REFERENCE})")
    parser.add_argument("--check", action="store_true", help="compare the file with the generated text; write nothing")
    args = parser.parse_args(argv)
    text = reference()
    path = Path(args.out)
    if args.check:
        same = path.is_file() and path.read_text(encoding="utf-8") == text
        print(f"{path}: {'up to date' if same else 'differs from the generated reference; run python -m train.cli_reference'}")
        return 0 if same else 1
    cli.atomic_write_text(path, text)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
