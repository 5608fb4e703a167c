"""Drawing the swarm: RGB frames, avoid-set overlays, GIFs and separation plots.

Everything here renders off-screen with matplotlib's Agg canvas on a private
:class:`matplotlib.figure.Figure`; pyplot (and its global state) is only touched in the
optional ``human`` mode of :class:`Renderer`.

Conventions follow :mod:`ca_env.dynamics`: positions are ``(N, 2)`` m, relative quantities
of neighbour ``j`` seen from vehicle ``i`` are ``x_j - x_i``.

* :class:`Renderer` draws one frame per call (used by :meth:`ca_env.SwarmEnv.render`).
* :class:`AvoidSetOverlay` shows which vehicles the shield overrode and the avoid regions
  the shield itself tested (each law returns them: :attr:`shield.ShieldResult.regions`);
  :func:`overlay_of` builds one from a law's regions, :func:`capsule_polygons` outlines
  capsule-shaped regions.
* :func:`save_episode_gif` draws a recorded episode (:class:`ca_env.episode.EpisodeRecord`),
  the one that was measured; :func:`record_episode` runs and draws a PettingZoo episode;
  :func:`save_gif` writes frames.
* :func:`pairwise_separation_series` and :func:`plot_separation` make the separation-vs-time
  plots of the paper's Figs. 7 and 9.

This module imports nothing from the shield: regions arrive as outlines.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ca_env.task import task_type_of

#: Vehicle colours: matplotlib's tab10 without red, pink or grey, which are kept for the
#: shield (red = shielded) and for goal lines.
_PALETTE = np.array(
    [
        (0.122, 0.467, 0.706),  # blue
        (1.000, 0.498, 0.055),  # orange
        (0.173, 0.627, 0.173),  # green
        (0.580, 0.404, 0.741),  # purple
        (0.549, 0.337, 0.294),  # brown
        (0.737, 0.741, 0.133),  # olive
        (0.090, 0.745, 0.812),  # cyan
        (0.000, 0.000, 0.502),  # navy
    ]
)
_SHIELD_RED = np.array([0.85, 0.05, 0.05])


def _vehicle_colors(n: int) -> np.ndarray:
    """``(n, 3)`` RGB colours, cycling through :data:`_PALETTE`."""
    return _PALETTE[np.arange(n) % len(_PALETTE)]


# ----------------------------------------------------------------------------------------
# Avoid-set polygons and the overlay
# ----------------------------------------------------------------------------------------


@dataclass
class AvoidSetOverlay:
    """Extra drawing for a frame: what the shield is doing.

    Attributes:
        active: ``(N,)`` bool, vehicles whose acceleration the shield overrides; they are
            drawn with a red dot and a red keepout circle (the paper's Fig. 6(b)).
        regions: polygons, each ``(M, 2)`` in world coordinates (m), shaded translucent red:
            the avoid regions the shield tested, as its law draws them (the stopping
            corridors of ``robust``, the capsules of ``many-vehicle`` around vehicle ``i``,
            the two-vehicle set around vehicle ``i``).
        threat_pairs: ``(P, 2)`` int pairs ``(i, j)`` in conflict, joined by thin red lines.
        law: name of the law the regions belong to (for the title), optional.
    """

    active: np.ndarray
    regions: list[np.ndarray] = field(default_factory=list)
    threat_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    law: str | None = None

    def __post_init__(self) -> None:
        self.active = np.asarray(self.active, dtype=bool).reshape(-1)
        self.regions = [np.asarray(r, dtype=float).reshape(-1, 2) for r in self.regions]
        self.threat_pairs = np.asarray(self.threat_pairs, dtype=np.int64).reshape(-1, 2)


def capsule_polygons(start: np.ndarray, end: np.ndarray, radius: np.ndarray, n: int = 24) -> np.ndarray:
    """Batched capsules (all points within ``radius`` of ``[start, end]``): ``(C, 2), (C, 2), (C,) -> (C, 2 n + 2, 2)``.

    Counter-clockwise: the half circle around ``end`` (the far cap), then the one around
    ``start``. A zero-length segment gives a circle. Every vertex is exactly ``radius``
    from the segment.
    """
    a = np.asarray(start, dtype=float).reshape(-1, 2)
    b = np.asarray(end, dtype=float).reshape(-1, 2)
    radius = np.asarray(radius, dtype=float).reshape(-1)
    along = b - a
    length = np.linalg.norm(along, axis=-1)
    base = np.where(length > 1e-12, np.arctan2(along[:, 1], along[:, 0]), 0.0)
    half = np.linspace(-0.5 * np.pi, 0.5 * np.pi, int(n) + 1)
    far = base[:, None] + half[None, :]
    near = far + np.pi
    r = radius[:, None, None]
    far_points = b[:, None, :] + r * np.stack([np.cos(far), np.sin(far)], axis=-1)
    near_points = a[:, None, :] + r * np.stack([np.cos(near), np.sin(near)], axis=-1)
    return np.concatenate([far_points, near_points], axis=1)


def capsule_polygon(center, start_rel, end_rel, radius: float, n: int = 24) -> np.ndarray:
    """Polygon of a capsule: all points within ``radius`` of a segment.

    The segment runs from ``center + start_rel`` to ``center + end_rel`` (for example the
    many-vehicle avoid set ``A_ij`` drawn around vehicle ``i`` at ``center``).

    Args:
        center: ``(2,)`` m.
        start_rel, end_rel: ``(2,)`` segment ends relative to ``center``, m.
        radius: capsule radius, m (> 0).
        n: segments per half circle (>= 2).

    Returns:
        ``(2 n + 2, 2)`` vertices, counter-clockwise, every one exactly ``radius`` from the
        segment. A zero-length segment gives a circle.
    """
    if not (np.isfinite(radius) and radius > 0):
        raise ValueError(f"capsule radius must be finite and > 0, got {radius!r}")
    if int(n) < 2:
        raise ValueError(f"n must be >= 2, got {n!r}")
    center = np.asarray(center, dtype=float).reshape(2)
    a = center + np.asarray(start_rel, dtype=float).reshape(2)
    b = center + np.asarray(end_rel, dtype=float).reshape(2)
    return capsule_polygons(a[None], b[None], np.array([float(radius)]), int(n))[0]


def overlay_of(active, regions, law: str | None = None) -> AvoidSetOverlay:
    """The overlay of one swarm: ``active`` ``(N,)`` and a law's ``(outlines, pairs)`` for it
    (``ShieldResult.regions.select(copy)``, or None)."""
    outlines, pairs = regions if regions is not None else ([], np.zeros((0, 2), dtype=np.int64))
    return AvoidSetOverlay(active=active, regions=list(outlines), threat_pairs=pairs, law=law)


# ----------------------------------------------------------------------------------------
# Frames
# ----------------------------------------------------------------------------------------


def _interactive_backends() -> set[str]:
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        return {b.lower() for b in backend_registry.list_builtin(BackendFilter.INTERACTIVE)}
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        return {b.lower() for b in rcsetup.interactive_bk}


class Renderer:
    """Draws frames of one swarm with matplotlib, reusing one figure.

    Each frame shows, with one colour per vehicle:

    * vehicles as dots, each inside a **keepout circle of radius d_min / 2**, so two circles
      touch exactly when the vehicles are ``d_min`` apart and overlap on a separation
      violation;
    * velocity arrows (length: the distance covered in ``arrow_time`` seconds);
    * goals as small crosses, with a faint line from each vehicle to its goal;
    * short trails of recent positions;
    * a title with the time, when given, and the number of shielded vehicles;
    * an optional :class:`AvoidSetOverlay`: shielded vehicles get a red dot and a red
      keepout circle, avoid-set regions are shaded translucent red and threat pairs joined
      by thin red dashed lines;
    * whatever the task draws (its :class:`ca_env.task.TaskPainter`, from ``config.task_type``), from
      the ``belief`` :meth:`draw` is given (the task's frame, :meth:`ca_env.task.Task.frame`). The
      search task's, instead of the goals, which mean nothing there: the belief's particles (small
      blue dots), the true targets (red stars) and each vehicle's latest bearing ray (orange); the
      axes then frame the search region.

    **In space** (``config.dim == 3``) a frame is two views side by side, each ``size_px``
    square: the top view (x, y) and the side view (x, z), each drawn as above from the
    projection of the state onto its plane (the side view's keepout is an ellipse of height
    ``d_min_z`` when the config has one). Avoid-set regions are planar and are not drawn;
    ``human`` mode is planar (:class:`ca_env.EnvConfig` refuses it with ``dim = 3``).

    The axis limits are fixed for an episode, so frames do not jump: a square around the
    bounding box of the positions and goals of the first state drawn, padded. They are
    recomputed when a new episode is detected (a trail of length 1, or shorter than the
    previous one, as :meth:`ca_env.SwarmEnv.render` passes after ``reset``) or after
    :meth:`reset_limits`.

    Args:
        config: the :class:`ca_env.EnvConfig` (``d_min``, ``scenario``, ``n_agents``).
        human: draw into an on-screen matplotlib window (needs an interactive backend,
            else ``RuntimeError``); :meth:`draw` still returns the frame.
        size_px: frame width and height in pixels.
        dpi: figure resolution (sets the size of text and markers relative to the frame).
        arrow_time: velocity arrows show the displacement over this many seconds.
        plane: the two coordinates one view draws, ``(0, 1)`` (x, y) or ``(0, 2)`` (x, z) of a 3-D state;
            None (the default): the whole state, two views in space.
    """

    def __init__(self, config, human: bool = False, size_px: int = 480, dpi: int = 100, arrow_time: float = 1.0,
                 plane: tuple[int, int] | None = None):
        if int(size_px) < 64:
            raise ValueError(f"size_px must be >= 64, got {size_px!r}")
        dim = getattr(config, "dim", 2)
        if dim == 3 and human:
            raise ValueError("render_mode 'human' is planar (dim 2); with dim = 3 use 'rgb_array'")
        self.plane = plane
        # Space: a top and a side view, each a planar renderer of the projected state (class docstring).
        self._views = None if dim == 2 or plane is not None else [
            Renderer(config, False, size_px, dpi, arrow_time, plane=(0, 1)),
            Renderer(config, False, size_px, dpi, arrow_time, plane=(0, 2))]
        names = ("x (m)", "y (m)", "z (m)")
        self._labels = (names[0], names[1]) if plane is None else (names[plane[0]], names[plane[1]])
        d_min_z = getattr(config, "d_min_z", None)
        self._keepout_height = float(d_min_z) if plane == (0, 2) and d_min_z is not None else float(config.d_min)
        self.config = config
        self.human = bool(human)
        self.size_px = int(size_px)
        self.dpi = int(dpi)
        self.arrow_time = float(arrow_time)
        self.d_min = float(config.d_min)
        self.limits: tuple[float, float, float, float] | None = None
        self.painter = task_type_of(getattr(config, "task", "goal")).painter(config)  # the task's picture
        self._figure = None
        self._n = None
        self._last_trail_length = 0
        if self.human:
            self._check_human()

    # -- set-up ---------------------------------------------------------------------------

    def _check_human(self) -> None:
        import matplotlib

        backend = matplotlib.get_backend().lower()
        if backend not in _interactive_backends():
            raise RuntimeError(
                f"render_mode='human' needs an interactive matplotlib backend (e.g. TkAgg, QtAgg) and a display, "
                f"but the backend is {backend!r}; use render_mode='rgb_array' and save frames with "
                f"ca_env.rendering.save_gif instead"
            )

    def reset_limits(self) -> None:
        """Recompute the axis limits from the next state drawn."""
        self.limits = None
        for view in self._views or ():
            view.reset_limits()

    def _compute_limits(self, positions: np.ndarray, goals: np.ndarray) -> tuple[float, float, float, float]:
        points = self.painter.view_points(positions, goals)  # the task's (the search region, not its goals)
        points = points[np.all(np.isfinite(points), axis=-1)]
        if points.size == 0:
            points = np.zeros((1, 2))
        low, high = points.min(axis=0), points.max(axis=0)
        middle = 0.5 * (low + high)
        half = 0.5 * float(np.max(high - low))
        half = max(half + max(1.5 * self.d_min, 0.08 * half), 2.0 * self.d_min)
        return (middle[0] - half, middle[0] + half, middle[1] - half, middle[1] + half)

    def _build(self, n: int) -> None:
        from matplotlib.collections import EllipseCollection, LineCollection, PolyCollection

        if self._figure is not None:
            self._close_figure()
        inches = self.size_px / self.dpi
        if self.human:
            import matplotlib.pyplot as plt

            figure = plt.figure(figsize=(inches, inches), dpi=self.dpi)
            plt.ion()
            plt.show(block=False)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            figure = Figure(figsize=(inches, inches), dpi=self.dpi)
            FigureCanvasAgg(figure)
        axes = figure.add_axes((0.12, 0.09, 0.84, 0.84))
        axes.set_aspect("equal", adjustable="box")
        axes.set_xlabel(self._labels[0], fontsize=8, labelpad=1)
        axes.set_ylabel(self._labels[1], fontsize=8, labelpad=1)
        axes.tick_params(labelsize=7, pad=1)
        axes.grid(True, linewidth=0.3, alpha=0.4)

        colors = _vehicle_colors(n)
        zeros = np.zeros((n, 2))
        self._colors = colors
        self._face = np.concatenate([colors, np.full((n, 1), 0.10)], axis=1)
        self._edge = np.concatenate([colors, np.full((n, 1), 0.75)], axis=1)

        self._regions = PolyCollection([], facecolors=(0.9, 0.1, 0.1, 0.16), edgecolors=(0.8, 0.0, 0.0, 0.45),
                                       linewidths=0.6, zorder=1.0)
        self._goal_lines = LineCollection([], colors=(0.4, 0.4, 0.4, 0.25), linewidths=0.7, zorder=1.2)
        self._trails = LineCollection([], colors=colors, linewidths=1.1, alpha=0.55, zorder=1.5)
        self._keepout = EllipseCollection(
            np.full(n, self.d_min), np.full(n, self._keepout_height), np.zeros(n), units="xy",
            offsets=zeros, offset_transform=axes.transData,
            facecolors=self._face, edgecolors=self._edge, linewidths=0.8, zorder=2.0,
        )
        self._threats = LineCollection([], colors=[_SHIELD_RED], linewidths=0.8, linestyles="--", zorder=2.5)
        for collection in (self._regions, self._goal_lines, self._trails, self._keepout, self._threats):
            axes.add_collection(collection, autolim=False)
        self._goals = axes.scatter(zeros[:, 0], zeros[:, 1], s=28, marker="x", c=colors, linewidths=1.0, zorder=1.8)
        self._arrows = axes.quiver(
            zeros[:, 0], zeros[:, 1], zeros[:, 0], zeros[:, 1], angles="xy", scale_units="xy",
            scale=1.0 / self.arrow_time, width=0.004, headwidth=3.5, headlength=4.0, color="0.15", zorder=3.0,
        )
        self._dots = axes.scatter(zeros[:, 0], zeros[:, 1], s=14, c=colors, edgecolors="none", zorder=4.0)
        self._title = axes.set_title("", fontsize=9, pad=4)
        extra = self.painter.build(axes)
        # Blitting: everything that changes between frames is "animated" (skipped by
        # canvas.draw()); the static rest (axes, ticks, grid) is drawn once per episode into
        # a background that each frame restores before drawing the dynamic artists on top.
        self._dynamic = extra + [self._regions, self._goal_lines, self._trails, self._goals, self._keepout,
                                 self._threats, self._arrows, self._dots, self._title]
        for artist in self._dynamic:
            artist.set_animated(True)
        self._background = None
        if self.human:  # a resized window invalidates the saved background
            figure.canvas.mpl_connect("resize_event", lambda event: setattr(self, "_background", None))
        self._figure, self._axes, self._n = figure, axes, n

    # -- drawing --------------------------------------------------------------------------

    def draw(self, state, trail=None, overlay=None, time: float | None = None, title: str | None = None,
             belief=None) -> np.ndarray:
        """Draw one frame.

        Args:
            state: a :class:`ca_env.PhysicalState` (``positions``, ``velocities``, ``goals``).
            trail: ``(T, N, 2)`` recent positions, oldest first (``None``: no trails).
            overlay: an :class:`AvoidSetOverlay` (or any object with ``active``, ``regions``
                and optionally ``threat_pairs``), or ``None``.
            time: simulation time, s, shown in the title when given.
            title: text replacing the default title prefix (scenario and N).
            belief: what the task's painter draws (:meth:`ca_env.task.Task.frame`), or ``None``. The
                search task's: a mapping with ``particles`` ``(T, M, 2)`` m, ``targets`` ``(T, 2)`` m
                and ``bearings`` ``(N, T)`` rad (NaN: none yet).

        Returns:
            ``(size_px, size_px, 3)`` uint8 RGB frame; ``(size_px, 2 size_px, 3)`` in space (two views).
        """
        if self._views is not None:
            return self._draw_views(state, trail, overlay, time, title)
        positions = np.asarray(state.positions, dtype=float)
        velocities = np.asarray(state.velocities, dtype=float)
        goals = np.asarray(state.goals, dtype=float)
        n = positions.shape[0]
        for name, array in (("positions", positions), ("velocities", velocities), ("goals", goals)):
            if array.shape != (n, 2):
                raise ValueError(f"state.{name} has shape {array.shape}, expected ({n}, 2)")
        trail = None if trail is None else np.asarray(trail, dtype=float)
        if trail is not None and (trail.ndim != 3 or trail.shape[1:] != (n, 2)):
            raise ValueError(f"trail has shape {trail.shape}, expected (T, {n}, 2)")
        trail_length = 0 if trail is None else trail.shape[0]
        if trail is not None and (trail_length == 1 or trail_length < self._last_trail_length):
            self.limits = None  # a new episode
        self._last_trail_length = trail_length
        if self._figure is None or self._n != n:
            self._build(n)
        if self.limits is None:
            self.limits = self._compute_limits(positions, goals)
            self._axes.set_xlim(self.limits[0], self.limits[1])
            self._axes.set_ylim(self.limits[2], self.limits[3])
            self._background = None

        self._dots.set_offsets(positions)
        self._keepout.set_offsets(positions)
        if self.painter.shows_goals:
            self._goals.set_offsets(goals)
            self._goal_lines.set_segments(np.stack([positions, goals], axis=1))
        else:
            self._goals.set_offsets(np.zeros((0, 2)))
            self._goal_lines.set_segments([])
        self.painter.draw(positions, belief)
        self._arrows.set_offsets(positions)
        self._arrows.set_UVC(velocities[:, 0], velocities[:, 1])
        self._trails.set_segments(np.swapaxes(trail, 0, 1) if trail_length > 1 else [])

        face, edge, dots = self._face.copy(), self._edge.copy(), self._colors.copy()
        regions, threat_segments, shielded = [], [], None
        if overlay is not None:
            active = np.asarray(getattr(overlay, "active", np.zeros(n, dtype=bool)), dtype=bool).reshape(-1)
            if active.shape != (n,):
                raise ValueError(f"overlay.active has {active.size} entries, expected {n}")
            face[active] = np.append(_SHIELD_RED, 0.28)
            edge[active] = np.append(_SHIELD_RED, 1.0)
            dots[active] = _SHIELD_RED
            shielded = int(active.sum())
            regions = [np.asarray(r, dtype=float).reshape(-1, 2) for r in getattr(overlay, "regions", [])]
            pairs = np.asarray(getattr(overlay, "threat_pairs", np.zeros((0, 2))), dtype=np.int64).reshape(-1, 2)
            if pairs.size:
                pairs = np.unique(np.sort(pairs, axis=1), axis=0)  # (i, j) and (j, i): one line
                threat_segments = np.stack([positions[pairs[:, 0]], positions[pairs[:, 1]]], axis=1)
        self._keepout.set_facecolor(face)
        self._keepout.set_edgecolor(edge)
        self._dots.set_facecolor(dots)
        self._regions.set_verts(regions)
        self._threats.set_segments(threat_segments)

        parts = [title if title is not None else f"{self.config.scenario}, N = {n}"]
        if time is not None:
            parts.append(f"t = {time:6.2f} s")
        if shielded is not None:
            parts.append(f"shielded {shielded}/{n}")
        self._title.set_text("   ".join(parts))
        return self._render()

    def _draw_views(self, state, trail, overlay, time, title) -> np.ndarray:
        """A 3-D state as its top and side views side by side (class docstring)."""
        from types import SimpleNamespace

        arrays = {name: np.asarray(getattr(state, name), dtype=float) for name in ("positions", "velocities", "goals")}
        n = arrays["positions"].shape[0]
        for name, array in arrays.items():
            if array.shape != (n, 3):
                raise ValueError(f"state.{name} has shape {array.shape}, expected ({n}, 3)")
        trail = None if trail is None else np.asarray(trail, dtype=float)
        if trail is not None and (trail.ndim != 3 or trail.shape[1:] != (n, 3)):
            raise ValueError(f"trail has shape {trail.shape}, expected (T, {n}, 3)")
        flat = None if overlay is None else SimpleNamespace(  # planar avoid-set regions mean nothing here
            active=getattr(overlay, "active", np.zeros(n, dtype=bool)), regions=[],
            threat_pairs=getattr(overlay, "threat_pairs", np.zeros((0, 2), dtype=np.int64)))
        frames = []
        for view, name in zip(self._views, ("top", "side")):
            axes = list(view.plane)
            projected = SimpleNamespace(**{key: value[:, axes] for key, value in arrays.items()})
            label = title if title is not None else f"{self.config.scenario}, N = {n}"
            frames.append(view.draw(projected, None if trail is None else trail[..., axes], flat, time,
                                    f"{label}, {name}"))
        return np.concatenate(frames, axis=1)

    def _render(self) -> np.ndarray:
        figure = self._figure
        canvas = figure.canvas
        if self._background is None:
            canvas.draw()
            self._background = canvas.copy_from_bbox(figure.bbox)
        else:
            canvas.restore_region(self._background)
        for artist in self._dynamic:
            figure.draw_artist(artist)
        frame = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        if self.human:
            canvas.blit(figure.bbox)
            canvas.flush_events()
        return frame

    def _close_figure(self) -> None:
        if self._figure is not None and self.human:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
        self._figure = None
        self._n = None

    def close(self) -> None:
        """Release the figure (closes the window in human mode)."""
        for view in self._views or ():
            view.close()
        self._close_figure()
        self.limits = None
        self._last_trail_length = 0


# ----------------------------------------------------------------------------------------
# Animations
# ----------------------------------------------------------------------------------------


def _checked_path(path, suffix: str) -> Path:
    path = Path(path)
    if path.suffix.lower() != suffix:
        raise ValueError(f"path must end in {suffix}, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def save_gif(frames: Sequence[np.ndarray], path, fps: float = 20) -> Path:
    """Write ``frames`` as a looping animated GIF with Pillow.

    Args:
        frames: non-empty list of ``(H, W, 3)`` uint8 RGB frames, all the same shape.
        path: output file; must end in ``.gif``; parent folders are created.
        fps: frames per second (> 0). GIF stores delays in 10 ms units, so the rate is
            rounded accordingly.

    Returns:
        The path written.

    Raises:
        ValueError: no frames, a bad frame, mismatched shapes, a bad ``fps`` or a path not
            ending in ``.gif``.

    Note: Pillow merges consecutive identical frames into one longer frame.
    """
    from PIL import Image

    frames = list(frames)
    if not frames:
        raise ValueError("save_gif needs at least one frame, got none")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be > 0, got {fps!r}")
    shape = np.asarray(frames[0]).shape
    for k, frame in enumerate(frames):
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[-1] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"frame {k} must be an (H, W, 3) uint8 array, got shape {frame.shape} dtype {frame.dtype}")
        if frame.shape != shape:
            raise ValueError(f"frame {k} has shape {frame.shape}, but frame 0 has {shape}")
    path = _checked_path(path, ".gif")
    images = [Image.fromarray(np.ascontiguousarray(frame)) for frame in frames]
    duration = max(10, int(round(100.0 / fps)) * 10)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0)
    return path


def record_episode(env, policy, path, max_frames: int = 400, seed: int | None = None,
                   frame_every: int = 2) -> dict[str, Any]:
    """Run one episode, render it every ``frame_every`` steps and save a GIF.

    Only ``reset``, ``step``, ``render`` and ``agents`` of the env are used, so PettingZoo
    wrappers (e.g. a shield wrapper) work. The episode runs to its end; after
    ``max_frames`` frames no more are rendered. The first and the last state are always
    drawn (if the frame budget allows). The GIF plays in real time, at
    ``env.metadata["render_fps"] / frame_every`` frames per second.

    Args:
        env: a PettingZoo parallel env created with ``render_mode="rgb_array"``.
        policy: an object with ``act(observations) -> actions`` (dicts keyed by agent).
        path: GIF path (must end in ``.gif``).
        max_frames: most frames to keep (>= 1).
        seed: passed to ``env.reset``.
        frame_every: render every this many steps (>= 1).

    Returns:
        ``{"path", "frames", "steps", "infos"}``: the GIF path, the number of frames, the
        number of steps, and the list of per-step info dicts (``infos[0]`` from ``reset``).
        With the :class:`ca_env.SwarmEnv` infos, also ``"min_separation"`` (m, over the
        episode), ``"cost"`` (summed over agents and steps) and ``"goals_reached"``.

    Raises:
        ValueError: bad arguments, or an env that does not return RGB frames.
    """
    if int(max_frames) < 1 or int(frame_every) < 1:
        raise ValueError(f"max_frames and frame_every must be >= 1, got {max_frames!r} and {frame_every!r}")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"path must end in .gif, got {str(path)!r}")

    def render() -> np.ndarray:
        frame = env.render()
        if not isinstance(frame, np.ndarray) or frame.ndim != 3:
            raise ValueError("env.render() did not return an RGB array; create the env with render_mode='rgb_array'")
        return frame

    observations, info = env.reset(seed=seed)
    infos = [info]
    frames = [render()]
    steps = 0
    rendered_last = True
    while env.agents:
        observations, _, _, _, info = env.step(policy.act(observations))
        infos.append(info)
        steps += 1
        rendered_last = False
        if steps % int(frame_every) == 0 and len(frames) < int(max_frames):
            frames.append(render())
            rendered_last = True
    if not rendered_last and len(frames) < int(max_frames):
        frames.append(render())
    save_gif(frames, path, fps=max(1.0, _env_fps(env) / int(frame_every)))
    summary: dict[str, Any] = {"path": path, "frames": len(frames), "steps": steps, "infos": infos}
    try:
        step_infos = infos[1:] or infos
        summary["min_separation"] = float(min(d["min_separation"] for i in step_infos for d in i.values()))
        summary["cost"] = float(sum(d["cost"] for i in infos[1:] for d in i.values()))
        summary["goals_reached"] = int(sum(bool(d["reached"]) for d in infos[-1].values()))
    except (KeyError, TypeError, AttributeError, ValueError):
        pass
    return summary


def save_episode_gif(record, config, path, copy: int = 0, max_frames: int = 400, frame_every: int = 2,
                     title: str | None = None) -> dict[str, Any]:
    """Draw copy ``copy`` of a recorded episode (:class:`ca_env.episode.EpisodeRecord`) as a GIF.

    This draws the episode that was measured, never a re-run. Frame ``t`` shows sample
    ``t`` with the shield's overrides and the regions it tested in the step that led
    there. The first and last samples are always drawn (within ``max_frames``); the GIF
    plays in real time, at ``1 / (dt * frame_every)`` frames per second. Frames also show what
    the task recorded of the copy (``record.task``, drawn by the task's painter; the search task's
    belief: particles, targets and the vehicles' latest bearings).

    Args:
        record: the recorded episode(s); ``record.regions`` holds the copy's regions if any.
        config: the :class:`ca_env.EnvConfig` of the episode (scales, ``d_min``, scenario).
        path: GIF path (must end in ``.gif``); parent folders are created.
        copy: which recorded copy to draw.
        max_frames: most frames (>= 2).
        frame_every: draw every this many samples (>= 1).
        title: frame title (default: scenario and N).

    Returns:
        ``{"path", "frames", "steps"}``.
    """
    from ca_env.core import PhysicalState

    if int(max_frames) < 2 or int(frame_every) < 1:
        raise ValueError(f"max_frames must be >= 2 and frame_every >= 1, got {max_frames!r} and {frame_every!r}")
    path = _checked_path(path, ".gif")
    steps = int(record.steps[copy]) if record.steps is not None else record.positions.shape[0] - 1
    samples = list(range(0, steps + 1, int(frame_every)))[: int(max_frames) - 1]
    if samples[-1] != steps:
        samples.append(steps)
    regions = record.regions.get(copy)
    recorded = (getattr(record, "task", None) or {}).get(copy)  # the task's frames, {name: [per sample]}
    a_max = config.a_max_array
    renderer = Renderer(config)
    frames = []
    try:
        for t in samples:
            state = PhysicalState(record.positions[t, copy], record.velocities[t, copy], record.goals[copy], a_max)
            overlay = None
            if t > 0 and record.law is not None:
                overlay = overlay_of(record.active[t - 1, copy], regions[t - 1] if regions else None, record.law)
            belief = None if recorded is None else {name: values[t] for name, values in recorded.items()}
            frames.append(renderer.draw(state, record.positions[max(0, t - 39): t + 1, copy], overlay=overlay,
                                        time=t * record.dt, title=title, belief=belief))
    finally:
        renderer.close()
    save_gif(frames, path, fps=max(1.0, 1.0 / (record.dt * int(frame_every))))
    return {"path": path, "frames": len(frames), "steps": steps}


def _env_fps(env) -> float:
    metadata = getattr(env, "metadata", None) or {}
    try:
        fps = float(metadata.get("render_fps", 20))
    except (TypeError, ValueError):
        fps = 20.0
    return fps if np.isfinite(fps) and fps > 0 else 20.0


# ----------------------------------------------------------------------------------------
# Separation plots
# ----------------------------------------------------------------------------------------


def pair_indices(n_agents: int) -> np.ndarray:
    """``(P, 2)`` pairs ``(i, j)``, ``i < j``, in the column order of
    :func:`pairwise_separation_series` (row-major upper triangle, ``P = N (N - 1) / 2``)."""
    i, j = np.triu_indices(int(n_agents), k=1)
    return np.stack([i, j], axis=-1)


def pairwise_separation_series(position_history) -> np.ndarray:
    """Centre distances of every pair over time.

    Args:
        position_history: ``(T, N, D)`` positions, m (D = 2, or 3 in space).

    Returns:
        ``(T, P)`` distances, m, for the pairs ``i < j`` of :func:`pair_indices`
        (``(0, 1), (0, 2), ..., (1, 2), ...``), from :func:`ca_env.dynamics.pairwise_distances`.
    """
    from ca_env.dynamics import pairwise_distances

    history = np.asarray(position_history, dtype=float)
    if history.ndim != 3 or history.shape[-1] not in (2, 3):
        raise ValueError(f"position_history must have shape (T, N, 2) or (T, N, 3), got {history.shape}")
    i, j = np.triu_indices(history.shape[1], k=1)
    return pairwise_distances(history)[:, i, j]


def plot_separation(times, pair_distances, d_min: float, path, title: str | None = None,
                    labels: Sequence[str] | None = None, max_pairs: int = 200, minimum=None,
                    total_pairs: int | None = None) -> Path:
    """Separation distance of every pair against time, with a ``d_min`` line (Figs. 7, 9).

    With more than ``max_pairs`` pairs only those that ever come within ``3 d_min`` are
    drawn (thin), plus the minimum over *all* pairs at each time as a bold black line; the
    legend says how many pairs are shown. A swarm too large for every pair's series passes
    only the close ones (:meth:`ca_env.episode.EpisodeRecord.close_pair_distances`) with
    ``minimum`` and ``total_pairs``.

    Args:
        times: ``(T,)`` s.
        pair_distances: ``(T, P)`` m (e.g. from :func:`pairwise_separation_series`); ``(T,)``
            is one pair.
        d_min: minimum separation, m, drawn as a red dashed line.
        path: output PNG (must end in ``.png``); parent folders are created.
        title: plot title.
        labels: ``P`` pair names for the legend, used when all pairs are drawn and
            ``P <= 12``.
        max_pairs: above this many pairs, draw only the close ones.
        minimum: ``(T,)`` m, the minimum over all pairs at each time, when ``pair_distances`` holds
            only some of them (then ``total_pairs`` is required); default: computed from them.
        total_pairs: the number of pairs of the swarm, when ``pair_distances`` holds only some.

    Returns:
        The path written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    times = np.asarray(times, dtype=float).reshape(-1)
    distances = np.asarray(pair_distances, dtype=float)
    if distances.ndim == 1:
        distances = distances[:, None]
    if distances.ndim != 2 or distances.shape[0] != times.shape[0]:
        raise ValueError(f"pair_distances has shape {distances.shape}, expected ({times.shape[0]}, P) to match times")
    if not (np.isfinite(d_min) and d_min > 0):
        raise ValueError(f"d_min must be finite and > 0, got {d_min!r}")
    if labels is not None and len(labels) != distances.shape[1]:
        raise ValueError(f"got {len(labels)} labels for {distances.shape[1]} pairs")
    if (minimum is None) != (total_pairs is None):
        raise ValueError("give minimum and total_pairs together (a subset of the pairs), or neither")
    if minimum is not None:
        minimum = np.asarray(minimum, dtype=float).reshape(-1)
        if minimum.shape != times.shape or total_pairs < distances.shape[1]:
            raise ValueError(f"minimum has shape {minimum.shape} for {times.shape[0]} times, and total_pairs = "
                             f"{total_pairs} for {distances.shape[1]} pairs given")
    path = _checked_path(path, ".png")
    total = distances.shape[1] if total_pairs is None else int(total_pairs)

    figure = Figure(figsize=(7.0, 4.0), dpi=110)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    finite = np.where(np.isfinite(distances), distances, np.nan)
    few = total <= max_pairs
    if few:
        shown = np.arange(distances.shape[1])
    else:
        with np.errstate(invalid="ignore"):
            shown = np.flatnonzero(np.nanmin(np.where(np.isnan(finite), np.inf, finite), axis=0) < 3.0 * d_min)
    if few and labels is not None and total <= 12:
        for k in shown:
            axes.plot(times, finite[:, k], linewidth=1.2, label=str(labels[k]))
    elif shown.size:
        colors = _vehicle_colors(shown.size) if shown.size <= 12 else None
        segments = [np.stack([times, finite[:, k]], axis=-1) for k in shown]
        lines = LineCollection(segments, colors=colors if colors is not None else "tab:blue",
                               linewidths=1.0 if shown.size <= 12 else 0.6,
                               # thousands of close pairs in a swarm: fainter lines, so their density shows
                               alpha=1.0 if shown.size <= 12 else max(0.03, 0.35 * min(1.0, (200 / shown.size) ** 0.5)))
        what = f"{total} pair{'s' if total != 1 else ''}" if few else f"{shown.size:,} of {total:,} pairs (within 3 d_min)"
        lines.set_label(what)
        axes.add_collection(lines)
    if total and not few:
        with np.errstate(invalid="ignore"):
            envelope = np.nanmin(np.where(np.isnan(finite), np.inf, finite), axis=1) if minimum is None else minimum
        axes.plot(times, np.where(np.isfinite(envelope), envelope, np.nan), color="black", linewidth=2.0,
                  label=f"minimum over all {total:,} pairs")
    axes.axhline(d_min, color=_SHIELD_RED, linestyle="--", linewidth=1.3, label=f"d_min = {d_min:g} m")

    drawn = finite[:, shown] if shown.size else np.zeros((0,))
    top = np.nanmax(drawn) if drawn.size and np.isfinite(np.nanmax(drawn)) else 2.0 * d_min
    if not few:  # the close pairs' series run far off later; what matters is near d_min
        top = min(top, 4.0 * d_min)
    axes.set_xlim(times[0] if times.size else 0.0, times[-1] if times.size > 1 else 1.0)
    axes.set_ylim(0.0, 1.05 * max(top, 1.5 * d_min))
    axes.set_xlabel("time (s)")
    axes.set_ylabel("separation distance (m)")
    axes.grid(True, linewidth=0.3, alpha=0.5)
    if title:
        axes.set_title(title)
    axes.legend(loc="upper right", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, format="png")
    return path


def _still_view(figure, whole, zoom, positions, velocities, active, d_min: float, inset: float, *,
                axis: str = "y", height: float | None = None, low=None, among=None) -> np.ndarray:
    """Draw one view of :func:`save_swarm_still`: the density of the whole field on ``whole`` and the inset on
    ``zoom``, both in the plane of the ``(N, 2)`` projected ``positions`` (m) and ``velocities`` (m/s).

    Args:
        axis: the name of the second coordinate ("y" for the top view, "z" for the side view).
        height: the keepout's extent along that coordinate, m (``d_min`` when None: a disk).
        low: the inset's lower corner ``(2,)`` m; None places it where overriding vehicles are densest.
        among: ``(N,)`` bool, the vehicles the inset may show (None: all).

    Returns:
        The inset's lower corner ``(2,)``, m.
    """
    from matplotlib.collections import EllipseCollection
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Rectangle

    counts, xs, ys = np.histogram2d(positions[:, 0], positions[:, 1], bins=120)
    shown = whole.imshow(np.where(counts > 0, counts, np.nan).T, origin="lower", extent=(xs[0], xs[-1], ys[0], ys[-1]),
                         cmap="viridis", norm=LogNorm(vmin=1, vmax=max(2.0, counts.max())), aspect="equal")
    figure.colorbar(shown, ax=whole, fraction=0.046, pad=0.02, label=f"vehicles per {xs[1] - xs[0]:.0f} m cell")
    centre = None
    if np.count_nonzero(active):
        whole.scatter(positions[active, 0], positions[active, 1], s=1.5, c="red", lw=0, label="overridden this step")
        whole.legend(loc="upper right", fontsize=8, markerscale=6)
        if low is None:  # the inset goes where overriding vehicles are densest
            busy, bx, by = np.histogram2d(positions[active, 0], positions[active, 1],
                                          bins=max(1, int((xs[-1] - xs[0]) / inset)))
            i, j = np.unravel_index(np.argmax(busy), busy.shape)
            centre = np.array([0.5 * (bx[i] + bx[i + 1]), 0.5 * (by[j] + by[j + 1])])
    elif low is None:
        centre = positions.mean(axis=0)
    if low is None:
        low = centre - 0.5 * inset
    whole.add_patch(Rectangle(low, inset, inset, fill=False, ec="white", lw=1.2))
    whole.set_xlabel("x, m")
    whole.set_ylabel(f"{axis}, m")
    whole.set_title(f"{len(positions):,} vehicles: density" + ("" if axis == "y" else " (side view, x and z)"),
                    fontsize=10)
    height = d_min if height is None else height
    inside = np.all((positions >= low - d_min) & (positions <= low + inset + d_min), axis=1)
    if among is not None:
        inside &= among
    colours = np.where(active[inside], "tab:red", "tab:blue")
    zoom.add_collection(EllipseCollection(np.full(inside.sum(), d_min), np.full(inside.sum(), height), 0.0,
                                          units="xy", offsets=positions[inside], offset_transform=zoom.transData,
                                          facecolors="none", edgecolors=colours, linewidths=0.8))
    zoom.quiver(positions[inside, 0], positions[inside, 1], velocities[inside, 0], velocities[inside, 1], color=colours,
                angles="xy", scale_units="xy", scale=0.5, width=0.002)
    zoom.set_xlim(low[0], low[0] + inset)
    zoom.set_ylim(low[1], low[1] + inset)
    zoom.set_aspect("equal")
    zoom.set_xlabel("x, m")
    if axis != "y":
        zoom.set_ylabel(f"{axis}, m")
    keepout = (f"d_min disks (diameter {d_min:g} m)" if height == d_min
               else f"keepout ellipses ({d_min:g} m wide, {height:g} m tall)")
    zoom.set_title(f"inset {inset:.0f} m: {keepout}, velocity x 2 s; red: overridden", fontsize=10)
    return low


def save_swarm_still(positions, velocities, active, d_min: float, path, *, title: str = "", inset: float = 120.0,
                     d_min_z: float | None = None) -> Path:
    """A still of a large swarm that stays readable: vehicle density over the whole field, and
    an inset of ``inset`` m square around the most crowded overriding vehicle, with each
    vehicle as a ``d_min`` disk, its velocity and, in red, the vehicles the shield overrode.

    Drawing ``N`` disks is what a GIF of every vehicle (:func:`save_episode_gif`) would cost per
    frame, and at swarm scale they would fill the frame: this still is what ``ca-eval --image``
    and ``ca-bench swarm --image`` draw instead.

    **In space** (``(N, 3)`` positions) the still shows two views side by side, as a 3-D GIF frame does: the top
    view (x, y) on the left and the side view (x, z) on the right, each a density panel above its inset. The side
    inset shows the vehicles of the top inset (its x range and its band of y) from the side, so that vehicles far
    apart in y do not overlap in it; its z range is centred on their median altitude.

    Args:
        positions, velocities: ``(N, 2)`` m, m/s (``(N, 3)`` in space); active: ``(N,)`` bool.
        d_min: m; path: the PNG to write (must end in ``.png``; parent folders are created).
        title: the figure's title; inset: the inset's side, m.
        d_min_z: in space, the keepout's vertical extent in the side view, m (``EnvConfig.d_min_z``; None: d_min).

    Returns:
        The path written.
    """
    positions = np.asarray(positions, dtype=float)
    velocities = np.asarray(velocities, dtype=float)
    active = np.asarray(active, dtype=bool)
    if positions.ndim != 2 or positions.shape[-1] not in (2, 3) or velocities.shape != positions.shape \
            or active.shape != positions.shape[:1]:
        raise ValueError(f"positions and velocities must be (N, 2) or (N, 3) and active (N,), got {positions.shape}, "
                         f"{velocities.shape} and {active.shape}")
    if not (np.isfinite(d_min) and d_min > 0 and np.isfinite(inset) and inset > 0):
        raise ValueError(f"d_min and inset must be finite and > 0, got {d_min!r} and {inset!r}")
    if d_min_z is not None and not (positions.shape[-1] == 3 and np.isfinite(d_min_z) and d_min_z > 0):
        raise ValueError(f"d_min_z must be finite and > 0 with (N, 3) positions, got {d_min_z!r} with "
                         f"{positions.shape}")
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(velocities))):
        raise ValueError("positions and velocities must be finite")
    path = _checked_path(path, ".png")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if positions.shape[-1] == 2:
        figure = Figure(figsize=(13, 6.2), dpi=90)
        FigureCanvasAgg(figure)
        whole, zoom = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1.15, 1]})
        _still_view(figure, whole, zoom, positions, velocities, active, d_min, inset)
    else:  # space: the top view left, the side view right (class docstring of Renderer)
        figure = Figure(figsize=(14, 12.4), dpi=90, layout="constrained")  # tight_layout overlaps the colorbars
        FigureCanvasAgg(figure)
        (top_whole, side_whole), (top_zoom, side_zoom) = figure.subplots(2, 2)
        low = _still_view(figure, top_whole, top_zoom, positions[:, :2], velocities[:, :2], active, d_min, inset)
        band = np.all((positions[:, :2] >= low - d_min) & (positions[:, :2] <= low + inset + d_min), axis=1)
        side = positions[:, [0, 2]]
        z_mid = float(np.median(positions[band, 2])) if np.any(band) else float(np.median(positions[:, 2]))
        _still_view(figure, side_whole, side_zoom, side, velocities[:, [0, 2]], active, d_min, inset, axis="z",
                    height=d_min_z, low=np.array([low[0], z_mid - 0.5 * inset]), among=band)
        title = f"{title} (top view left, side view right)" if title else "top view left, side view right"
    figure.suptitle(title, fontsize=11)
    if positions.shape[-1] == 2:
        figure.tight_layout()
    figure.savefig(path, format="png")
    return path


__all__ = [
    "AvoidSetOverlay", "Renderer", "capsule_polygon", "capsule_polygons", "overlay_of", "pair_indices",
    "pairwise_separation_series", "plot_separation", "record_episode", "save_episode_gif", "save_gif",
    "save_swarm_still",
]
