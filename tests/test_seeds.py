"""train.seeds: --seeds lists seeds (0,1,2 or 0-4), the same way in every command; old results files' counts read."""

from __future__ import annotations

import pytest

from train.seeds import MAX_SEEDS, checked_seeds, parse_seeds, recorded_seeds, seeds_text


def test_lists_and_ranges_parse_and_print_back():
    assert parse_seeds("0,1,2") == [0, 1, 2]
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds(" 1-3, 7 ") == [1, 2, 3, 7]
    assert parse_seeds("5") == [5]
    for seeds in ([0, 1, 2, 7], [3], [0, 2, 3, 4, 9, 10], [5, 1], list(range(20))):
        assert parse_seeds(seeds_text(seeds)) == seeds
    assert seeds_text(range(20)) == "0-19" and seeds_text([0, 1]) == "0,1" and seeds_text([0, 1, 2, 7]) == "0-2,7"


@pytest.mark.parametrize("text, match", [
    ("", "expected seeds"), ("1,,2", "expected seeds"), ("-1", "expected seeds"), ("a", "expected seeds"),
    ("1.5", "expected seeds"), ("1--3", "expected seeds"), ("4-2", "runs backwards"), ("1,0-2", "listed twice"),
    (f"0-{MAX_SEEDS}", "at most"),
])
def test_bad_text_is_refused_saying_why(text, match):
    with pytest.raises(ValueError, match=match):
        parse_seeds(text)


def test_checked_seeds_refuses_a_count_and_bad_entries_naming_the_argument():
    assert checked_seeds((0, 3)) == [0, 3] and checked_seeds(range(2)) == [0, 1]
    for bad in (3, "0,1", [], [1, 1], [-1], [True], [1.0]):
        with pytest.raises(ValueError, match="^seeds: "):
            checked_seeds(bad)


def test_recorded_seeds_reads_lists_and_the_old_counts():
    assert recorded_seeds({"seed": 0, "seeds": [2, 3]}) == [2, 3]
    assert recorded_seeds({"seed": 1, "seeds": 2}) == [1, 2]  # written when --seeds was a count from --seed
    assert recorded_seeds({"seed": 4}) == [4]
