"""``metrics.csv`` of a training run folder: its columns, and its truncation when a run resumes.

Shared by both training backends (:mod:`train.train`, SB3; :mod:`train.rllib`, RLlib), so
that the RLlib backend writes the same file without importing the command that runs it.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from train.cli import atomic_write_text

METRIC_COLUMNS = (
    "timesteps", "wall_time_s", "agent_steps_per_s", "episodes", "ep_return_mean", "goals_reached",
    "violations_per_1000_agent_steps", "episodes_with_violation", "min_separation", "intervention_rate", "mean_correction",
)


def truncate_metrics(path: Path, timesteps: int) -> None:
    """Drop the rows of ``metrics.csv`` logged after the checkpoint a run resumes from (a run killed
    after a periodic checkpoint logged rollouts that the resumed run trains again)."""
    if not path.is_file():
        return
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
        columns = reader.fieldnames or METRIC_COLUMNS
    keep = [row for row in rows if _row_steps(row) <= timesteps]
    if len(keep) == len(rows):
        return
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns)
    writer.writeheader()
    writer.writerows(keep)
    atomic_write_text(path, text.getvalue())


def _row_steps(row: dict) -> float:
    try:
        return float(row.get("timesteps") or "nan")
    except ValueError:
        return math.nan
