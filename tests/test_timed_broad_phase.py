"""The timed certificate's broad phase and early exits (shield/robust/compiled.py): they only save work.

``timed_certain_kernel`` (and its D twin) may call a pair certain only where every input ``|u| <= a_i`` passes the
exact test, ``timed_pass_kernel``; the early passes of ``timed_pass_kernel`` by whole braking segments and the probe's
early return must give the answers of the loops without them (``CERTAIN_MARGIN`` set to inf turns them off in the
plain-Python form of the same source).
"""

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


def test_the_early_exits_give_the_answers_of_the_loops_without_them(monkeypatch):
    rng = np.random.default_rng(5)
    p_i, v_i, a_i, p_j, v_j, a_j, dt, steps = _pairs(rng, 120, spread=9.0)
    a_j[:10] = 0.0  # a few non-cooperative neighbours
    p_i, v_i, p_j, v_j = map(_complex, (p_i, v_i, p_j, v_j))
    cases = []
    for q in range(p_i.size):
        for u in _complex(_inputs(rng, a_i[q], 2, count=40))[::5]:
            cases.append((p_i[q], v_i[q], a_i[q], p_j[q], v_j[q], a_j[q], 0.0, 0.0, u, dt[q], D_MIN, SLACK, steps[q]))
    scalars = lambda values: [np.complex128(x) if np.iscomplexobj(x) else np.int64(x) if isinstance(x, np.integer)  # noqa: E731
                              else np.float64(x) for x in values]
    fast_pass = [bool(compiled.timed_pass_kernel(*case, 0)) for case in cases]
    fast_probe = [int(compiled.timed_probe_kernel(*case[:8], *case[9:])) for case in cases[::8]]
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
    monkeypatch.setattr(compiled, "CERTAIN_MARGIN", np.inf)  # the plain-Python form, without the early exits
    slow_pass = [bool(compiled.timed_pass_kernel.py_func(*scalars(case), np.int64(0))) for case in cases]
    slow_probe = [int(compiled.timed_probe_kernel.py_func(*scalars(case[:8] + case[9:]))) for case in cases[::8]]
    assert fast_pass == slow_pass
    assert fast_probe == slow_probe
    assert 0 < sum(fast_pass) < len(fast_pass)
