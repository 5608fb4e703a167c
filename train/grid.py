"""The one grid definition of every experiment of ``train/``: a :class:`Cell` per episode batch, a :class:`Grid`
as a product (or a union of products) of axes, and :func:`run_grid` that runs one on :mod:`train.executor`.

``ca-validate``'s table, ``ca-bench laws`` (the leaderboard), ``ca-envelope``, ``ca-search``, ``ca-compare``'s
evaluation (a trained model's path as the nominal) and the scripts under ``docs/`` build their cells here; their
renderers stay in their own modules:

    grid = Grid.product(Cell(max_steps=200), law=["none", "robust"],
                        row=[{"row": "crossing2", "scenario": "crossing", "n_agents": 2},
                             {"row": "antipodal8", "scenario": "antipodal", "n_agents": 8}],
                        nominal=["goal", "pursuer"])
    rows = run_grid(grid, measure, workers=2)          # measure(cell) -> row, in a worker, rows in grid order

An axis is a keyword of :meth:`Grid.product` with a sequence of values. A plain value sets the field of that
name (or, when no field has that name, the tag); a dict value sets several fields and tags at once (a row id
with its scenario and N; a named link with its conditions). Tags label a cell (``Cell.tags``: a row id, the
part of a grid) and are never passed to the run.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field, fields, replace
from itertools import product as cartesian
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from train.executor import run_jobs
from train.seeds import checked_seeds

#: EnvConfig.dim values a cell may take.
DIMS = (2, 3)


def law_takes_dim(law: str, dim: int) -> bool:
    """Whether ``law`` is defined for vehicles in ``dim`` dimensions (``LawSpec.dims``)."""
    from shield.registry import law_spec

    return dim in law_spec(law).dims


def _plain_dict(value: Any, name: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ValueError(f"Cell.{name}: a mapping, got {value!r}")
    return {str(k): v for k, v in value.items()}


@dataclass(frozen=True)
class Cell:
    """One cell of an experiment: one batch of episodes (one per seed) of one law on one scenario.

    Validated once, on construction: a ``ValueError`` names the field (``Cell.dt: ...``), or is the
    :class:`ca_env.config.EnvConfig` error for a combination it refuses.

    Attributes:
        law: shield law (a name of :data:`shield.LAWS` or ``"module:NAME"``).
        scenario: a name of :data:`ca_env.SCENARIOS`.
        n_agents: vehicles N.
        nominal: the nominal controller, the policy the shield filters: :func:`agents.make_policy`'s spec, a
            scripted policy's name (``goal``, ``pursuer``, ``info``, ...; seeded with the first seed) or a trained
            model's path (SB3 ``.zip``, MAPPO ``.pt``; ``ca-compare``'s evaluation).
        dt: control period, s.
        max_steps: episode length, steps.
        seeds: one episode per seed, all in one batch.
        dim: D, the dimension the vehicles fly in (2 or 3).
        conditions: the communication and sensing link (EnvConfig fields; empty: the ideal link).
        compensate: the law's ``compensate`` option (None: not passed; never passed to law ``none``).
        law_options: the law's other options, beside its defaults.
        start_check: ``EnvConfig.start_check`` (None: EnvConfig's default).
        env: other EnvConfig fields (``v_max``, ``task``, ``task_params``, ...).
        tags: labels (a row id, the part of a grid), not passed to the run.
    """

    law: str = "none"
    scenario: str = "antipodal"
    n_agents: int = 8
    nominal: str = "goal"
    dt: float = 0.05
    max_steps: int = 800
    seeds: tuple[int, ...] = (0,)
    dim: int = 2
    conditions: Mapping[str, Any] = field(default_factory=dict)
    compensate: bool | None = None
    law_options: Mapping[str, Any] = field(default_factory=dict)
    start_check: str | None = "off"
    env: Mapping[str, Any] = field(default_factory=dict)
    tags: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from agents import SCRIPTED
        from shield.registry import law_spec

        for name in ("law", "scenario", "nominal"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"Cell.{name}: a non-empty string, got {getattr(self, name)!r}")
        if self.nominal not in SCRIPTED and not self.nominal.endswith((".zip", ".pt")):
            raise ValueError(f"Cell.nominal: one of {list(SCRIPTED)} or a model's path (.zip, .pt), "
                             f"got {self.nominal!r}")
        if isinstance(self.n_agents, bool) or not isinstance(self.n_agents, int) or self.n_agents < 1:
            raise ValueError(f"Cell.n_agents: an integer >= 1, got {self.n_agents!r}")
        if isinstance(self.dt, bool) or not isinstance(self.dt, (int, float)) or not math.isfinite(self.dt) \
                or self.dt <= 0:
            raise ValueError(f"Cell.dt: a finite number > 0, got {self.dt!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ValueError(f"Cell.max_steps: an integer >= 1, got {self.max_steps!r}")
        if self.dim not in DIMS:
            raise ValueError(f"Cell.dim: one of {list(DIMS)}, got {self.dim!r}")
        if self.compensate is not None and not isinstance(self.compensate, bool):
            raise ValueError(f"Cell.compensate: True, False or None, got {self.compensate!r}")
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "seeds", tuple(checked_seeds(list(self.seeds) if isinstance(self.seeds, tuple)
                                                              else self.seeds, "Cell.seeds")))
        for name in ("conditions", "law_options", "env", "tags"):
            object.__setattr__(self, name, _plain_dict(getattr(self, name), name))
        try:
            law_spec(self.law)
        except ValueError as error:
            raise ValueError(f"Cell.law: {error}") from None
        self.config()  # the EnvConfig it runs under: its own checks of scenario, N, dt, link and env

    def config(self):
        """The :class:`ca_env.config.EnvConfig` of the cell's episodes."""
        from ca_env.config import EnvConfig

        extra = {} if self.start_check is None else {"start_check": self.start_check}
        return EnvConfig(scenario=self.scenario, n_agents=self.n_agents, dt=self.dt, max_steps=self.max_steps,
                         dim=self.dim, **extra, **self.env, **self.conditions)

    def shield_options(self) -> dict[str, Any]:
        """The options the law runs with: ``compensate`` (where set) and ``law_options``; none for law ``none``."""
        if self.law == "none":
            return {}
        return {**({} if self.compensate is None else {"compensate": self.compensate}), **self.law_options}

    def not_applicable(self) -> str | None:
        """Why the law does not apply to this cell: ``"dim"`` (a law not defined for ``dim``, e.g. a planar law in
        3-D), ``"n_agents"`` (a law for one N only), or None where it does."""
        from shield.registry import law_n_agents

        if not law_takes_dim(self.law, self.dim):
            return "dim"
        if (law_n_agents(self.law) or self.n_agents) != self.n_agents:
            return "n_agents"
        return None

    def value(self, name: str) -> Any:
        """The field ``name``, or else the tag ``name``; ``KeyError`` if neither."""
        if name in _FIELDS:
            return getattr(self, name)
        return self.tags[name]

    def key(self, names: Sequence[str]) -> str:
        """A stable label of the cell for JSON and merging: the values of ``names`` (fields or tags), joined by
        ``|``; numbers as ``format(x, "g")`` (``law|row|dt|nominal``: ``robust|antipodal8|0.05|goal``)."""
        return "|".join(format(v, "g") if isinstance(v, float) else str(v) for v in map(self.value, names))

    def but(self, **changes: Any) -> "Cell":
        """This cell with ``changes`` (fields, or tags by name), validated again."""
        return Cell(**_fields_and_tags(dict(self.tags), changes, base=self))


_FIELDS = tuple(f.name for f in fields(Cell))


def _fields_and_tags(tags: dict[str, Any], changes: Mapping[str, Any], base: Cell | None = None) -> dict[str, Any]:
    """Keyword arguments of :class:`Cell`: ``base``'s fields, ``changes`` that name fields, the others as tags."""
    out = {name: getattr(base, name) for name in _FIELDS} if base is not None else {}
    tags = dict(tags)
    for name, value in changes.items():
        if name == "tags":
            tags.update(value)
        elif name in _FIELDS:
            out[name] = value
        else:
            tags[name] = value
    out["tags"] = tags
    return out


@dataclass(frozen=True)
class Grid:
    """Cells in order: a product of axes (:meth:`product`), or a union of grids (``a + b``)."""

    cells: tuple[Cell, ...] = ()

    def __post_init__(self) -> None:
        cells = tuple(self.cells)
        for cell in cells:
            if not isinstance(cell, Cell):
                raise ValueError(f"Grid.cells: Cell objects, got {type(cell).__name__}")
        object.__setattr__(self, "cells", cells)

    @classmethod
    def product(cls, base: Cell | None = None, finish: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
                **axes: Iterable[Any]) -> "Grid":
        """Every combination of the axes' values, the first axis outermost, over ``base`` (default: ``Cell()``).

        Args:
            base: the fields every cell shares.
            finish: of each combination's fields and tags (one dict), the dict the cell is built from (for a
                field that depends on others, e.g. the episode length on dt).
            **axes: name -> values; a plain value sets the field ``name`` (or the tag, where no field has that
                name), a dict value sets its keys (fields or tags).

        Raises:
            ValueError: an axis without values, or a cell that does not validate.
        """
        base = Cell() if base is None else base
        names = list(axes)
        values = [list(axes[name]) for name in names]
        for name, vs in zip(names, values):
            if not vs:
                raise ValueError(f"Grid.product: axis {name!r} has no values")
        cells = []
        for combination in cartesian(*values):
            changes: dict[str, Any] = {}
            for name, value in zip(names, combination):
                if isinstance(value, Mapping):
                    changes.update(value)
                else:
                    changes[name] = value
            if finish is not None:
                changes = finish({**{n: getattr(base, n) for n in _FIELDS if n != "tags"}, **dict(base.tags),
                                  **changes})
            cells.append(base.but(**changes))
        return cls(tuple(cells))

    def __add__(self, other: "Grid") -> "Grid":
        if not isinstance(other, Grid):
            return NotImplemented
        return Grid(self.cells + other.cells)

    def __iter__(self) -> Iterator[Cell]:
        return iter(self.cells)

    def __len__(self) -> int:
        return len(self.cells)

    def __getitem__(self, index: int) -> Cell:
        return self.cells[index]

    def keys(self, names: Sequence[str]) -> list[str]:
        """Every cell's :meth:`Cell.key`, in order; ``ValueError`` if two cells share one (a key must name one
        cell for JSON and merging)."""
        keys = [cell.key(names) for cell in self.cells]
        shared = [key for key, count in Counter(keys).items() if count > 1]
        if shared:
            raise ValueError(f"Grid.keys: two cells share the key {shared[0]!r} (of {list(names)})")
        return keys

    def where(self, **values: Any) -> "Grid":
        """The cells whose fields or tags equal ``values``."""
        return Grid(tuple(c for c in self.cells if all(c.value(k) == v for k, v in values.items())))

    def split_seeds(self) -> "Grid":
        """Each cell once per seed, with that seed alone (a row per seed), the seeds innermost."""
        return Grid(tuple(replace(cell, seeds=(seed,)) for cell in self.cells for seed in cell.seeds))


def steps_for(t_sim: float, dt: float) -> int:
    """The episode length in steps of ``t_sim`` seconds at control period ``dt`` (rounded; may be 0)."""
    return int(round(t_sim / dt))


def rollout_cell(cell: Cell, policy: Any = None, record: bool = False, progress: bool = False,
                 reset_options: dict[str, Any] | None = None):
    """The cell's episodes, one per seed in one batch (:func:`train.rollout.rollout`): a
    :class:`train.rollout.RolloutResult`.

    Args:
        cell: the cell.
        policy: the nominal controller (default: ``make_policy(cell.nominal, config, seed=cell.seeds[0])``).
        record: keep the episodes (``RolloutResult.record``).
        progress: a progress bar over steps.
        reset_options: custom starts (:func:`train.rollout.rollout`).
    """
    from agents import make_policy
    from train.rollout import rollout

    config = cell.config()
    if policy is None:
        policy = make_policy(cell.nominal, config, seed=cell.seeds[0])
    return rollout(config, policy, list(cell.seeds), law=cell.law, shield_options=cell.shield_options(),
                   record=record, progress=progress, reset_options=reset_options)


def run_grid(cells: Grid | Sequence[Any], measure: Callable[[Any], Any], workers: int = 1, progress: bool = False,
             desc: str = "grid", labels: Sequence[str] | None = None,
             on_result: Callable[[int, Any], None] | None = None, cost: Callable[[Any], float] | None = None,
             ray_address: str | None = None, interrupted: Callable[[Any], int | None] | None = None) -> list[Any]:
    """``measure(cell)`` for every cell on :func:`train.executor.run_jobs`; the rows in the grid's order.

    Args:
        cells: a :class:`Grid` (or a sequence of jobs: :class:`Cell` objects or a command's own).
        measure: a module-level function of one cell returning its row (it runs in a worker).
        workers: processes (:func:`train.executor.run_jobs`).
        progress: a progress bar on stderr, labelled ``desc`` (and ``labels``, one per cell).
        on_result: called with ``(index in cells, row)`` as each cell finishes (a command saving what it has).
        cost: of a cell, its expected run time: the cells are started the longest first (the rows stay in the
            grid's order); None: in order.
        ray_address, interrupted: as :func:`train.executor.run_jobs`.

    Raises:
        KeyboardInterrupt: after the workers stopped (a signal).
    """
    cells = list(cells)
    order = list(range(len(cells)))
    if cost is not None:
        order.sort(key=lambda k: cost(cells[k]), reverse=True)
    rows: list[Any] = [None] * len(cells)

    def done(k: int, row: Any) -> None:
        rows[order[k]] = row
        if on_result is not None:
            on_result(order[k], row)

    run_jobs(measure, [cells[k] for k in order], workers, progress, desc, ray_address,
             None if labels is None else [labels[k] for k in order], interrupted, on_result=done)
    return rows
