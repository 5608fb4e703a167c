"""One leaderboard page of a run and its reruns: ``python -m train.leaderboard_merge BASE RERUN [RERUN ...] --out OUT``.

BASE and each RERUN are ``ca-bench laws`` results folders (``leaderboard.json``) of the same settings; a RERUN ran
part of the laws again (a law whose default changed, say), and its finished cells replace BASE's
(:func:`train.leaderboard.merge_reruns`). OUT gets the merged ``leaderboard.json``, its ``leaderboard.md`` (which
names every rerun, its command, commit and the cells it replaced) and ``leaderboard.png``. Nothing is run. Merging
into the page itself (``BASE`` = ``OUT`` = the docs copy) keeps its earlier reruns; a rerun merged already is refused.
Bad input exits 2 with one line.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Sequence

from train import cli
from train.leaderboard import merge_reruns, plot, render_markdown
from train.provenance import provenance


def read_leaderboard(folder: Path, what: str) -> dict[str, Any]:
    """The ``leaderboard.json`` of a results folder; ``ValueError`` naming ``what`` when it is missing or not one."""
    path = folder / "leaderboard.json"
    data = cli.read_json(path, what)
    if not isinstance(data, dict) or not all(isinstance(data.get(key), dict) for key in ("meta", "rows")) \
            or not isinstance(data.get("plan"), list):
        raise ValueError(f"argument {what}: {path} is not a ca-bench laws leaderboard.json")
    return data


def merge_folders(base_dir: Path, rerun_dirs: Sequence[Path], out: Path, argv: Sequence[str] | None = None,
                  notes: Sequence[str] = ()) -> dict[str, Any]:
    """Write the merged page of ``base_dir`` and ``rerun_dirs`` (in order, a later one's cells replacing an earlier
    one's) to ``out`` and return its data; ``notes``: paragraphs the page shows after its provenance.

    Raises:
        ValueError: a folder without a readable leaderboard, or a rerun that
            :func:`train.leaderboard.merge_reruns` refuses.
    """
    merged = read_leaderboard(base_dir, "BASE")
    reruns = [read_leaderboard(folder, "RERUN") for folder in rerun_dirs]
    merged_by = provenance(argv, prog="python -m train.leaderboard_merge")
    for folder, rerun in zip(rerun_dirs, reruns):
        try:
            merged = merge_reruns(merged, rerun)
        except ValueError as error:
            raise ValueError(f"argument RERUN {folder}: {error}") from None
        merged["reruns"][-1]["merged_by"] = merged_by
    if notes:
        merged["notes"] = list(notes)
    out.mkdir(parents=True, exist_ok=True)
    cli.atomic_write_text(out / "leaderboard.json", json.dumps(merged, indent=1) + "\n")
    cli.atomic_write_text(out / "leaderboard.md", render_markdown(merged))
    plot(merged, out / "leaderboard.png")
    return merged


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m train.leaderboard_merge", description=__doc__.split("\n\n")[0])
    parser.add_argument("base", metavar="BASE", help="the ca-bench laws results folder whose page it is")
    parser.add_argument("reruns", metavar="RERUN", nargs="+", help="results folders whose finished cells replace "
                        "BASE's, in order")
    parser.add_argument("--out", required=True, metavar="PATH", help="the merged page's folder")
    parser.add_argument("--note", metavar="TEXT", action="append", default=[],
                        help="a paragraph the page shows after its provenance (repeat for more; replaces BASE's notes)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Exit codes: 0 written, 2 bad arguments (one line on stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        cli.check_output_dir(args.out, "--out")
        words = cli.shown_command(argv, args.note)
        notes = args.note or read_leaderboard(Path(args.base), "BASE").get("notes", [])
        merged = merge_folders(Path(args.base), [Path(r) for r in args.reruns], Path(args.out), words, notes)
    except ValueError as error:
        parser.error(str(error))
    print(f"leaderboard_merge: {sum(len(r['keys']) for r in merged['reruns'])} cells from "
          f"{len(merged['reruns'])} rerun(s) in {args.out}/leaderboard.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
