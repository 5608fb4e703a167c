"""train.executor: the one executor of the grids. The same results here and in a pool, one line and exit 128 + the
signal's number under SIGINT or SIGTERM (to the parent, or to the whole process group as a Ctrl-C is), workers
stopped, and the grid commands' results JSON whole."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from train import cli, executor

ROOT = Path(__file__).resolve().parents[1]


def _square(k: int) -> int:
    return k * k


def _fail_on_two(k: int) -> int:
    if k == 2:
        raise RuntimeError("job two failed")
    return k


def test_results_are_in_job_order_here_and_in_a_pool():
    seen = []
    for workers in (1, 2, 3):
        assert executor.run_jobs(_square, range(7), workers=workers,
                                 on_result=lambda k, r: seen.append((k, r))) == [k * k for k in range(7)]
        assert sorted(seen) == [(k, k * k) for k in range(7)]
        seen.clear()
    assert executor.run_jobs(_square, [], workers=2) == []


def test_a_failing_job_raises_its_error_in_the_parent():
    for workers in (1, 2):
        with pytest.raises(RuntimeError, match="job two failed"):
            executor.run_jobs(_fail_on_two, range(4), workers=workers)


def test_bad_arguments_are_refused_naming_them():
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="workers"):
            executor.run_jobs(_square, [1], workers=bad)
    with pytest.raises(ValueError, match="labels"):
        executor.run_jobs(_square, [1, 2], labels=["one"])


def test_an_interrupted_result_stops_the_run_as_its_signal():
    started = []

    def job(k):
        started.append(k)
        return {"interrupted": k == 1}

    with pytest.raises(cli.Interrupted) as caught:
        executor.run_jobs(job, range(4), interrupted=lambda r: signal.SIGTERM if r["interrupted"] else None)
    assert caught.value.signum == signal.SIGTERM and started == [0, 1]  # the next job never started


def test_validation_cells_are_identical_serial_and_in_a_pool():
    from train import validate

    s = validate.settings(True, 0, 2, t_sim=2.0)
    s.update(rows=["crossing2", "line6"], laws=["none", "robust"])
    s["seeds"] = [0, 1]
    tasks = validate.cell_tasks(validate.table_grid(s), per_seed=False)
    serial = executor.run_jobs(validate.run_task, tasks, workers=1)
    pooled = executor.run_jobs(validate.run_task, tasks, workers=2)

    def figures(results):
        return [(kind, key, {k: v for k, v in r.items() if k != "wall_s"}) for kind, key, r in results]

    assert len(serial) == len(tasks) >= 4 and all(r["status"] == "done" for _, _, r in serial)
    assert figures(serial) == figures(pooled)


SCRIPT = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path
    from train import cli, executor

    folder = Path(sys.argv[1])

    def slow(k):
        (folder / f"worker-{os.getpid()}").write_text("")
        time.sleep(60)
        return k

    try:
        with cli.SignalGuard("grid"):
            executor.run_jobs(slow, range(4), workers=int(sys.argv[2]))
    except KeyboardInterrupt as error:
        signum = cli.interrupt_signum(error)
        print(f"grid: interrupted by {cli.signal_name(signum)}", file=sys.stderr)
        sys.exit(cli.exit_code(signum))
""")


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return True
    return state in ("Z", "X")  # a zombie waits for init to reap it: it runs nothing


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("signum, group", [(signal.SIGINT, False), (signal.SIGTERM, False), (signal.SIGINT, True),
                                           (signal.SIGTERM, True)])
def test_a_signal_ends_the_run_in_one_line_and_stops_every_worker(signum, group, workers, tmp_path):
    process = subprocess.Popen([sys.executable, "-c", SCRIPT, str(tmp_path), str(workers)], cwd=ROOT,
                               env={**os.environ, "PYTHONPATH": str(ROOT)}, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(tmp_path.glob("worker-*"))) < min(workers, 2):
        time.sleep(0.05)
    assert process.poll() is None, process.stderr.read()
    if group:  # a Ctrl-C at the terminal: the whole process group, workers included (they ignore it)
        os.killpg(process.pid, signum)
    else:
        process.send_signal(signum)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 128 + signum, stderr
    assert stderr.strip().splitlines() == [f"grid: interrupted by {signal.Signals(signum).name}"], stderr
    pids = [int(path.name.split("-")[1]) for path in tmp_path.glob("worker-*")]
    assert pids and all(_gone(pid) for pid in pids), pids


def _run_until(argv, ready, signum, out):
    process = subprocess.Popen([sys.executable, "-m", *argv, "--no-progress", "--out", str(out)], cwd=ROOT,
                               env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None and not ready():
        time.sleep(0.05)
    assert process.poll() is None, process.communicate()[1][-2000:]
    process.send_signal(signum)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 128 + signum, stderr[-2000:]
    assert "Traceback" not in stderr and len(stderr.strip().splitlines()) == 1, stderr[-2000:]
    for path in out.rglob("*"):
        assert not path.name.startswith("."), f"temporary file left: {path}"
    return stderr


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_ca_validate_interrupted_keeps_a_whole_results_json_with_provenance(signum, tmp_path):
    out = tmp_path / "v"
    # Every law on the quick rows, 30 s each, on two workers: a minute of work or more, stopped once the first row
    # is saved.
    path = out / "validation.json"

    def first_row():
        try:
            return bool(json.loads(path.read_text())["table"]["rows"])
        except (OSError, ValueError, KeyError):
            return False

    stderr = _run_until(["train.validate", "--preset", "quick", "--sections", "3", "--t-sim", "30", "--jobs", "2"],
                        first_row, signum, out)
    assert "interrupted" in stderr
    data = json.loads(path.read_text())
    assert data["table"]["rows"] and data["meta"]["finished"] is None
    assert {"command", "commit", "date", "machine", "versions"} <= set(data["provenance"])


def test_ca_envelope_interrupted_writes_nothing_and_says_so_in_one_line(tmp_path):
    out = tmp_path / "e"
    started = time.monotonic()
    stderr = _run_until(["train.envelope", "--jobs", "2"], lambda: time.monotonic() - started > 8, signal.SIGTERM,
                        out)
    assert "ca-envelope: interrupted by SIGTERM" in stderr
    assert not (out / "envelope.json").exists()


def test_ca_bench_laws_interrupted_keeps_a_whole_leaderboard_json(tmp_path):
    out = tmp_path / "l"
    path = out / "leaderboard.json"

    def first_row():
        try:
            return bool(json.loads(path.read_text())["rows"])
        except (OSError, ValueError, KeyError):
            return False

    # Every law on the quick rows: tens of cells, stopped once the first is saved.
    stderr = _run_until(["train.bench", "laws", "--preset", "quick", "--jobs", "2"], first_row, signal.SIGINT, out)
    assert "ca-bench: interrupted" in stderr
    data = json.loads(path.read_text())
    assert data["rows"] and data["meta"]["finished"] is None and set(data["provenance"]) >= {"command", "commit"}


@pytest.mark.slow
def test_ca_compare_sigterm_during_pooled_training_keeps_a_checkpoint_per_training(tmp_path):
    """SIGTERM to ca-compare while two trainings run in the pool: the executor sends SIGTERM on to the workers,
    each training saves its checkpoint and stops; the parent ends in one line, exit 143."""
    out = tmp_path / "c"

    def both_logging():
        logs = list(out.glob("runs/*/metrics.csv"))
        return len(logs) == 2 and all(len(log.read_text().splitlines()) >= 2 for log in logs)

    stderr = _run_until(["train.compare", "--preset", "tiny", "--timesteps", "10000000", "--arms",
                         "unshielded,shielded", "--jobs", "2"], both_logging, signal.SIGTERM, out)
    assert "interrupted by SIGTERM during training" in stderr
    runs = sorted(out.glob("runs/*"))
    assert len(runs) == 2 and all((run / "checkpoint.zip").is_file() and not (run / "model.zip").exists()
                                  for run in runs), [sorted(p.name for p in run.iterdir()) for run in runs]


def test_search_study_is_identical_serial_and_in_a_pool(tmp_path):
    from train import search_study

    def study(jobs):
        args = cli.parse_into(search_study.build_parser(), search_study.SearchStudyArgs,
                              ["--seeds", "0-1", "--max-steps", "30", "--n-agents", "3", "--jobs", str(jobs),
                               "--no-progress", "--task-params", '{"n_particles": 200}', "--out", str(tmp_path)])
        summary = search_study.run_study(args)
        for entry in summary["laws"].values():
            entry.pop("wall_time_s")
        return summary

    serial, pooled = study(1), study(2)
    assert serial["laws"] == pooled["laws"] and serial["seeds"] == [0, 1]
    for law in serial["_traces"]:
        np.testing.assert_array_equal(serial["_traces"][law], pooled["_traces"][law])
    assert pooled["_record"] is not None  # the last law's recorded episode came back from its worker
