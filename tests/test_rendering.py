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
    capsule_polygon,
    capsule_polygons,
    overlay_of,
    pair_indices,
    pairwise_separation_series,
    plot_separation,
    record_episode,
    save_episode_gif,
    save_gif,
)
from shield import filter_accelerations
from train.rollout import rollout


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
    velocities = np.array([[2.0, 0.0], [-2.0, 0.0], [0.0, 0.0]])
    state = PhysicalState(positions, velocities, -positions, np.full(3, 1.7))
    renderer = Renderer(config, size_px=240)
    plain = renderer.draw(state, positions[None])
    result = filter_accelerations(positions, velocities, np.zeros((3, 2)), d_min=2.0, a_max=1.7, dt=0.05, law="robust",
                                  certificate="stopping")  # its corridors are the regions drawn
    overlay = overlay_of(result.active, result.regions.select(0), "robust")
    assert isinstance(overlay, AvoidSetOverlay)
    assert {tuple(p) for p in overlay.threat_pairs} == {(0, 1)}
    assert len(overlay.regions) == 2  # the two threatened vehicles' corridors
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
    region = capsule_polygon(state.positions[0], [0.0, 0.0], [4.0, 0.0], 2.0)
    env.set_render_overlay(AvoidSetOverlay(np.array([True, False]), [region]))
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


def test_capsule_polygons_batched_equal_single():
    start = np.array([[0.0, 0.0], [1.0, 2.0]])
    end = np.array([[3.0, 0.0], [1.0, 2.0]])
    radius = np.array([1.0, 0.5])
    batched = capsule_polygons(start, end, radius, n=12)
    assert batched.shape == (2, 26, 2)
    for k in range(2):
        np.testing.assert_allclose(batched[k], capsule_polygon([0.0, 0.0], start[k], end[k], radius[k], n=12))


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


def test_gif_draws_the_recorded_shielded_episode(tmp_path):
    """The GIF is drawn from the episode that was measured: same length, same states, and red
    (shield) marks exactly in the frames after a step the shield overrode or tested regions in."""
    config = EnvConfig(scenario="antipodal", n_agents=6, max_steps=160)
    result = rollout(config, GoalSeeker.for_config(config), [3, 4], law="robust", record=True)
    record = result.record
    # The record is the measured episode: its own pair distances give the metrics' figures.
    for copy, episode in enumerate(result.episodes):
        times, distances = record.pair_distances(copy)
        assert len(times) == episode["steps"] + 1
        assert distances.min() == pytest.approx(episode["min_separation"])
        assert int(np.count_nonzero(distances[1:] < config.d_min)) == episode["violations"]
        assert record.active[: episode["steps"], copy].sum() == pytest.approx(
            episode["intervention_rate"] * episode["steps"] * config.n_agents)
    assert record.active[:, 0].any(), "the antipodal swap should make the shield act"
    summary = save_episode_gif(record, config, tmp_path / "shielded.gif", copy=0, frame_every=4)
    steps = result.episodes[0]["steps"]
    samples = list(range(0, steps + 1, 4))
    samples += [steps] if samples[-1] != steps else []
    assert summary["steps"] == steps and summary["frames"] == len(samples)
    with Image.open(summary["path"]) as image:
        assert image.n_frames == len(samples)
        frames = []
        for k in range(image.n_frames):
            image.seek(k)
            frames.append(np.asarray(image.convert("RGB")))
    for k, t in zip(range(len(frames)), samples):
        shielded = t > 0 and (record.active[t - 1, 0].any() or len(record.regions[0][t - 1][0]) > 0)
        assert (_red_pixels(frames[k]) > 0) == shielded, (k, t)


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
