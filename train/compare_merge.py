"""One ``ca-compare`` page of two runs: ``python -m train.compare_merge BASE EXTRA --out OUT``.

BASE and EXTRA are ``ca-compare`` results folders of the same preset, seeds and settings; EXTRA ran arms BASE
lacks, and usually some of BASE's as controls; ``--replace ARMS`` takes those arms' rows from EXTRA instead (a
rerun of arms whose code changed). OUT gets :func:`train.compare.merge_summaries`'s ``summary.json``
and its ``summary.md`` (which say, per control, whether the two runs' cells are equal), the bar charts and the
return-against-cost figure of every arm, the learning curves of EXTRA's trainings (``learning_curves.png``, redrawn
from the run folders its summary names, so run it where those lie) beside those BASE holds (its own, or those of
the run merged into it last, copied to ``learning_curves-COMMIT.png``, COMMIT the run's), and each arm's separation plot and GIF (copied: the controls' from BASE,
whose rows the page keeps). Nothing is trained or evaluated. Bad input exits 2 with one line.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any, Sequence

from train import cli
from train.compare import merge_summaries, markdown, plot_bars, plot_learning_curves, plot_return_cost
from train.provenance import provenance, short_commit


def read_summary(folder: Path, what: str) -> dict[str, Any]:
    """The ``summary.json`` of a results folder; ``ValueError`` naming ``what`` when it is missing or not one."""
    path = folder / "summary.json"
    summary = cli.read_json(path, what)
    if not isinstance(summary, dict) or not isinstance(summary.get("conditions"), dict):
        raise ValueError(f"argument {what}: {path} is not a ca-compare summary.json")
    return summary


def copy_file(source: Path, target: Path) -> bool:
    """Copy ``source`` to ``target`` atomically; False (nothing written) where ``source`` is missing."""
    if not source.is_file():
        return False
    with cli.atomic_path(target) as temporary:
        shutil.copyfile(source, temporary)
    return True


def merge_folders(base_dir: Path, extra_dir: Path, out: Path, argv: Sequence[str] | None = None,
                  note: str | None = None, replace: Sequence[str] = ()) -> dict[str, Any]:
    """Write the merged page of two results folders to ``out`` (module docstring) and return its summary;
    ``note``: a sentence the page adds to EXTRA's paragraph (e.g. a control checked outside the runs);
    ``replace``: arms of both runs whose rows (and separation plots and GIFs) are to be EXTRA's.

    Raises:
        ValueError: a folder without a readable summary, or runs that :func:`train.compare.merge_summaries`
            refuses to merge.
    """
    base, extra = read_summary(base_dir, "BASE"), read_summary(extra_dir, "EXTRA")
    try:
        merged = merge_summaries(base, extra, replace)
    except ValueError as error:
        raise ValueError(f"argument {'--replace' if str(error).startswith('replace') else 'EXTRA'}: {error}") from None
    out.mkdir(parents=True, exist_ok=True)
    run = merged["merged_runs"][-1]
    run["merged_by"] = provenance(argv, prog="python -m train.compare_merge")
    if note:
        run["note"] = note
    # Each run's learning curves keep a file of their own: this run's are learning_curves.png, the run whose curves
    # that name held in BASE (BASE's own, or the run merged into it last) gets learning_curves-COMMIT.png.
    for earlier in base_dir.glob("learning_curves-*.png"):
        if base_dir.resolve() != out.resolve():
            copy_file(earlier, out / earlier.name)
    previous = merged["merged_runs"][-2] if len(merged["merged_runs"]) > 1 else merged
    made = (previous.get("provenance") or {}).get("commit", "base")
    renamed = f"learning_curves-{short_commit(str(made))}.png"
    if copy_file(base_dir / "learning_curves.png", out / renamed):
        previous["learning_curves"] = renamed
    run["learning_curves"] = "learning_curves.png"
    for name in merged["conditions"]:
        source = extra_dir if name in run["arms"] else base_dir
        for file in (f"separation_{name}.png", f"episode_{name}.gif"):
            if source.resolve() != out.resolve():
                copy_file(source / file, out / file)
    plot_bars(merged, out)
    plot_return_cost(merged, out)
    plot_learning_curves(extra, out)
    cli.atomic_write_text(out / "summary.json", json.dumps(merged, indent=2))
    cli.atomic_write_text(out / "summary.md", markdown(merged))
    return merged


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m train.compare_merge", description=__doc__.split("\n\n")[0])
    parser.add_argument("base", metavar="BASE", help="the first ca-compare results folder (its rows are kept)")
    parser.add_argument("extra", metavar="EXTRA", help="the second results folder, with the arms BASE lacks")
    parser.add_argument("--out", required=True, metavar="PATH", help="the merged page's folder")
    parser.add_argument("--note", metavar="TEXT", help="a sentence added to EXTRA's paragraph on the page")
    parser.add_argument("--replace", metavar="ARMS", default="",
                        help="comma-separated arms of both runs whose rows are to be EXTRA's (a rerun)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Exit codes: 0 written, 2 bad arguments (one line on stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        cli.check_output_dir(args.out, "--out")
        words = cli.shown_command(argv, [args.note] if args.note else [])
        replace = [name for name in args.replace.split(",") if name]
        merged = merge_folders(Path(args.base), Path(args.extra), Path(args.out), words, args.note, replace)
    except ValueError as error:
        parser.error(str(error))
    print(f"compare_merge: {len(merged['conditions'])} arms in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
