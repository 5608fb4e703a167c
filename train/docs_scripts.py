"""The experiment scripts under ``docs/`` (``docs/conditions/vmax.py`` and the others): one command line, their
cells (a :class:`train.grid.Grid`) run by :func:`train.grid.run_grid` on the one executor, a results JSON with
provenance.

A script builds its cells (:meth:`train.grid.Grid.product`) and names the function that runs one (a
module-level function of one :class:`train.grid.Cell`, returning a JSON-able row), and hands both to
:func:`run_script`:

    CELLS = Grid.product(Cell(law="robust", max_steps=2400), scenario=["crossing", "random"])
    def run_cell(cell: Cell) -> dict: ...
    if __name__ == "__main__":
        sys.exit(run_script(__file__, run_cell, lambda args: CELLS, description=__doc__))

which parses ``--out``, ``--jobs`` and ``--progress`` (and the fields of a :class:`ScriptArgs` subclass),
runs the cells on ``--jobs`` processes, prints each row as one JSON line as its cell finishes, and writes
``{"provenance": ..., "settings": ..., "rows": [...]}`` atomically to ``--out`` (under ``results/`` by default,
never into ``docs/``). SIGINT or SIGTERM ends it with one line and exit 130 or 143, writing nothing.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from train import cli
from train.executor import check_workers
from train.grid import run_grid
from train.provenance import SOURCE_ROOT, provenance


@dataclass
class ScriptArgs:
    """Arguments of every docs script: each field is a flag (:mod:`train.cli`); ``out`` gets the script's default."""

    out: str | None = cli.out_arg(None, help="results JSON (default: results/docs/NAME.json, NAME the script's)")
    jobs: int = cli.jobs_arg(1, help="parallel processes, one cell each")
    progress: bool = cli.progress_arg()

    def validate(self) -> None:
        """``ValueError`` naming the flag: ``--jobs`` below 1, or an ``--out`` no file can be written at (None: the
        script's default, checked by :func:`run_script`)."""
        check_workers(self.jobs, "--jobs")
        cli.check_output_file(self.out, "--out")


def results(rows: Sequence[Any], args: ScriptArgs, argv: Sequence[str] | None, prog: str) -> dict[str, Any]:
    """The results object of a run: its provenance, its arguments but ``out``, ``jobs`` and ``progress``
    (``settings``) and its rows, in cell order."""
    settings = {k: v for k, v in asdict(args).items() if k not in ("out", "jobs", "progress")}
    return {"provenance": provenance(argv, prog=prog), "settings": settings, "rows": list(rows)}


def read_rows(path: str | Path) -> list[Any]:
    """The rows of a results JSON: ``{"rows": [...]}`` (:func:`results`), or a bare list (files written before)."""
    data = json.loads(Path(path).read_text())
    return data if isinstance(data, list) else data["rows"]


def run_script(script: str, run_cell: Callable[[Any], Any], cells: Callable[[Any], Sequence[Any]],
               argv: Sequence[str] | None = None, *, description: str | None = None,
               spec: type = ScriptArgs) -> int:
    """Run a docs script (module docstring); returns its exit code (0 done, 130 or 143 interrupted).

    Args:
        script: the script's path (its ``__file__``): ``--out`` defaults to ``results/docs/NAME.json`` (NAME its
            file name less ``.py``), and the provenance names it from the repository root.
        run_cell: a module-level function of one cell, returning a JSON-able row (it runs in a worker).
        cells: of the parsed arguments (a ``spec`` instance), the cells (a :class:`train.grid.Grid`, or any
            sequence of jobs of ``run_cell``), in the order the rows are written;
            a ``ValueError`` it raises (naming the flag) is a bad argument.
        argv: the arguments (default: ``sys.argv[1:]``).
        description: the ``--help`` text (the script's docstring; its first paragraph).
        spec: :class:`ScriptArgs` or a dataclass subclass of it with the script's own flags.

    Bad arguments exit with code 2 and one line naming the flag (``SystemExit``).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    path = Path(script).resolve()
    name = path.stem
    try:
        shown = path.relative_to(SOURCE_ROOT).as_posix()
    except ValueError:
        shown = path.name
    prog = f"python {shown}"
    parser = cli.build_parser(spec, prog=prog, description=(description or "").split("\n\n")[0] or None)
    guard = cli.SignalGuard(name)
    with guard:
        try:
            args = cli.parse_into(parser, spec, argv)
            if args.out is None:
                args.out = str(Path("results") / "docs" / f"{name}.json")
            try:
                cli.check_output_file(args.out, "--out")
                jobs = list(cells(args))
            except ValueError as error:
                parser.error(str(error))
            rows = run_grid(jobs, run_cell, args.jobs, args.progress, name,
                            on_result=lambda k, row: print(json.dumps(row), flush=True))
            cli.atomic_write_text(args.out, json.dumps(results(rows, args, argv, prog), indent=1))
            guard.check()
        except KeyboardInterrupt as error:
            guard.stop()
            signum = cli.interrupt_signum(error)
            print(f"{name}: interrupted by {cli.signal_name(signum)}; nothing written", file=sys.stderr, flush=True)
            return cli.exit_code(signum)
    print(f"{name}: {len(rows)} rows in {args.out}", file=sys.stderr)
    return 0
