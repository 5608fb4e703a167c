"""``--seeds``: a list of seeds, the same words in every command.

    parse_seeds("0,1,2")        # [0, 1, 2]
    parse_seeds("0-4")          # [0, 1, 2, 3, 4]  (a range, both ends included)
    parse_seeds("1-3,7")        # [1, 2, 3, 7]
    parse_seeds("5")            # [5]  (one seed; there is no count form: ``--seeds 0-4`` for five)
    seeds_text([0, 1, 2, 7])    # "0-2,7"

A results JSON records the list. Files written before ``--seeds`` took a list recorded a count from the first
seed: :func:`recorded_seeds` reads both.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

#: The most seeds one flag may list (a typo such as ``0-99999999`` is refused, not run).
MAX_SEEDS = 100_000


def parse_seeds(text: str) -> list[int]:
    """The seeds of ``text``: comma-separated integers >= 0 and ranges ``A-B`` (A <= B, both included).

    Raises:
        ValueError: an empty part, a part that is no integer or range, a negative seed, a descending range, a
            seed listed twice, or more than :data:`MAX_SEEDS` seeds.
    """
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"expected seeds such as 0,1,2 or 0-4, got {text!r}")
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        first, dash, last = part.partition("-")
        try:
            low = int(first)
            high = int(last) if dash else low
        except ValueError:
            raise ValueError(f"expected seeds such as 0,1,2 or 0-4 (integers >= 0), got {text!r}") from None
        if low < 0 or high < 0 or first.strip() != first or last.strip() != last:
            raise ValueError(f"expected seeds such as 0,1,2 or 0-4 (integers >= 0), got {text!r}")
        if high < low:
            raise ValueError(f"the range {part!r} runs backwards (write {high}-{low})")
        if len(seeds) + high - low + 1 > MAX_SEEDS:
            raise ValueError(f"at most {MAX_SEEDS} seeds, got more in {text!r}")
        seeds.extend(range(low, high + 1))
    seen: set[int] = set()
    for seed in seeds:
        if seed in seen:
            raise ValueError(f"seed {seed} listed twice in {text!r}")
        seen.add(seed)
    return seeds


def checked_seeds(seeds: Any, name: str = "seeds") -> list[int]:
    """``seeds`` as a list of distinct integers >= 0, or ``ValueError`` naming ``name`` (a count, as ``--seeds``
    once was, is refused: ``[0, 1, 2]``, not ``3``)."""
    if isinstance(seeds, (str, bytes)) or not isinstance(seeds, (list, tuple, range)):
        raise ValueError(f"{name}: a list of seeds such as [0, 1, 2], got {seeds!r}")
    out = []
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"{name}: seeds are integers >= 0, got {seed!r}")
        out.append(int(seed))
    if not out:
        raise ValueError(f"{name}: at least one seed")
    if len(set(out)) < len(out):
        raise ValueError(f"{name}: a seed listed twice in {out}")
    return out


def seed_range(seed: int, count: int) -> list[int]:
    """``[seed, seed + 1, ..., seed + count - 1]``: a command's default seeds from its ``--seed``."""
    return [seed + k for k in range(count)]


def seeds_text(seeds: Sequence[int]) -> str:
    """The shortest ``--seeds`` text of ``seeds``: runs of consecutive seeds as ``A-B`` (``"0-2,7"``)."""
    parts: list[str] = []
    seeds = [int(s) for s in seeds]
    k = 0
    while k < len(seeds):
        end = k
        while end + 1 < len(seeds) and seeds[end + 1] == seeds[end] + 1:
            end += 1
        parts.append(str(seeds[k]) if end == k else f"{seeds[k]}{',' if end == k + 1 else '-'}{seeds[end]}")
        k = end + 1
    return ",".join(parts)


def recorded_seeds(settings: Mapping[str, Any]) -> list[int]:
    """The seeds a results JSON's settings record: its ``seeds`` list, or, in a file written when ``--seeds`` was a
    count, ``seed, seed + 1, ...`` for that count (one seed, ``seed``, when neither is recorded)."""
    seeds = settings.get("seeds", 1)
    if isinstance(seeds, (list, tuple)):
        return [int(s) for s in seeds]
    return seed_range(int(settings.get("seed", 0)), int(seeds))
