"""The robust law's option ``separate_moving`` (shield/separation.py, issue 24): the motion-cone rule checked
against simulation at the edge of its bound, pairs and triples deciding on views with their errors on the rim,
and the STARMAC-like link's antipodal-8 moving and safe."""

from __future__ import annotations

import numpy as np
import pytest

from agents import make_policy
from ca_env.comms import CONDITION_PRESETS
from ca_env.config import EnvConfig
from ca_env.dynamics import braking_acceleration
from shield.robust import compensated_claim, robust_law, robust_view_law, stopping_gaps
from shield.separation import cone_separates
from train.rollout import rollout

D_MIN, A, DT = 2.0, 1.7, 0.05


def _segment_distance(x, q1, q2):
    """Distance of complex points ``x`` to the segments ``[q1, q2]`` (broadcasting)."""
    d = q2 - q1
    length = np.abs(d) ** 2
    t = np.clip(((x - q1) * np.conj(d)).real / np.where(length > 0, length, 1.0), 0.0, 1.0)
    return np.abs(x - (q1 + t * d))


def _motion(p, v, a, dt, substeps=20):
    """Points of the step under ``a`` (sampled) and of the sampled braking after it, simulated, complex."""
    tau = np.linspace(0.0, dt, substeps + 1)
    points = list(p + v * tau + a * tau ** 2 / 2)
    position, velocity = p + v * dt + a * dt * dt / 2, v + a * dt
    for _ in range(int(np.ceil(abs(velocity) / (A * dt))) + 2):
        brake = braking_acceleration(np.array([velocity]), A, dt)[0]
        points += list(position + velocity * tau + brake * tau ** 2 / 2)
        position, velocity = position + velocity * dt + brake * dt * dt / 2, velocity + brake * dt
    return np.array(points)


def test_the_cone_rule_at_the_edge_of_its_blur():
    """Against a stopping segment whose true ends lie anywhere on the rim of the blur disks about the believed
    ends, an input the rule passes with the blur at its largest passing value never brings i's motion or its
    braking after it closer to the true segment than i is now; 1 % more blur fails the rule."""
    rng = np.random.default_rng(0)
    tested = 0
    rim = np.exp(1j * np.linspace(0.0, 2 * np.pi, 12, endpoint=False))
    for _ in range(300):
        p = 0j
        v = rng.choice([0.0, rng.uniform(0, 0.3), rng.uniform(0, 3)]) * np.exp(1j * rng.uniform(0, 2 * np.pi))
        a = A * rng.choice([1.0, 0.5, rng.uniform(0, 1)]) * np.exp(1j * rng.uniform(0, 2 * np.pi))
        near = rng.uniform(1.5, 3.0) * np.exp(1j * rng.uniform(0, 2 * np.pi))
        far = near + rng.uniform(0, 1.0) * np.exp(1j * rng.uniform(0, 2 * np.pi))
        generators = [g for g in (v, v + a * DT) if abs(g) > 0]
        edge = min(((np.conj(g) * (p - q)).real / abs(g) for g in generators for q in (near, far))) - 1e-9
        if edge <= 0.0:
            assert not cone_separates(p, v, a, DT, near, far, 0.0, 1e-9)
            continue
        assert cone_separates(p, v, a, DT, near, far, edge, 1e-9 / 2)
        assert not cone_separates(p, v, a, DT, near, far, 1.01 * edge + 1e-9, 1e-9)
        tested += 1
        points = _motion(p, v, a, DT)
        true_near, true_far = near + edge * rim[:, None], far + edge * rim[None, :]
        now = _segment_distance(p, true_near[..., None], true_far[..., None])
        later = _segment_distance(points[None, None, :], true_near[..., None], true_far[..., None])
        assert np.all(later >= now - 1e-9)
    assert tested > 100


def _views(positions, velocities, rng, e_p, e_v):
    """``(B, N, N, 2)`` views: every receiver's belief of every other with its errors on the rim of the disks."""
    b, n, _ = positions.shape
    angle = rng.uniform(0, 2 * np.pi, (2, b, n, n))
    p = positions[:, None] + e_p * np.stack([np.cos(angle[0]), np.sin(angle[0])], -1)
    v = velocities[:, None] + e_v * np.stack([np.cos(angle[1]), np.sin(angle[1])], -1)
    eye = np.arange(n)
    p[:, eye, eye], v[:, eye, eye] = positions, velocities
    return p, v


@pytest.mark.parametrize("n", [2, 3])
def test_vehicles_deciding_on_rim_views_keep_d_min_and_the_invariant(n):
    """Groups of 2 or 3 vehicles, close (in the band where the in-step clearance certifies nothing) and driven at
    each other, each deciding on its own view with its errors on the rim (0.1 m, 0.1 m/s, fresh every step) with
    separate_moving: the distance, sampled inside every step, stays >= d_min, and every pair's stopping segments
    stay d_min apart at every sample (the invariant S). The option changes the output at many vehicle-steps."""
    rng = np.random.default_rng(n)
    b, steps, e_p, e_v = 64, 40, 0.1, 0.1
    angle = rng.uniform(0, 2 * np.pi, (b, 1)) + 2 * np.pi * np.arange(n) / n
    radius = (D_MIN + rng.uniform(0.0, 0.25, (b, 1))) / (2 * np.sin(np.pi / n))
    positions = radius[..., None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    velocities = np.zeros((b, n, 2))
    goals = -positions
    changed = 0
    for _ in range(steps):
        assert np.all(stopping_gaps(positions, velocities, a_max=A, dt=DT) >= D_MIN - 1e-9)
        nominal = np.clip(1.5 * (goals - positions) - 2.0 * velocities, -A, A)
        nominal *= np.minimum(1.0, A / np.maximum(np.linalg.norm(nominal, axis=-1, keepdims=True), 1e-12))
        p, v = _views(positions, velocities, rng, e_p, e_v)
        kwargs = dict(d_min=D_MIN, a_max=np.full((b, n), A), dt=DT, position_noise=e_p, velocity_noise=e_v)
        applied = robust_view_law(p, v, np.zeros((b, n, n)), nominal, separate_moving=True, **kwargs).accelerations
        plain = robust_view_law(p, v, np.zeros((b, n, n)), nominal, **kwargs).accelerations
        changed += int(np.count_nonzero(np.any(applied != plain, axis=-1)))
        tau = np.linspace(0.0, DT, 11)[:, None, None, None]
        path = positions + velocities * tau + applied * tau ** 2 / 2  # (T, B, N, 2)
        gaps = np.linalg.norm(path[:, :, :, None] - path[:, :, None, :], axis=-1)
        gaps[:, :, np.arange(n), np.arange(n)] = np.inf
        assert gaps.min() >= D_MIN - 1e-9
        positions, velocities = path[-1], velocities + applied * DT
    assert changed > b * steps * n // 20


def test_the_option_is_refused_where_its_argument_does_not_reach():
    positions = np.array([[0.0, 0.0], [2.5, 0.0]])
    zeros = np.zeros((2, 2))
    with pytest.raises(ValueError, match="separate_moving option does not cover non-cooperative vehicles"):
        robust_law(positions, zeros, zeros, d_min=D_MIN, a_max=np.full(2, A), dt=DT, separate_moving=True,
                   non_cooperative=[True, False])
    # The timed certificate covers it since 2026-12-24 (shield/robust/timed.py, "Separating from rest").
    result = robust_law(positions, zeros, zeros, d_min=D_MIN, a_max=np.full(2, A), dt=DT, separate_moving=True,
                        certificate="timed")
    assert np.isfinite(result.accelerations).all()


def test_compensated_claim_names_the_separating_condition():
    config = EnvConfig(**CONDITION_PRESETS["starmac"], message_intent=True, view_filter=True)
    assert compensated_claim(config, separate_moving=True) is None
    exact = EnvConfig(n_agents=4, non_cooperative=1)
    assert compensated_claim(exact, coasting=True) is None
    reason = compensated_claim(exact, coasting=True, separate_moving=True)
    assert reason is not None and "separate_moving" in reason
    with pytest.raises(ValueError, match="separate_moving"):
        compensated_claim(config, separate_moving="yes")


def test_starmac_with_both_link_options_and_the_rule_brings_antipodal_8_home_safely():
    """The figure of docs/liveness.md: on the STARMAC-like link with intent and the set filter, antipodal-8 parks
    (0 goals) with the default law and arrives with separate_moving; 0 violations from the actual positions. The
    stopping certificate, which that page measured (and the law robust-separating keeps)."""
    config = EnvConfig(scenario="antipodal", n_agents=8, max_steps=1000, **CONDITION_PRESETS["starmac"],
                       message_intent=True, view_filter=True)
    live = rollout(config, make_policy("goal", config, seed=0), [0], law="robust",
                   shield_options={"separate_moving": True, "certificate": "stopping"})
    assert live.metrics["certified_start"] and live.metrics["violations"] == 0
    assert live.metrics["min_separation"] >= config.d_min
    assert live.metrics["goals_reached"] == 1.0


def test_the_liveness_script_diagnoses_and_renders_a_short_episode(tmp_path):
    """train.liveness --diagnose's measurement on 60 steps: counts that add up, 0 violations; the CLI refuses an
    unknown link with exit 2."""
    from train import liveness

    record = liveness.diagnose({"separate_moving": True}, steps=60, tail=20)
    assert record["violations"] == 0 and record["steps"] == 60
    assert 0 <= record["braked"] <= record["overriding"] and record["measured"] == 8 * 20
    assert 0.0 <= record["at_rest"] + record["creeping"] <= 1.0 and len(record["mean_speed"]) == 1
    text = liveness.render_diagnosis([{"law": "x", **record}])
    assert text.count("\n") == 13 and "| goals reached | 0.00 |" in text
    assert liveness.main(["--out", str(tmp_path), "--links", "no such link"]) == 2
