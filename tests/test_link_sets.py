"""The link's set filter and intent (ca_env.comms, issue 24): every set a receiver holds contains the sender's
true state, checked against simulation at the edge of each bound, and the claim names the new condition."""

from __future__ import annotations

import numpy as np
import pytest

import ca_env.comms as comms
from agents import make_policy
from ca_env.comms import CONDITION_PRESETS, advance_by_intent, intersect_disks, message_sets, propagate_sets
from ca_env.config import EnvConfig
from ca_env.core import SwarmCore
from shield.robust import compensated_claim, neighbour_sets, robust_view_law
from train.rollout import rollout


def test_intersect_disks_by_hand():
    c, r = intersect_disks(np.array([0.0, 0.0]), np.array(1.0), np.array([0.5, 0.0]), np.array(0.2))
    np.testing.assert_allclose(c, [0.5, 0.0])  # the inner disk
    assert float(r) == pytest.approx(0.2)
    # Two unit disks 1 apart: the lens's chord at x = 0.5, half-length sqrt(0.75).
    c, r = intersect_disks(np.array([0.0, 0.0]), np.array(1.0), np.array([1.0, 0.0]), np.array(1.0))
    np.testing.assert_allclose(c, [0.5, 0.0])
    assert float(r) == pytest.approx(np.sqrt(0.75), abs=1e-7)
    # The chord's foot beyond c2 (x >= d): the lens holds a diameter of disk 2, which is the answer.
    c, r = intersect_disks(np.array([0.0, 0.0]), np.array(1.0), np.array([0.3, 0.0]), np.array(0.8))
    np.testing.assert_allclose(c, [0.3, 0.0])
    assert float(r) == pytest.approx(0.8)


def test_intersect_disks_holds_every_point_of_the_intersection_and_is_no_larger_than_either():
    rng = np.random.default_rng(3)
    for _ in range(300):
        c1, c2 = rng.normal(size=2), rng.normal(size=2)
        r1, r2 = rng.uniform(0.05, 2.0, 2)
        centre, radius = intersect_disks(c1, np.array(r1), c2, np.array(r2))
        if np.linalg.norm(c2 - c1) >= r1 + r2:  # disjoint (not for sets holding one state): the second disk
            np.testing.assert_array_equal(centre, c2)
            assert float(radius) == r2
            continue
        assert float(radius) <= min(r1, r2) + 1e-7  # the rounding allowance
        points = rng.uniform(-3.0, 3.0, (4000, 2))
        inside = (np.linalg.norm(points - c1, axis=1) <= r1) & (np.linalg.norm(points - c2, axis=1) <= r2)
        assert np.all(np.linalg.norm(points[inside] - centre, axis=1) <= radius + 1e-12)


def test_propagated_and_advanced_sets_hold_the_true_motion_at_the_edge():
    """propagate_sets over one step holds the state after any |a| <= a_max from any state of the disks (the
    errors at full radius, the input at full authority); advance_by_intent with the known input holds it with the
    velocity radius unchanged."""
    dt, a_max = 0.05, 1.7
    rng = np.random.default_rng(4)
    for _ in range(200):
        c, w = rng.normal(size=2) * 3, rng.normal(size=2)
        r_p, r_v = rng.uniform(0, 0.3, 2)
        c1, r_p1, w1, r_v1 = propagate_sets(c, np.array(r_p), w, np.array(r_v), a_max, dt)
        ahead_c, ahead_w = advance_by_intent(c, w, np.zeros(2), dt)
        for angle in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            e = np.array([np.cos(angle), np.sin(angle)])
            p, v = c + r_p * e, w + r_v * e[::-1]
            u = a_max * np.array([np.cos(3 * angle), np.sin(3 * angle)])
            p_next, v_next = p + v * dt + u * dt * dt / 2, v + u * dt
            assert np.linalg.norm(p_next - c1) <= r_p1 + 1e-12 and np.linalg.norm(v_next - w1) <= r_v1 + 1e-12
            known_c, known_w = advance_by_intent(c, w, u, dt)
            assert np.linalg.norm(p_next - known_c) <= r_p + r_v * dt + 1e-12
            assert np.linalg.norm(v_next - known_w) <= r_v + 1e-12
        np.testing.assert_allclose(ahead_c, c + w * dt)


def _edge_errors(monkeypatch):
    """Every message error on the edge of its disk (radius exactly the bound), in a random direction."""
    def edge(rng, radius, shape):
        angle = 2.0 * np.pi * rng.random(shape)
        return radius * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    monkeypatch.setattr(comms, "uniform_disk", edge)


@pytest.mark.parametrize("preset", ["starmac", "crazyswarm"])
@pytest.mark.parametrize("options", [{"view_filter": True}, {"message_intent": True},
                                     {"view_filter": True, "message_intent": True}], ids=["filter", "intent", "both"])
def test_every_receivers_set_holds_the_true_state_at_the_edge_of_each_bound(monkeypatch, preset, options):
    """Simulation at the edge: errors at full radius, every vehicle at full authority in a direction that turns
    every few steps; at every sample every receiver's set of every sender holds the true position and velocity,
    and the sets are no larger than the bare messages' sets (strictly smaller somewhere: the option does something)."""
    _edge_errors(monkeypatch)
    n = 6
    config = EnvConfig(scenario="random", n_agents=n, **CONDITION_PRESETS[preset], **options)
    bare = EnvConfig(scenario="random", n_agents=n, **CONDITION_PRESETS[preset])
    core, plain = SwarmCore(config, 2), SwarmCore(bare, 2)
    core.reset(seeds=[0, 1])
    plain.reset(seeds=[0, 1])
    rng = np.random.default_rng(0)
    smaller = False
    for step in range(120):
        if step % 7 == 0:
            angle = rng.uniform(0, 2 * np.pi, (2, n))
        accelerations = config.a_max * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        core.step(accelerations)
        plain.step(accelerations)
        for view, own in ((core.received_view(), core), (plain.received_view(), plain)):
            centres, w, r_p, r_v = neighbour_sets(view.positions, view.velocities, view.ages,
                                                  position_noise=view.position_noise,
                                                  velocity_noise=view.velocity_noise, a_max=config.a_max)
            truth_p = own.positions[:, None, :, :]
            truth_v = own.velocities[:, None, :, :]
            assert np.all(np.linalg.norm(centres - truth_p, axis=-1) <= r_p + 1e-9)
            assert np.all(np.linalg.norm(w - truth_v, axis=-1) <= r_v + 1e-9)
            if own is core:
                mine = (r_p, r_v)
            else:
                assert np.all(mine[0] <= r_p + 1e-7) or "view_filter" not in options  # the rounding allowance
                smaller |= bool(np.any(mine[1] < r_v - 1e-6) or np.any(mine[0] < r_p - 1e-6))
    assert smaller


def test_the_view_law_refuses_bad_per_pair_radii():
    b, n = 1, 3
    positions = np.zeros((b, n, n, 2)) + np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]])[None, None]
    args = (positions, np.zeros((b, n, n, 2)), np.zeros((b, n, n)), np.zeros((b, n, 2)))
    kwargs = dict(d_min=2.0, a_max=np.full((b, n), 1.7), dt=0.05)
    robust_view_law(*args, position_noise=np.full((b, n, n), 0.1), velocity_noise=np.full((b, n, n), 0.1), **kwargs)
    with pytest.raises(ValueError, match="position_noise"):
        robust_view_law(*args, position_noise=np.full((b, n), 0.1), **kwargs)
    with pytest.raises(ValueError, match="velocity_noise"):
        robust_view_law(*args, velocity_noise=-np.ones((b, n, n)), **kwargs)


def test_compensated_claim_names_the_intent_condition():
    config = EnvConfig(**CONDITION_PRESETS["starmac"], message_intent=True, view_filter=True)
    assert compensated_claim(config) is None
    reason = compensated_claim(config, intent_kept=False)
    assert reason is not None and "intent" in reason
    assert compensated_claim(EnvConfig(**CONDITION_PRESETS["starmac"]), intent_kept=False) is None  # no intent: moot
    with pytest.raises(ValueError, match="intent_kept"):
        compensated_claim(config, intent_kept=1)


def test_bare_messages_sets_are_the_law_s_neighbour_sets():
    """One formula: the law's neighbour_sets is the link's message_sets."""
    rng = np.random.default_rng(1)
    p, v, ages = rng.normal(size=(4, 2)), rng.normal(size=(4, 2)), rng.uniform(0, 0.3, 4)
    got = neighbour_sets(p, v, ages, position_noise=0.1, velocity_noise=0.2, a_max=1.7)
    want = message_sets(p, v, ages, position_noise=0.1, velocity_noise=0.2, a_max=1.7)
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)


def test_crazyswarm_with_intent_and_filter_keeps_antipodal_8_moving_and_safe():
    """The figure of docs/liveness.md: with the bare messages antipodal-8 parks (0 goals), with intent and the set
    filter every vehicle arrives; 0 violations from the actual positions either way."""
    fields = dict(scenario="antipodal", n_agents=8, max_steps=500, **CONDITION_PRESETS["crazyswarm"])
    config = EnvConfig(**fields, message_intent=True, view_filter=True)
    assert compensated_claim(config) is None
    live = rollout(config, make_policy("goal", config, seed=0), [0], law="robust")
    assert live.metrics["certified_start"] and live.metrics["violations"] == 0
    assert live.metrics["min_separation"] >= config.d_min
    assert live.metrics["goals_reached"] == 1.0


def test_the_parallel_envs_views_carry_the_filters_radii_per_receiver():
    import ca_env

    env = ca_env.parallel_env(scenario="random", n_agents=4, max_steps=20, view_filter=True,
                              **CONDITION_PRESETS["crazyswarm"])
    env.reset(seed=0)
    env.step({agent: np.zeros(2) for agent in env.agents})
    everyone, mine = env.received_view(), env.received_view("quad_1")
    assert everyone.positions.shape == (4, 4, 2) and np.shape(everyone.position_noise) == (4, 4)
    assert np.shape(mine.position_noise) == (4,) and mine.position_noise[1] == 0.0  # own state exact
    np.testing.assert_array_equal(mine.position_noise, everyone.position_noise[1])
    assert np.all(everyone.ages == 0.0)


def test_conditions_json_takes_both_link_options():
    """``--conditions`` JSON takes ``message_intent`` beside ``view_filter`` (docs/liveness.md says it does)."""
    from ca_env.comms import parse_conditions

    fields = parse_conditions('{"broadcast_period": 0.1, "message_intent": true, "view_filter": true}')
    assert fields == {"broadcast_period": 0.1, "message_intent": True, "view_filter": True}
    assert EnvConfig(**fields).message_intent and EnvConfig(**fields).view_filter
    with pytest.raises(ValueError, match="intentions"):
        parse_conditions('{"intentions": true}')
