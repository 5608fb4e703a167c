"""Where a results file came from: the command, commit, date, machine and package versions that made it.

Every results writer of ``train/`` stores :func:`provenance` under the top-level key ``"provenance"`` of
its JSON and starts its markdown page with :func:`markdown_header` of it (after the page's title), so
that the commit is within a page's first lines. A page re-rendered from its JSON shows the provenance
recorded there: the run that made the figures, not the re-render.

    prov = provenance(["--preset", "quick"], prog="ca-validate")
    prov["command"]          # 'ca-validate --preset quick'
    markdown_header(prov)    # 'Made by `ca-validate --preset quick` at commit 0fd1286 (2026-12-23 15:50 UTC) on ...'

Nothing here fails: a missing git, a tree that is no git checkout, an unreadable ``/proc`` or an absent
package gives ``"unknown"`` or ``"absent"`` in its field.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

#: The distributions whose versions are recorded (``importlib.metadata`` names); this package last.
PACKAGES = ("numpy", "numba", "torch", "stable-baselines3", "pettingzoo", "gymnasium", "quadswarm-shield")
#: The source tree of this package (the folder holding ``train/``).
SOURCE_ROOT = Path(__file__).resolve().parents[1]
UNKNOWN = "unknown"


def _git(root: Path, *args: str) -> str | None:
    """``git -C root ARGS`` stdout, stripped; None when git is absent or fails (never raises)."""
    if shutil.which("git") is None:
        return None
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=20,
                              env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"})  # a read must not take the index lock
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def source_commit(root: str | os.PathLike | None = None) -> str:
    """The commit of the source tree ``root`` (default: this package's), ``+dirty`` appended when a tracked
    file differs from it. An installed copy (``root`` not the top of a git checkout: an installed copy inside
    some other repository is not that repository's commit) gives the commit it was built from
    (:func:`built_commit`), else ``"unknown"``."""
    root = Path(SOURCE_ROOT if root is None else root).resolve()
    top = _git(root, "rev-parse", "--show-toplevel")
    if not top or Path(top).resolve() != root:
        return built_commit(root)
    head = _git(root, "rev-parse", "HEAD")
    if not head:
        return UNKNOWN
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    return head + ("+dirty" if status is None or status else "")  # a status that cannot be read: not clean


#: The file that ``setup.py`` writes into a built package: the commit it was built from.
BUILD_COMMIT = Path("train") / "BUILD_COMMIT"


def built_commit(root: str | os.PathLike | None = None) -> str:
    """The commit recorded in ``root/train/BUILD_COMMIT`` when the package was built (``pip install .``
    from a git checkout; ``setup.py``), or ``"unknown"`` when there is no such record."""
    record = Path(SOURCE_ROOT if root is None else root) / BUILD_COMMIT
    try:
        text = record.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError):
        return UNKNOWN
    head = text.partition("+")[0]
    ok = len(head) == 40 and all(c in "0123456789abcdef" for c in head) and text in (head, head + "+dirty")
    return text if ok else UNKNOWN


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as lines:
            for line in lines:
                key, _, value = line.partition(":")
                if key.strip() in ("model name", "Model", "Hardware", "cpu model"):
                    return value.strip()
    except OSError:
        pass
    return platform.processor() or UNKNOWN


def _memory_gib() -> float | None:
    try:
        with open("/proc/meminfo", encoding="utf-8") as lines:
            for line in lines:
                if line.startswith("MemTotal:"):
                    return round(int(line.split()[1]) / 2**20, 1)  # kB
    except (OSError, ValueError, IndexError):
        pass
    try:
        return round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (AttributeError, ValueError, OSError):
        return None


def _gpu() -> str:
    """The GPUs by name, or ``"none"``. Asks torch only when it is already imported (importing it costs
    seconds), else ``nvidia-smi`` when there is one."""
    torch = sys.modules.get("torch")
    if torch is not None:
        try:
            if torch.cuda.is_available():
                return ", ".join(torch.cuda.get_device_name(k) for k in range(torch.cuda.device_count()))
        except Exception:  # a broken CUDA set-up must not stop a results write  # noqa: BLE001
            pass
    if shutil.which("nvidia-smi"):
        try:
            done = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                                  text=True, timeout=20)
            names = [line.strip() for line in done.stdout.splitlines() if line.strip()]
            if done.returncode == 0 and names:
                return ", ".join(names)
        except (OSError, subprocess.SubprocessError):
            pass
    return "none"


def machine() -> dict[str, Any]:
    """``platform`` (system and architecture), ``cpu`` (model), ``cores``, ``memory_gib`` (None if unknown)
    and ``gpu`` (names, or ``"none"``) of this machine."""
    return {"platform": f"{platform.system()} {platform.machine()}".strip() or UNKNOWN, "cpu": _cpu_model(),
            "cores": os.cpu_count(), "memory_gib": _memory_gib(), "gpu": _gpu()}


def versions() -> dict[str, str]:
    """Python's version and those of :data:`PACKAGES` (``"absent"`` where not installed)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


def command_line(argv: Sequence[str] | None = None, prog: str | None = None) -> str:
    """``prog`` and ``argv``, shell-quoted: ``ca-validate --preset quick --out results/validation``.

    Args:
        argv: the arguments after the program (default: ``sys.argv[1:]``).
        prog: the console script's name, e.g. ``ca-bench`` (a subcommand such as ``laws`` stays in ``argv``);
            default: the file name of ``sys.argv[0]``.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    prog = prog or (Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python")
    return " ".join([prog] + [shlex.quote(str(word)) for word in argv])


def provenance(argv: Sequence[str] | None = None, prog: str | None = None,
               root: str | os.PathLike | None = None) -> dict[str, Any]:
    """What made a results file: ``command`` (:func:`command_line`), ``commit`` (:func:`source_commit` of
    ``root``), ``date`` (UTC, ISO 8601, seconds), ``machine`` (:func:`machine`) and ``versions``
    (:func:`versions`). JSON-able; never raises."""
    return {"command": command_line(argv, prog), "commit": source_commit(root),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "machine": machine(), "versions": versions()}


def short_commit(commit: str) -> str:
    """``0fd1286`` for a full hash (``+dirty`` kept), ``unknown`` as it is."""
    head, plus, dirty = commit.partition("+")
    return (head[:7] if len(head) == 40 else head) + plus + dirty


def _date_text(date: str) -> str:
    try:
        moment = datetime.datetime.fromisoformat(date).astimezone(datetime.timezone.utc)
    except (TypeError, ValueError):
        return str(date)
    return moment.strftime("%Y-%m-%d %H:%M UTC")


def markdown_header(prov: Mapping[str, Any] | None, command: str | None = None) -> str:
    """The lines a results page starts with (after its title): command, commit, date, machine, versions.

    Args:
        prov: a :func:`provenance` record, as read back from a results JSON; None for a JSON written before
            provenance was recorded.
        command: the command to name when ``prov`` is None (e.g. one reconstructed from recorded settings).

    Returns:
        ``Made by `CMD` at commit abc1234 (2026-12-23 15:50 UTC) on Linux x86_64, 2 cores, 24 GiB, no GPU.``
        and a second line with the CPU and the versions; without ``prov``, one line saying what is not recorded.
    """
    if not prov:
        if command is None:
            return "Command, commit, date and machine not recorded (a results file written before provenance was)."
        return (f"Made by `{command}`; commit, date and machine not recorded (a results file written before "
                "provenance was).")
    m = prov.get("machine") or {}
    v = prov.get("versions") or {}
    listed = ", ".join(f"{name} {version}" for name, version in v.items())
    return (f"Made by `{prov.get('command', UNKNOWN)}` at commit {short_commit(str(prov.get('commit', UNKNOWN)))} "
            f"({_date_text(prov.get('date', UNKNOWN))}) on {_machine_text(m)}.\n"
            f"CPU: {m.get('cpu', UNKNOWN)}. Versions: {listed}.")


def _machine_text(m: Mapping[str, Any]) -> str:
    gpu = m.get("gpu", UNKNOWN)
    memory = m.get("memory_gib")
    return ", ".join([str(m.get("platform", UNKNOWN)), f"{m.get('cores', '?')} cores"]
                     + ([f"{memory:g} GiB"] if isinstance(memory, (int, float)) else [])
                     + ["no GPU" if gpu == "none" else f"GPU {gpu}"])


def runs_header(records: Sequence[Mapping[str, Any] | None], what: str) -> str:
    """The first line of a page laid out from several runs' JSONs (a sweep): their commits, dates and machines.

    Args:
        records: each run's recorded :func:`provenance` (None for a run written before it was recorded).
        what: the runs, e.g. ``"`ca-bench laws` runs"``.

    Returns:
        ``Made by the 2 `ca-bench laws` runs listed below at commit abc1234 (2026-12-23 15:50 UTC to ...) on ...``
    """
    known = [r for r in records if r]
    missing = len(records) - len(known)
    if not known:
        return f"Made by the {len(records)} {what} listed below; commit, date and machine not recorded."
    commits = list(dict.fromkeys(short_commit(str(r.get("commit", UNKNOWN))) for r in known))
    dates = sorted(_date_text(r.get("date", UNKNOWN)) for r in known)
    machines = list(dict.fromkeys(_machine_text(r.get("machine") or {}) for r in known))
    return (f"Made by the {len(records)} {what} listed below at commit{'s' if len(commits) > 1 else ''} "
            f"{', '.join(commits)} ({dates[0]}" + (f" to {dates[-1]}" if dates[-1] != dates[0] else "") + ") on "
            + "; ".join(machines) + (f"; {missing} of them without a recorded provenance" if missing else "") + ".")
