"""``python -m shield.robust.precompile``: the cases it compiles make the law act, and bad flags exit 2."""

from __future__ import annotations

import pytest

from shield.robust import precompile


def test_every_case_is_a_certified_start_that_the_shield_overrides():
    # The planar stopping case, which the rest of the suite compiles anyway (cheap here): the head-on pairs start
    # certified and are overridden, so the episode runs the law's loops, not only its threat test.
    seconds, overridden = precompile.run_case(precompile.Case(2, "stopping"))
    assert overridden > 0 and seconds > 0
    labels = [case.label() for case in precompile.CASES]
    assert len(set(labels)) == len(labels)  # no case twice
    assert {(c.dim, c.certificate, c.engine) for c in precompile.CASES} == {
        (d, c, e) for d in (2, 3) for c in ("stopping", "timed") for e in ("compiled", "numpy")}


@pytest.mark.parametrize("dims", ["4", "2,x", ""])
def test_bad_dims_exit_2_naming_the_flag(dims, capsys):
    with pytest.raises(SystemExit) as exit_info:
        precompile.main(["--dims", dims])
    assert exit_info.value.code == 2 and "--dims" in capsys.readouterr().err
