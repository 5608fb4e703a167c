"""The timed certificate's broad phase, early exits and rough checks (shield/robust/compiled.py): they only save work.

``timed_certain_kernel`` (and its D twin) may call a pair certain only where every input ``|u| <= a_i`` passes the
exact test, ``timed_pass_kernel``; the early passes of ``timed_pass_kernel`` by whole braking segments, the probe's
early return and the tests that take a modulus only near their threshold must give the answers of the loops without
them (``CERTAIN_MARGIN`` and ``BAND`` set to inf turn them off in the plain-Python form of the same source). The
choice's test from a pair's row (``timed_pass_row``), which rejects most candidates from rough parts first, must
answer as ``timed_pass_kernel`` for every probe.
"""

import os
import pickle
import subprocess
import sys

import numpy as np
import pytest

from shield.robust import SLACK
from shield.robust import compiled
from shield.robust.primitives import PRIMITIVE

D_MIN = 2.0


def _pairs(rng, size, dim=2, spread=10.0):
    """Random directed pairs: positions within ``spread`` m, speeds up to 3.5 m/s (some at rest), a_max, dt, steps."""
    p_i, p_j = rng.uniform(-spread / 2, spread / 2, (2, size, dim))
    speeds = rng.uniform(0.0, 3.5, (2, size, 1)) * (rng.random((2, size, 1)) > 0.1)
    headings = rng.normal(size=(2, size, dim))
    v_i, v_j = speeds * headings / np.linalg.norm(headings, axis=-1, keepdims=True)
    a_i, a_j = rng.uniform(1.0, 2.5, (2, size))
    dt = rng.choice([0.05, 0.1], size)
    steps = np.minimum(np.ceil((np.linalg.norm(v_i, axis=-1) + a_i * dt) / (a_i * dt)) + 2, 128).astype(np.int64)
    return p_i, v_i, a_i, p_j, v_j, a_j, dt, steps


def _inputs(rng, a, dim, count=48):
    """``(count, dim)`` inputs of magnitude at most ``a``: the boundary, half authority, zero and random ones."""
    angles = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)] + [np.zeros(16)] * (dim - 2), axis=-1)
    if dim == 3:
        ring = np.concatenate([ring, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    random = rng.normal(size=(count - 2 * ring.shape[0] - 1, dim))
    random *= rng.uniform(0.0, 1.0, (random.shape[0], 1)) / np.linalg.norm(random, axis=-1, keepdims=True)
    return a * np.concatenate([ring, 0.5 * ring, np.zeros((1, dim)), random])


def _complex(values):
    return values[..., 0] + 1j * values[..., 1]


@pytest.mark.parametrize("radii", [False, True])
def test_a_certain_pair_passes_every_input_in_the_plane(radii):
    rng = np.random.default_rng(1 + radii)
    p_i, v_i, a_i, p_j, v_j, a_j, dt, steps = _pairs(rng, 3000)
    r_p, r_v = (rng.uniform(0.0, 0.3, 3000), rng.uniform(0.0, 0.3, 3000)) if radii else (np.zeros(3000),) * 2
    p_i, v_i, p_j, v_j = map(_complex, (p_i, v_i, p_j, v_j))
    certain = PRIMITIVE["timed_certain"](p_i, v_i, a_i, p_j, v_j, a_j, r_p, r_v, dt, D_MIN, SLACK)
    rows = np.flatnonzero(certain)
    assert 100 < rows.size < 2900  # both kinds of pair are there to test
    for q in rows:
        inputs = _complex(_inputs(rng, a_i[q], 2))
        passes = PRIMITIVE["timed_pass"](p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], r_p[q], r_v[q], inputs, dt[q],
                                         D_MIN, SLACK, steps[q], 0)
        assert passes.all(), q
        probe = PRIMITIVE["timed_probe"](p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], r_p[q], r_v[q], dt[q], D_MIN,
                                         SLACK, steps[q])
        assert probe >= 0  # the probe never calls a certain pair blocked


def test_a_certain_pair_passes_every_input_in_space():
    rng = np.random.default_rng(3)
    p_i, v_i, a_i, p_j, v_j, a_j, dt, steps = _pairs(rng, 1200, dim=3)
    found = 0
    for q in range(p_i.shape[0]):
        if not compiled.timed_certain_d_kernel(p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], 0.0, 0.0, dt[q], D_MIN,
                                               SLACK):
            continue
        found += 1
        for u in _inputs(rng, a_i[q], 3, count=60):
            assert compiled.timed_pass_d_kernel(p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], 0.0, 0.0, u, dt[q], D_MIN,
                                                SLACK, steps[q], 0), q
    assert 50 < found < 1150


def test_a_non_cooperative_neighbour_is_never_certain():
    # a_j = 0: j coasts for ever (shield.robust.timed, "Non-cooperative vehicles"); the bound leaves it to the exact test
    rng = np.random.default_rng(4)
    p_i, v_i, a_i, p_j, v_j, _, dt, _ = _pairs(rng, 500, spread=60.0)
    zero = np.zeros(500)
    assert not PRIMITIVE["timed_certain"](*map(_complex, (p_i, v_i)), a_i, *map(_complex, (p_j, v_j)), zero, zero, zero,
                                          dt, D_MIN, SLACK).any()
    assert not any(compiled.timed_certain_d_kernel(np.append(p_i[q], 0.0), np.append(v_i[q], 0.0), a_i[q],
                                                   np.append(p_j[q], 0.0), np.append(v_j[q], 0.0), 0.0, 0.0, 0.0, dt[q],
                                                   D_MIN, SLACK) for q in range(50))


def test_the_probe_blocks_only_pairs_that_every_input_fails():
    # timed_probe_kernel's -1 (the screen then tries no candidate against the pair) only where every input |u| <= a_i
    # fails timed_pass_kernel; its other answers are steps 0 to steps. Non-cooperative neighbours and believed
    # states' radii among the pairs, near the origin and far from it.
    rng = np.random.default_rng(19)
    blocked = 0
    for far in (0.0, 9e4 + 7e4j):
        p_i, v_i, a_i, p_j, v_j, a_j, dt, steps = _pairs(rng, 1500, spread=7.0)
        a_j[:150] = 0.0
        r_p, r_v = rng.uniform(0.0, 0.3, (2, 1500)) * (rng.random((2, 1500)) < 0.2)
        p_i, v_i, p_j, v_j = map(_complex, (p_i, v_i, p_j, v_j))
        p_i, p_j = p_i + far, p_j + far
        for q in range(1500):
            probe = compiled.timed_probe_kernel(p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], r_p[q], r_v[q], dt[q],
                                                D_MIN, SLACK, steps[q])
            assert -1 <= probe <= steps[q], q
            if probe < 0:
                blocked += 1
                inputs = _complex(_inputs(rng, a_i[q], 2))
                assert not PRIMITIVE["timed_pass"](p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], r_p[q], r_v[q],
                                                   inputs, dt[q], D_MIN, SLACK, steps[q], 0).any(), q
    assert blocked > 300, blocked


#: The plain-Python form of the timed test and probe with their early exits turned off (CERTAIN_MARGIN and BAND inf,
#: the tail's closed forms unsure): run under NUMBA_DISABLE_JIT=1, where every kernel is a Python function reading
#: the module's globals at each call. In a compiled process a kernel's py_func would call the compiled kernels below it, whose constants were fixed when
#: they were compiled (timed_pass_kernel's py_func reaches the loop only through timed_pass_from), and the comparison
#: could not fail.
_WITHOUT_EARLY_EXITS = """
import pickle, sys
import numpy as np
from shield.robust import compiled
compiled.CERTAIN_MARGIN = compiled.BAND = compiled.BAND_FLOOR = np.inf
compiled.rough_tail_kernel = lambda *args: compiled.TAIL_UNSURE
passes, probes = pickle.load(open(sys.argv[1], "rb"))
answers = ([bool(compiled.timed_pass_kernel(*case, np.int64(0))) for case in passes],
           [int(compiled.timed_probe_kernel(*case)) for case in probes])
pickle.dump(answers, open(sys.argv[1], "wb"))
"""


def test_the_early_exits_give_the_answers_of_the_loops_without_them(tmp_path):
    rng = np.random.default_rng(5)
    p_i, v_i, a_i, p_j, v_j, a_j, dt, steps = _pairs(rng, 120, spread=9.0)
    a_j[:10] = 0.0  # a few non-cooperative neighbours
    p_i, v_i, p_j, v_j = map(_complex, (p_i, v_i, p_j, v_j))
    cases = []
    for q in range(p_i.size):
        for u in _complex(_inputs(rng, a_i[q], 2, count=40))[::5]:
            cases.append((p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], 0.0, 0.0, u, dt[q], D_MIN, SLACK, steps[q]))
    scalars = lambda values: tuple(np.complex128(x) if np.iscomplexobj(x) else np.int64(x)  # noqa: E731
                                   if isinstance(x, (int, np.integer)) else np.float64(x) for x in values)
    cases = [scalars(case) for case in cases]
    probe_cases = [case[:8] + case[9:] for case in cases[::8]]
    fast_pass = [bool(compiled.timed_pass_kernel(*case, 0)) for case in cases]
    fast_probe = [int(compiled.timed_probe_kernel(*case)) for case in probe_cases]
    early = 0
    for case in cases:  # the segments' early pass fires on some of these
        p_i_, v_i_, a_i_, p_j_, v_j_, a_j_, _, _, u, dt_ = case[:10]
        start_i, start_j = p_i_ + v_i_ * dt_ + u * 0.5 * dt_ ** 2, p_j_ + v_j_ * dt_
        w = v_i_ + u * dt_
        stop_i = compiled.stopping_length_kernel(abs(w), a_i_, dt_)
        stop_j = compiled.stopping_length_kernel(abs(v_j_), a_j_, dt_) if a_j_ > 0 else np.inf
        early += a_j_ > 0 and abs(start_j - start_i) - stop_i - stop_j < D_MIN and compiled.segment_distance_kernel(
            start_i, start_i + w / max(abs(w), 1e-300) * stop_i, start_j,
            start_j + v_j_ / max(abs(v_j_), 1e-300) * stop_j) > D_MIN + 0.5
    assert early > 20
    exchange = tmp_path / "cases.pickle"
    exchange.write_bytes(pickle.dumps((cases, probe_cases)))
    done = subprocess.run([sys.executable, "-c", _WITHOUT_EARLY_EXITS, str(exchange)], capture_output=True, text=True,
                          timeout=600, env={**os.environ, "NUMBA_DISABLE_JIT": "1"})
    assert done.returncode == 0, done.stderr[-2000:]
    slow_pass, slow_probe = pickle.loads(exchange.read_bytes())
    assert fast_pass == slow_pass
    assert fast_probe == slow_probe
    assert 0 < sum(fast_pass) < len(fast_pass)
    assert len(set(fast_probe)) > 5  # -1, and several steps


#: The plain-Python form of timed_pass_tail with its closed forms (rough_tail_kernel) unsure: its loop alone.
_TAIL_LOOP = """
import pickle, sys
from shield.robust import compiled
compiled.rough_tail_kernel = lambda *args: compiled.TAIL_UNSURE
cases = pickle.load(open(sys.argv[1], "rb"))
pickle.dump([bool(compiled.timed_pass_tail(*case)) for case in cases], open(sys.argv[1], "wb"))
"""


def test_the_tails_closed_forms_answer_as_its_loop(tmp_path):
    # rough_tail_kernel's sure answers are the loop's, on the pairs the front leaves unsure (timed_first_checks_kernel),
    # with believed states' radii on some, near the origin and far from it (where more of them are unsure)
    rng = np.random.default_rng(17)
    cases, rough = [], []
    for far in (0.0, 9e4 + 7e4j):
        p_i, v_i, a_i, p_j, v_j, a_j, dt, steps = _pairs(rng, 6000, spread=9.0)
        p_i, v_i, p_j, v_j = map(_complex, (p_i, v_i, p_j, v_j))
        r_p, r_v = rng.uniform(0.0, 0.3, (2, 6000)) * (rng.random((2, 6000)) < 0.2)
        for q in range(p_i.size):
            u = _complex(_inputs(rng, a_i[q], 2, count=40))[rng.integers(0, 40)]
            start_i, size_u, speed_i, line_i, stop_i = compiled.timed_input_kernel(p_i[q] + far, v_i[q], a_i[q], u,
                                                                                   dt[q])
            start_j, speed_j, line_j, stop_j, tube_j = compiled.timed_neighbour_kernel(p_j[q] + far, v_j[q], a_j[q],
                                                                                       r_p[q], r_v[q], dt[q])
            if compiled.timed_first_checks_kernel(p_i[q] + far, a_i[q], p_j[q] + far, a_j[q], r_p[q], r_v[q], dt[q],
                                                  D_MIN, SLACK, start_i, size_u, line_i, stop_i, start_j, line_j,
                                                  stop_j, tube_j) != compiled.FIRST_UNSURE:
                continue
            cases.append((p_i[q] + far, a_i[q], p_j[q] + far, v_j[q], a_j[q], r_p[q], r_v[q], dt[q], D_MIN, SLACK,
                          np.int64(steps[q] + rng.integers(0, 20)), start_i, speed_i, line_i, stop_i, start_j, speed_j,
                          line_j, stop_j, tube_j))
            rough.append(int(compiled.rough_tail_kernel(*cases[-1][1:2], *cases[-1][4:])))
    fast = [bool(compiled.timed_pass_tail(*case)) for case in cases]
    exchange = tmp_path / "tails.pickle"
    exchange.write_bytes(pickle.dumps(cases))
    done = subprocess.run([sys.executable, "-c", _TAIL_LOOP, str(exchange)], capture_output=True, text=True,
                          timeout=600, env={**os.environ, "NUMBA_DISABLE_JIT": "1"})
    assert done.returncode == 0, done.stderr[-2000:]
    assert fast == pickle.loads(exchange.read_bytes())
    rough = np.array(rough)
    # each outcome met: fails, passes, and unsure (the loop answers)
    assert [(rough == outcome).sum() > 20 for outcome in (compiled.TAIL_FAILS, compiled.TAIL_PASSES,
                                                           compiled.TAIL_UNSURE)] == [True] * 3, np.bincount(rough + 1)
    assert ((rough == compiled.TAIL_UNSURE) | ((rough == compiled.TAIL_PASSES) == np.array(fast))).all()


def test_the_fronts_first_checks_answer_as_the_whole_test():
    # timed_first_checks_kernel (probe 0): FIRST_FAILS only where timed_pass_kernel fails, FIRST_DISK and
    # FIRST_MIDPOINTS only where it passes, FIRST_UNSURE where timed_pass_tail gives its answer, FIRST_COASTS for
    # (only for) a neighbour without authority; each outcome met, near the origin and far from it
    rng = np.random.default_rng(13)
    outcomes = np.zeros(5, dtype=int)
    for far in (0.0, 9e4 + 7e4j):
        p_i, v_i, a_i, p_j, v_j, a_j, dt, steps = _pairs(rng, 3000, spread=12.0)
        a_j[:200] = 0.0
        p_i, v_i, p_j, v_j = map(_complex, (p_i, v_i, p_j, v_j))
        p_i, p_j = p_i + far, p_j + far
        for q in range(p_i.size):
            u = _complex(_inputs(rng, a_i[q], 2, count=40))[rng.integers(0, 40)]
            start_i, size_u, speed_i, line_i, stop_i = compiled.timed_input_kernel(p_i[q], v_i[q], a_i[q], u, dt[q])
            start_j, speed_j, line_j, stop_j, tube_j = compiled.timed_neighbour_kernel(p_j[q], v_j[q], a_j[q], 0.0, 0.0,
                                                                                       dt[q])
            early = compiled.timed_first_checks_kernel(p_i[q], a_i[q], p_j[q], a_j[q], 0.0, 0.0, dt[q], D_MIN, SLACK,
                                                       start_i, size_u, line_i, stop_i, start_j, line_j, stop_j, tube_j)
            whole = compiled.timed_pass_kernel(p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], 0.0, 0.0, u, dt[q], D_MIN,
                                               SLACK, steps[q], 0)
            outcomes[early] += 1
            assert early == compiled.FIRST_FAILS or (early == compiled.FIRST_COASTS) == (a_j[q] == 0.0), q
            if early < compiled.FIRST_UNSURE:
                assert whole == (early != compiled.FIRST_FAILS), q
            elif early == compiled.FIRST_UNSURE:
                assert whole == compiled.timed_pass_tail(p_i[q], a_i[q], p_j[q], v_j[q], a_j[q], 0.0, 0.0, dt[q], D_MIN,
                                                         SLACK, steps[q], start_i, speed_i, line_i, stop_i, start_j,
                                                         speed_j, line_j, stop_j, tube_j), q
    assert (outcomes > 100).all(), outcomes


def _row_cases(rng, size, spread, far=0.0):
    """Directed pairs (a few with a non-cooperative j, a few with a believed state's radii) and candidate inputs, with
    the probe of each pair and other probes (0, 1, the last step, past it), for timed_pass_row."""
    p_i, v_i, a_i, p_j, v_j, a_j, dt, steps = _pairs(rng, size, spread=spread)
    a_j[: size // 10] = 0.0
    p_i, v_i, p_j, v_j = map(_complex, (p_i, v_i, p_j, v_j))
    p_i, p_j = p_i + far, p_j + far
    r_p, r_v = np.zeros(size), np.zeros(size)
    r_p[-size // 10:], r_v[-size // 10:] = rng.uniform(0.0, 0.3, (2, size // 10))
    cases = []
    for q in range(size):
        probe = int(compiled.timed_probe_kernel(p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], r_p[q], r_v[q], dt[q],
                                                D_MIN, SLACK, steps[q]))
        for k in {probe, 0, 1, int(steps[q]), int(steps[q]) + 1, int(rng.integers(1, steps[q] + 1))}:
            row = np.empty(compiled.NEIGHBOUR_PARTS)
            compiled.timed_neighbour_row(p_j[q], v_j[q], a_j[q], r_p[q], r_v[q], a_i[q], dt[q], D_MIN, SLACK,
                                         steps[q], k, row)
            for u in _complex(_inputs(rng, a_i[q], 2, count=40))[::3]:
                cases.append(((p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], r_p[q], r_v[q], u, dt[q], D_MIN, SLACK,
                               steps[q], k), row))
    return cases


@pytest.mark.parametrize("far", [0.0, 9e4 + 7e4j])
def test_the_row_test_answers_as_the_whole_test(far):
    # near the origin and near POSITION_RANGE (where a coordinate's ulp is 1.5e-11 m): the rough check's allowance
    # for rounding must hold at both
    rng = np.random.default_rng(6)
    cases = _row_cases(rng, 150, spread=9.0, far=far)
    whole = np.array([compiled.timed_pass_kernel(*case) for case, _ in cases])
    by_row = np.array([compiled.timed_pass_row(*case, row) for case, row in cases])
    assert np.array_equal(whole, by_row)
    probed = np.array([0 < case[-1] <= case[-2] for case, _ in cases])
    assert 0.2 < whole[probed].mean() < 0.9  # both answers, where the rough check runs
    assert len(cases) > 8000


def test_the_rough_check_rejects_only_where_the_whole_test_fails(monkeypatch):
    # timed_pass_row's first stage: where it answers, the exact stage (timed_pass_row_exact) is never called. Run in
    # its plain-Python form with that stage counted: every case answered without it fails the whole test, and those
    # are most of the failures (what makes the stage worth running).
    rng = np.random.default_rng(7)
    cases = [(case, row) for case, row in _row_cases(rng, 80, spread=7.0) if 0 < case[-1] <= case[-2]]
    exact_stage = compiled.timed_pass_row_exact
    calls = []
    monkeypatch.setattr(compiled, "timed_pass_row_exact", lambda *args: calls.append(1) or exact_stage(*args))
    rough = failed = 0
    for case, row in cases:
        before = len(calls)
        answer = compiled.timed_pass_row.py_func(*case, row)
        whole = compiled.timed_pass_kernel(*case)
        assert answer == whole
        failed += not whole
        if len(calls) == before:
            rough += 1
            assert not whole
    assert failed > 500
    assert rough > 0.3 * failed


@pytest.mark.parametrize("far", [0.0, 9e4 + 7e4j])
def test_the_rough_row_is_the_rough_check_of_each_candidate(far):
    # rough_probe_row, the vector code the choice runs over a vehicle's candidates, answers as timed_pass_row's rough
    # check (rough_probe_fails_kernel, compiled as a scalar kernel) for each of them, and fails only candidates whose
    # whole test fails
    rng = np.random.default_rng(9)
    by_pair = {}
    for case, row in _row_cases(rng, 60, spread=8.0, far=far):
        p_i, v_i, a_i, p_j, v_j, a_j, r_p, r_v, u, dt, d_min, slack, steps, probe = case
        if 0 < probe <= steps and a_j > 0.0:
            by_pair.setdefault((p_i, v_i, a_i, p_j, v_j, a_j, r_p, r_v, dt, steps, probe), (row, []))[1].append(u)
    rejected = 0
    for (p_i, v_i, a_i, p_j, v_j, a_j, r_p, r_v, dt, steps, probe), (row, inputs) in by_pair.items():
        inputs = np.array(inputs, dtype=np.complex128)
        fails = np.zeros(inputs.size, dtype=np.bool_)
        compiled.rough_probe_row(p_i, v_i, a_i, inputs, dt, probe, row, fails)
        scalar = [compiled.rough_probe_fails_kernel(p_i, v_i, a_i, u, dt, float(probe), complex(row[0], row[1]), row[5],
                                                    complex(row[7], row[8]), complex(row[9], row[10]), row[11], row[12])
                  for u in inputs]
        assert fails.tolist() == scalar
        for u in inputs[fails]:
            assert not compiled.timed_pass_kernel(p_i, v_i, a_i, p_j, v_j, a_j, r_p, r_v, u, dt, D_MIN, SLACK, steps,
                                                  probe)
        rejected += fails.sum()
    assert len(by_pair) > 100 and rejected > 250  # 149 pairs, 466 candidates rejected (2026-12-25)


def test_the_closed_form_travel_is_the_sum_up_to_rounding():
    rng = np.random.default_rng(8)
    for _ in range(4000):
        a, dt = rng.uniform(0.5, 3.0), rng.choice([0.05, 0.1])
        step = a * dt
        speed = rng.choice([rng.uniform(0.0, 4.0), step * rng.integers(0, 40), 0.0])  # some exactly at a step's end
        k = int(rng.integers(1, 60))
        travel, sigma, sums = 0.0, speed, []
        for n in range(1, k + 1):
            following = compiled.braking_speed_kernel(speed, step, n)
            travel += compiled.braking_advance_kernel(sigma, following, dt)
            sigma = following
            sums.append(travel)
        early, late = compiled.braking_travels_kernel(speed, step, k, dt)
        assert abs(late - sums[-1]) <= 1e-13 * (1.0 + sums[-1])
        assert abs(early - (sums[-2] if k > 1 else 0.0)) <= 1e-13 * (1.0 + sums[-1])


def test_a_test_on_a_modulus_answers_as_the_exact_expression():
    rng = np.random.default_rng(9)
    exceeds = compiled.exceeds_kernel
    checked = 0
    for _ in range(20000):
        vector = complex(*rng.normal(size=2)) * 10.0 ** rng.uniform(-6, 5)
        less_a, less_b = rng.uniform(0.0, 5.0, 2) * (rng.random(2) > 0.2)
        # bounds at the exact value and within a few ulps of it, where the rough modulus cannot tell
        exact = abs(vector) - less_a - less_b
        for bound in (exact, np.nextafter(exact, np.inf), np.nextafter(exact, -np.inf), exact + 1e-13 * abs(exact),
                      exact * (1 - 1e-13), rng.uniform(-5, 5)):
            assert exceeds(vector, less_a, less_b, bound) == (abs(vector) - less_a - less_b >= bound)
            checked += 1
    for vector, bound in ((complex(np.nan, 0.0), 1.0), (complex(3.0, 4.0), np.nan), (0j, 0.0), (0j, -0.0),
                          (complex(1e-160, 1e-160), 0.0), (complex(1e-160, 0.0), 1e-160),
                          (complex(3e-170, 4e-170), 5e-170), (complex(1e200, 1e200), 1.4e200)):
        assert exceeds(vector, 0.0, 0.0, bound) == (abs(vector) - 0.0 - 0.0 >= bound)
    assert checked == 120000


def test_the_cost_order_is_numpys_stable_order():
    # cheapest_kernel taken one after another: numpy's stable order of the entries below inf, ties by index
    rng = np.random.default_rng(10)
    for _ in range(3000):
        size = int(rng.integers(0, 45))
        values = (rng.choice([0.0, 1.0, 2.0, np.inf, np.nan, -np.inf, 0.5, -0.0], size) if rng.random() < 0.5
                  else rng.normal(size=size))
        if rng.random() < 0.3:  # runs, as a ring of candidates' costs has them
            values = np.concatenate([np.sort(part)[::rng.choice([1, -1])] for part in np.array_split(values, 3)])
        taken = np.zeros(size, dtype=bool)
        order = []
        while (column := compiled.cheapest_kernel(values, taken)) >= 0:
            order.append(column)
            taken[column] = True
        expected = [column for column in np.argsort(values, kind="mergesort") if values[column] < np.inf]
        assert order == expected, values


def test_the_origin_segment_distance_is_the_general_one_bit_for_bit():
    # origin_segment_distance(c, e) stands for scalar_segment_distance(0j, 0j, c, e) in the timed kernels: the same
    # bits for every point, degenerate segments, signed zeros and non-finite points included
    rng = np.random.default_rng(12)
    checked = 0
    for scale in (1e-3, 1.0, 10.0, 1e4, 1e5):
        c = (rng.normal(size=4000) + 1j * rng.normal(size=4000)) * scale
        e = c + (rng.normal(size=4000) + 1j * rng.normal(size=4000)) * scale * rng.choice([0.0, 1e-12, 1e-3, 1.0], 4000)
        for x, y in zip(c, e):
            assert compiled.origin_segment_distance(x, y) == compiled.scalar_segment_distance(0j, 0j, x, y)
            checked += 1
    special = [0j, complex(0.0, -0.0), complex(-0.0, 0.0), 1 + 0j, -2j, complex(np.nan, 0.0), complex(np.inf, 1.0),
               complex(1e200, 1e200)]
    for x in special:
        for y in special:
            fast, general = compiled.origin_segment_distance(x, y), compiled.scalar_segment_distance(0j, 0j, x, y)
            assert fast == general or (np.isnan(fast) and np.isnan(general)), (x, y)
    assert checked == 20000


def test_the_bucketed_order_is_numpys_stable_order():
    # the candidate search's sort: keys rising with their strip (bucket), ties, rows of strips, and the inputs where
    # it falls back to the merge sort (keys that do not rise with their bucket, a bucket too full, too many buckets)
    rng = np.random.default_rng(11)
    for trial in range(600):
        size = int(rng.integers(0, 300))
        buckets = int(rng.integers(1, 40))
        bucket = rng.integers(0, buckets, size).astype(np.int64)
        x = rng.choice([rng.uniform(0.0, 9.0, size), rng.integers(0, 4, size) * 1.5])  # ties in some
        key = bucket * 10.0 + x
        if trial % 7 == 0 and size > 1:
            bucket = rng.permutation(bucket)  # keys that do not rise with their bucket
        count = buckets if trial % 11 else 4 * size + 17  # too many buckets
        order = compiled.bucketed_order_kernel(key, bucket, count)
        assert np.array_equal(order, np.argsort(key, kind="mergesort")), trial
    full = np.zeros(100, dtype=np.int64)  # one bucket of 100 keys
    key = rng.uniform(0.0, 1.0, 100)
    assert np.array_equal(compiled.bucketed_order_kernel(key, full, 1), np.argsort(key, kind="mergesort"))


def test_segments_apart_only_where_their_distance_keeps_the_bound():
    rng = np.random.default_rng(12)
    start_a, start_b = _complex(rng.uniform(-6.0, 6.0, (2, 20000, 2)))
    angles = rng.uniform(0.0, 2.0 * np.pi, (2, 20000))
    line_a, line_b = np.exp(1j * angles)
    length_a, length_b = rng.uniform(0.0, 5.0, (2, 20000)) * (rng.random((2, 20000)) > 0.1)
    bound = rng.uniform(0.5, 4.0, 20000)
    apart = np.array([compiled.segments_apart_kernel(*case) for case in
                      zip(start_a, line_a, length_a, start_b, line_b, length_b, bound)])
    distance = np.array([compiled.scalar_segment_distance(a, a + u * s, b, b + w * t) for a, u, s, b, w, t in
                         zip(start_a, line_a, length_a, start_b, line_b, length_b)])
    assert (distance[apart] >= bound[apart]).all()
    assert 0.1 < apart.mean() < 0.9 and apart.sum() > 0.5 * (distance >= bound + 3.0).sum()
