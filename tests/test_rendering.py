"""Rendering: frames, avoid-set polygons and overlays, GIFs and separation plots."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from agents import GoalSeeker, ZeroPolicy
from ca_env import EnvConfig, PhysicalState, SwarmEnv
from ca_env.rendering import (
    AvoidSetOverlay,
    Renderer,
    avoid_set_overlay,
    capsule_polygon,
    pair_indices,
    pairwise_separation_series,
    plot_separation,
    record_episode,
    save_gif,
    two_vehicle_polygon,
)


def _segment_distance(points, a, b):
    along = b - a
    s = np.clip((points - a) @ along / max(along @ along, 1e-300), 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * along), axis=-1)


def _red_pixels(frame):
    frame = frame.astype(int)
    return int(np.count_nonzero((frame[..., 0] > 180) & (frame[..., 1] < 80) & (frame[..., 2] < 80)))


# ---------------------------------------------------------------------------- frames


def test_env_render_returns_changing_rgb_frames():
    env = SwarmEnv(render_mode="rgb_array", scenario="random", n_agents=8)
    observations, _ = env.reset(seed=0)
    policy = GoalSeeker.for_config(env.config)
    frames = [env.render()]
    for _ in range(3):
        observations, *_ = env.step(policy.act(observations))
        frames.append(env.render())
    env.close()
    for frame in frames:
        assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
        assert frame.ndim == 3 and frame.shape[-1] == 3 and frame.shape == frames[0].shape
    assert frames[0].shape[:2] == (480, 480)
    assert all(not np.array_equal(a, b) for a, b in zip(frames, frames[1:]))


def test_render_without_mode_is_none():
    env = SwarmEnv(scenario="crossing")
    env.reset(seed=0)
    assert env.render() is None


def test_limits_fixed_within_episode_and_reset_on_new_episode():
    config = EnvConfig(scenario="random", n_agents=4)
    renderer = Renderer(config, size_px=200)
    positions = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0], [5.0, 5.0]])
    goals = positions[::-1] + 1.0
    state = PhysicalState(positions, np.ones((4, 2)), goals, np.full(4, 1.7))
    frame = renderer.draw(state, positions[None])
    assert frame.shape == (200, 200, 3) and frame.dtype == np.uint8
    limits = renderer.limits
    x0, x1, y0, y1 = limits
    assert x1 - x0 == pytest.approx(y1 - y0)  # square, equal aspect
    assert x0 < positions[:, 0].min() and x1 > goals[:, 0].max()
    moved = PhysicalState(positions + 30.0, np.ones((4, 2)), goals, np.full(4, 1.7))
    renderer.draw(moved, np.stack([positions, positions + 30.0]))
    assert renderer.limits == limits
    renderer.draw(moved, (positions + 30.0)[None])  # a one-entry trail: a new episode
    assert renderer.limits != limits
    renderer.close()


def test_overlay_highlights_active_vehicles_and_regions():
    config = EnvConfig(scenario="random", n_agents=3)
    positions = np.array([[0.0, 0.0], [3.0, 0.0], [-6.0, 6.0]])
    velocities = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]])
    state = PhysicalState(positions, velocities, -positions, np.full(3, 1.7))
    renderer = Renderer(config, size_px=240)
    plain = renderer.draw(state, positions[None])
    active = np.array([True, True, False])
    overlay = avoid_set_overlay(state, config, "many-vehicle", active)
    assert isinstance(overlay, AvoidSetOverlay)
    assert {tuple(p) for p in overlay.threat_pairs} == {(0, 1), (1, 0)}
    assert len(overlay.regions) == 2
    shaded = renderer.draw(state, positions[None], overlay=overlay, time=1.25)
    assert shaded.shape == plain.shape
    assert _red_pixels(shaded) > _red_pixels(plain) + 50
    # A synthetic overlay with only a region and no active vehicle is drawn too.
    region = capsule_polygon([-6.0, -6.0], [0.0, 0.0], [3.0, 0.0], 1.0)
    synthetic = renderer.draw(state, positions[None], overlay=AvoidSetOverlay(np.zeros(3, bool), [region]))
    assert not np.array_equal(synthetic, plain)
    with pytest.raises(ValueError, match="overlay.active"):
        renderer.draw(state, positions[None], overlay=AvoidSetOverlay(np.zeros(2, bool)))
    renderer.close()


def test_env_overlay_via_set_render_overlay():
    env = SwarmEnv(render_mode="rgb_array", scenario="crossing")
    env.reset(seed=0)
    plain = env.render()
    state = env.physical_state()
    env.set_render_overlay(avoid_set_overlay(state, env.config, "two-vehicle", np.array([True, False])))
    shaded = env.render()
    env.close()
    assert _red_pixels(shaded) > _red_pixels(plain)


def test_human_mode_without_gui_raises_clearly():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg",):
        pytest.skip("an interactive backend is available")
    with pytest.raises(RuntimeError, match="interactive matplotlib backend"):
        Renderer(EnvConfig(scenario="crossing"), human=True)


# ---------------------------------------------------------------------------- polygons


@pytest.mark.parametrize("start,end", [((0.0, 0.0), (-4.0, 3.0)), ((1.0, -2.0), (1.0, -2.0)), ((0.5, 0.5), (2.0, 0.5))])
def test_capsule_polygon_on_boundary(start, end):
    center, radius = np.array([2.0, -1.0]), 1.5
    polygon = capsule_polygon(center, start, end, radius, n=24)
    a, b = center + np.array(start), center + np.array(end)
    distance = _segment_distance(polygon, a, b)
    assert np.all(distance <= radius + 1e-9)
    np.testing.assert_allclose(distance, radius, atol=1e-9)  # every vertex is on the boundary
    along = b - a
    u = along / np.linalg.norm(along) if np.linalg.norm(along) > 0 else np.array([1.0, 0.0])
    normal = np.array([-u[1], u[0]])
    assert np.max((polygon - b) @ u) == pytest.approx(radius)  # far cap reaches radius beyond b
    assert np.min((polygon - a) @ u) == pytest.approx(-radius)  # near cap, beyond a
    assert np.max((polygon - a) @ normal) == pytest.approx(radius)
    assert np.min((polygon - a) @ normal) == pytest.approx(-radius)


def test_capsule_polygon_rejects_bad_radius():
    with pytest.raises(ValueError):
        capsule_polygon([0, 0], [0, 0], [1, 0], 0.0)


@pytest.mark.parametrize("incoming", [(1.0, 0.0), (0.0, 1.0), (-0.6, 0.8)])
def test_two_vehicle_polygon_head_on_tip_is_stopping_distance(incoming):
    d_min, alpha, speed = 2.0, 1.7, 2.0  # v^2 = 4 <= 2 d_min alpha = 6.8: braking regime
    incoming = np.array(incoming)
    center = np.array([3.0, -4.0])
    # j sits upstream along `incoming` and flies towards i: v_ij = -speed * incoming.
    polygon = two_vehicle_polygon(center, -speed * incoming, d_min, alpha)
    reach = (polygon - center) @ incoming
    assert reach.max() == pytest.approx(d_min + speed**2 / (2 * alpha), rel=1e-9)
    assert reach.min() == pytest.approx(-d_min, rel=1e-9)  # only the keepout disk downstream
    side = (polygon - center) @ np.array([-incoming[1], incoming[0]])
    assert side.max() >= d_min - 1e-9 and side.max() == pytest.approx(-side.min())  # mirror-symmetric


def test_two_vehicle_polygon_fast_tip_and_zero_speed():
    d_min, alpha, speed = 2.0, 1.7, 6.0  # swerving beats braking: tip at v sqrt(2 d / alpha)
    polygon = two_vehicle_polygon([0.0, 0.0], [-speed, 0.0], d_min, alpha)
    assert polygon[:, 0].max() == pytest.approx(speed * np.sqrt(2 * d_min / alpha), rel=1e-9)
    circle = two_vehicle_polygon([1.0, 1.0], [0.0, 0.0], d_min, alpha)
    np.testing.assert_allclose(np.linalg.norm(circle - 1.0, axis=-1), d_min, atol=1e-9)


def test_two_vehicle_polygon_matches_avoid_set_test():
    two_vehicle = pytest.importorskip("shield.two_vehicle")
    if not hasattr(two_vehicle, "in_avoid_set"):
        pytest.skip("shield.two_vehicle.in_avoid_set not available")
    rng = np.random.default_rng(0)
    for _ in range(20):
        velocity = rng.normal(size=2) * rng.uniform(0.2, 6.0)
        alpha = rng.uniform(0.5, 4.0)
        polygon = two_vehicle_polygon([0.0, 0.0], velocity, 2.0, alpha, n=64)
        assert np.all(two_vehicle.in_avoid_set(0.99 * polygon, velocity, 2.0, alpha))
        assert not np.any(two_vehicle.in_avoid_set(1.01 * polygon, velocity, 2.0, alpha))


def test_avoid_set_overlay_laws_and_pairs():
    config = EnvConfig(scenario="random", n_agents=3)
    positions = np.array([[0.0, 0.0], [3.0, 0.0], [-6.0, 6.0]])
    velocities = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]])
    state = PhysicalState(positions, velocities, -positions, np.full(3, 1.7))
    active = np.array([True, False, False])
    two = avoid_set_overlay(state, config, "two-vehicle", active, pairs=[(0, 1)])
    expected = two_vehicle_polygon(positions[0], velocities[1] - velocities[0], config.d_min, 1.7)
    np.testing.assert_allclose(two.regions[0], expected)
    robust = avoid_set_overlay(state, config, "robust", active)
    np.testing.assert_array_equal(robust.threat_pairs, [[0, 1]])
    # capsule: from vehicle 0 towards +x (opposite v_ij = (-2, 0)), L = 2 * 2 / 1.7, radius d_min
    length = 2.0 * 2.0 / 1.7
    np.testing.assert_allclose(robust.regions[0][:, 0].max(), length + config.d_min)
    none = avoid_set_overlay(state, config, "none", active)
    assert none.regions == [] and none.threat_pairs.shape == (0, 2)
    with pytest.raises(ValueError, match="unknown shield law"):
        avoid_set_overlay(state, config, "bogus", active)
    with pytest.raises(ValueError, match="pairs"):
        avoid_set_overlay(state, config, "robust", active, pairs=[(0, 0)])
    with pytest.raises(ValueError, match="active"):
        avoid_set_overlay(state, config, "robust", [True])


# ---------------------------------------------------------------------------- GIFs


def _frames(count, shape=(32, 40)):
    frames = []
    for k in range(count):
        frame = np.zeros(shape + (3,), dtype=np.uint8)
        frame[:, : 4 * (k + 1)] = (255, 40 * k, 0)
        frames.append(frame)
    return frames


def test_save_gif_roundtrip(tmp_path):
    path = save_gif(_frames(5), tmp_path / "sub" / "dir" / "movie.gif", fps=10)
    assert path.is_file()
    with Image.open(path) as image:
        assert image.format == "GIF"
        assert image.n_frames == 5
        assert image.size == (40, 32)
        assert image.info.get("duration") == 100  # GIF frame-delay metadata (ms at fps=10), not a timing


def test_save_gif_errors(tmp_path):
    with pytest.raises(ValueError, match="at least one frame"):
        save_gif([], tmp_path / "a.gif")
    with pytest.raises(ValueError, match=r"\.gif"):
        save_gif(_frames(2), tmp_path / "a.png")
    with pytest.raises(ValueError, match=r"\.gif"):
        save_gif(_frames(2), tmp_path / "a")
    with pytest.raises(ValueError, match="shape"):
        save_gif(_frames(1) + _frames(1, shape=(8, 8)), tmp_path / "a.gif")
    with pytest.raises(ValueError, match="uint8"):
        save_gif([np.zeros((4, 4, 3))], tmp_path / "a.gif")
    with pytest.raises(ValueError, match="fps"):
        save_gif(_frames(2), tmp_path / "a.gif", fps=0)


def test_record_episode(tmp_path):
    env = SwarmEnv(render_mode="rgb_array", scenario="crossing", max_steps=11)
    summary = record_episode(env, ZeroPolicy(), tmp_path / "episode.gif", seed=0, frame_every=3)
    env.close()
    assert summary["steps"] == 11
    assert summary["frames"] == 1 + 3 + 1  # reset, steps 3, 6, 9, and the last state
    assert len(summary["infos"]) == 12
    assert summary["min_separation"] > 0
    with Image.open(summary["path"]) as image:
        assert image.n_frames == summary["frames"]


def test_record_episode_wrapped_and_max_frames(tmp_path):
    from pettingzoo.utils.wrappers import BaseParallelWrapper

    env = BaseParallelWrapper(SwarmEnv(render_mode="rgb_array", scenario="crossing", max_steps=20))
    summary = record_episode(env, ZeroPolicy(), tmp_path / "wrapped.gif", seed=1, frame_every=1, max_frames=4)
    assert summary["steps"] == 20 and summary["frames"] == 4


def test_record_episode_needs_rgb_array(tmp_path):
    env = SwarmEnv(scenario="crossing", max_steps=5)
    with pytest.raises(ValueError, match="rgb_array"):
        record_episode(env, ZeroPolicy(), tmp_path / "x.gif")


# ---------------------------------------------------------------------------- separation


def test_pairwise_separation_series_hand_computed():
    history = np.array(
        [
            [[0.0, 0.0], [3.0, 0.0], [0.0, 4.0]],
            [[1.0, 1.0], [1.0, 2.0], [4.0, 5.0]],
        ]
    )
    expected = np.array([[3.0, 4.0, 5.0], [1.0, 5.0, np.hypot(3.0, 3.0)]])
    np.testing.assert_allclose(pairwise_separation_series(history), expected)
    np.testing.assert_array_equal(pair_indices(3), [[0, 1], [0, 2], [1, 2]])
    assert pairwise_separation_series(np.zeros((4, 1, 2))).shape == (4, 0)
    with pytest.raises(ValueError):
        pairwise_separation_series(np.zeros((4, 3)))


def test_plot_separation_writes_png(tmp_path):
    times = np.linspace(0.0, 5.0, 60)
    history = np.random.default_rng(0).uniform(0, 10, size=(60, 3, 2))
    distances = pairwise_separation_series(history)
    path = plot_separation(times, distances, 2.0, tmp_path / "plots" / "sep.png", title="three", labels=["a", "b", "c"])
    with Image.open(path) as image:
        assert image.format == "PNG"
    with pytest.raises(ValueError, match=r"\.png"):
        plot_separation(times, distances, 2.0, tmp_path / "sep.gif")
    with pytest.raises(ValueError, match="shape"):
        plot_separation(times[:-1], distances, 2.0, tmp_path / "sep.png")


def test_plot_separation_many_pairs(tmp_path):
    n = 25  # 300 pairs > 200: only close pairs plus the minimum
    times = np.linspace(0.0, 10.0, 40)
    start = np.stack([np.arange(n) * 10.0, np.zeros(n)], axis=-1)
    history = np.repeat(start[None], len(times), axis=0)
    history[:, 1, 0] = np.linspace(10.0, 1.0, len(times))  # vehicle 1 closes on vehicle 0
    path = plot_separation(times, pairwise_separation_series(history), 2.0, tmp_path / "many.png")
    with Image.open(path) as image:
        assert image.format == "PNG"
