"""The layer around the robust law's compiled kernels: its memos of checked inputs keep every check (issue 22, item 4)."""

import math

import numpy as np
import pytest

from ca_env.checks import exact_key
from shield import Shield, filter_accelerations


def _scene(n=6, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-6, 6, (n, 2)), rng.normal(size=(n, 2)), rng.normal(size=(n, 2))


def test_exact_key_tells_apart_what_a_check_or_the_law_could():
    assert exact_key((True,)) != exact_key((1,))  # a Flag accepts one, a Range the other
    assert exact_key((1,)) != exact_key((1.0,))
    assert exact_key((0.0,)) != exact_key((-0.0,))  # the turn's sign of zero reaches the law's bits
    assert exact_key(("0x1.0000000000000p+0",)) != exact_key((1.0,))
    assert exact_key(("robust", 2.0, None)) == exact_key(("robust", 2.0, None))
    for unkeyed in (math.nan, np.float64(2.0), np.bool_(True), [1.0], (1.0,)):
        assert exact_key(("robust", unkeyed)) is None


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_a_refused_option_is_refused_every_time_after_an_accepted_one(engine):
    p, v, a = _scene()
    good = dict(d_min=2.0, a_max=1.7, dt=0.05, engine=engine, certificate="timed")
    filter_accelerations(p, v, a, **good)
    filter_accelerations(p, v, a, **good)  # the accepted inputs, now memoized
    for bad, message in ((dict(good, certificate="tiimed"), "certificate"), (dict(good, engine=True), "engine"),
                         (dict(good, d_min=-2.0), "d_min"), (dict(good, dt=math.nan), "dt"),
                         (dict(good, turn=math.nan), "turn"), (dict(good, keep_moving=1), "keep_moving"),
                         (dict(good, creep_speed=-1.0), "creep_speed")):
        for _ in range(2):
            with pytest.raises(ValueError, match=message):
                filter_accelerations(p, v, a, **bad)
    # The arrays are checked on every call, memo or not.
    bad_positions = p.copy()
    bad_positions[2, 1] = math.nan
    for _ in range(2):
        with pytest.raises(ValueError, match="positions contains NaN or inf"):
            filter_accelerations(bad_positions, v, a, **good)
        with pytest.raises(ValueError, match="velocities contains NaN or inf"):
            filter_accelerations(p, np.where(bad_positions != bad_positions, np.inf, v), a, **good)


def test_true_and_one_are_checked_apart():
    p, v, a = _scene()
    filter_accelerations(p, v, a, d_min=2.0, a_max=1.7, dt=0.05, keep_moving=True)
    with pytest.raises(ValueError, match="keep_moving"):
        filter_accelerations(p, v, a, d_min=2.0, a_max=1.7, dt=0.05, keep_moving=1)
    Shield("robust", 2.0, 0.05, {"keep_moving": True})
    with pytest.raises(ValueError, match="keep_moving"):
        Shield("robust", 2.0, 0.05, {"keep_moving": 1})


@pytest.mark.parametrize("certificate", ["stopping", "timed"])
def test_the_one_call_results_own_their_rows(certificate):
    """The one compiled call returns its arrays as rows of a few blocks: writing into one output leaves the others."""
    p, v, a = _scene(12, 3)
    p *= 0.4
    result = filter_accelerations(p, v, a, d_min=2.0, a_max=1.7, dt=0.05, engine="compiled", certificate=certificate)
    assert result.active.any()  # the scene is crowded: the law overrode someone
    nominal, threats, engaged = result.nominal.copy(), result.threats.copy(), result.engaged.copy()
    result.accelerations[...] = 0.0
    result.active[...] = ~result.active
    assert np.array_equal(result.nominal, nominal) and np.array_equal(result.threats, threats)
    assert np.array_equal(result.engaged, engaged)


def _outcome(p, v, a, a_max):
    try:
        result = filter_accelerations(p, v, a, d_min=2.0, a_max=a_max, dt=0.05, law="none")
    except ValueError as error:
        return str(error)
    return result.accelerations.tobytes()


@pytest.mark.parametrize("dim", [2, 3])
def test_the_compiled_bounds_pass_accepts_and_refuses_as_the_checks_do(dim):
    """Writeable float64 arrays take the one compiled pass over the bounds; read-only copies of the same arrays take
    the numpy checks. Every bad value, and each bound itself, gets the same answer (and message) from both."""
    import shield.robust.compiled  # noqa: F401 -- loads numba, as the robust law does: the compiled pass is on

    rng = np.random.default_rng(7)
    limits = {0: 1e9, 1: 1e6, 2: 1e9}
    cases = 0
    for which in range(4):
        for bad in (math.nan, math.inf, -math.inf, "above", "at", "below_range", "at_range", "above_range"):
            arrays = [rng.normal(size=(2, 5, dim)) for _ in range(3)] + [np.full((2, 5), 1.7)]
            k = tuple(rng.integers(0, s) for s in arrays[which].shape)
            if bad == "above":
                bad = np.nextafter(limits[which], np.inf) if which < 3 else np.nextafter(1e6, np.inf)
            elif bad == "at":
                bad = -limits[which] if which < 3 else 1e6
            elif bad == "below_range":
                bad = np.nextafter(1e-6, 0.0) if which == 3 else 0.5
            elif bad == "at_range":
                bad = 1e-6 if which == 3 else -0.0
            elif bad == "above_range":
                bad = 2e6 if which == 3 else 3e8
            arrays[which][k] = bad
            frozen = [array.copy() for array in arrays]
            for array in frozen:
                array.flags.writeable = False
            assert _outcome(*arrays) == _outcome(*frozen), (which, bad)
            cases += 1
    assert cases == 32


def test_unpickled_arrays_are_checked_and_filtered_as_the_originals():
    # an unpickled float64 array carries a dtype equal to numpy's own but of another identity: the fast check takes it
    # (same answers), and a bad value in it is still refused by name
    import pickle

    p, v, a = _scene(n=8, seed=3)
    copies = pickle.loads(pickle.dumps((p, v, a)))
    assert copies[0].dtype == p.dtype  # of another identity here (numpy 2.4)
    for engine in ("numpy", "compiled"):
        kw = dict(d_min=2.0, a_max=1.7, dt=0.05, engine=engine)
        ours, theirs = filter_accelerations(p, v, a, **kw), filter_accelerations(*copies, **kw)
        assert np.array_equal(ours.accelerations, theirs.accelerations)
        bad = copies[1].copy()
        bad[2, 1] = np.nan
        with pytest.raises(ValueError, match="velocities"):
            filter_accelerations(copies[0], bad, copies[2], **kw)
