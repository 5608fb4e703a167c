"""Bearings-only target search: the team's particle-filter belief over stationary targets.

The paper's second application (``docs/paper-notes.md``; Hoffmann & Tomlin, CDC 2008,
Sec. V-C and Fig. 11): mobile sensors measure noisy bearings to a target and move to
localise it, the belief held by a particle filter (the paper's ref. [4]: Hoffmann,
Waslander & Tomlin, "Mutual Information Methods with Particle Filters for Mobile Sensor
Network Control", CDC 2006). ``EnvConfig(task="search", task_params={...})`` selects it;
the parameters are :data:`SEARCH_PARAMS` (validated like ``scenario_params``).

Model (all of it here, once):

* **Targets**: ``n_targets`` points, uniform in the square ``[-region, region]^2`` (m),
  drawn at reset from the copy's *search* generator, a stream separate from the
  scenario's: ``default_rng([seed, SEARCH_STREAM])``, so that the vehicles' starts are
  those of the goal task for the same seed. Stationary by default; with ``target_motion``
  ``q > 0`` (m/s^0.5) each target takes a random walk, ``x += q sqrt(dt) N(0, I)`` every
  step, clipped to the region, and the filter predicts with the same walk over the time
  since its last update (``q sqrt(sensing_period dt)`` per particle, clipped the same way)
  before each update: the process noise of a bootstrap filter.
* **Sensor**: every ``sensing_period`` steps each vehicle measures the bearing to each
  target, ``z = atan2(dy, dx) + noise``, noise ``N(0, bearing_noise^2)`` rad, wrapped to
  ``(-pi, pi]``, when the target is in its *footprint* (:func:`in_footprint`): within
  ``detection_range`` (m; None: any distance) and within ``field_of_view`` (rad, the full
  angle; None: all around) centred on the vehicle's *heading*, and then only with
  ``detection_probability``. A planar double integrator has no attitude, so the heading is
  the direction of its velocity, kept from the last time it moved faster than
  :data:`HEADING_SPEED` (at reset: towards the region's centre). By default a missed
  detection is ignored (no measurement, no information); with ``negative_information``
  it is information too: a particle in the footprint is ``1 - detection_probability``
  times as likely (:func:`missed_detection_log_likelihood`; with the default probability 1,
  a target that was not seen is not in the footprint). :class:`agents.InfoSeeker` plans as
  if every target were measured (it does not model the footprint).
* **Belief**: one particle filter per target, *shared by the team* (every vehicle's
  bearing updates the same belief, as if all measurements were broadcast; the paper's
  Sec. V-C: "only vehicle states and observations need be communicated"). Particles
  ``(B, T, P, 2)`` start uniform over the region with equal weights. Update: weights times
  the bearing likelihood of every measurement (:func:`bearing_log_likelihood`);
  systematic resampling (:func:`systematic_resample`) where the effective sample size
  ``1 / sum w^2`` falls below ``resample_threshold * P``, followed by a roughening jitter:
  each resampled particle moves by ``N(0, (roughening h)^2 Sigma)``, the kernel of the
  regularised particle filter (:func:`regularisation_factor`; ``Sigma`` the weighted
  covariance before resampling, ``h = P^(-1/6)``). Without it the cloud collapses onto a
  few copies of one point, since the targets do not move and there is no process noise to
  spread it. (Gordon, Salmond & Smith's 1993 rule, a jitter proportional to the cloud's
  extent times ``P^(-1/2)``, was tried first: with stationary targets it left the filter
  overconfident, errors many standard deviations.)
* **Entropy** (nats): of a Gaussian fitted to the weighted particles,
  ``H = 0.5 log((2 pi e)^2 det Sigma)`` per target (:func:`gaussian_entropy`), summed over
  the targets (their filters are independent). The Gaussian has the largest entropy for
  a given covariance, so this is an upper bound on the belief's entropy; it is what the
  reward and the localisation test use.
* **Localised**: every target's entropy at or below ``entropy_threshold`` (default -0.5
  nats: an isotropic Gaussian of 0.19 m standard deviation per axis; ``H = log(2 pi e) + 2 log s``).
  The default bearing noise, 0.3 rad (17 deg), makes the vehicles' motion matter: sensors at
  rest at the starts do not get there within 800 steps.
* **Reward** (:meth:`SwarmCore.step`): ``reward_entropy`` times the decrease of the team
  entropy in the step, the same for every vehicle (``credit="team"``), or with
  ``credit="agent"`` the decrease that vehicle's own bearings alone would have given the
  prior belief (so the credits need not sum to the team's decrease); minus the goal
  task's separation and effort penalties.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping, Sequence

import numpy as np

from ca_env.checks import D_MIN_RANGE, Flag, OneOf, Range
from ca_env.observation import BELIEF_SLOT_SIZE

#: Second word of the search generator's seed: ``default_rng([seed, SEARCH_STREAM])``.
SEARCH_STREAM = 0x5EA4C4
_LOG_2_PI_E = math.log(2.0 * math.pi * math.e)
#: Floor on det(Sigma), m^4, so that a collapsed cloud has a finite entropy (about -12.4 nats).
_DET_FLOOR = 1e-12

#: Every search parameter with its accepted values (``EnvConfig.task_params``).
SEARCH_PARAMS: dict[str, Any] = {
    "n_targets": Range(1, 16, low_open=False, high_open=False, integer=True),
    "region": Range(0.0, D_MIN_RANGE[1], low_open=True, high_open=False, unit="m"),
    "bearing_noise": Range(0.0, 0.5, low_open=True, high_open=False, unit="rad"),
    "detection_range": Range(0.0, math.inf, low_open=True, high_open=False, none="no limit", unit="m"),
    "sensing_period": Range(1, 1_000_000, low_open=False, high_open=False, integer=True),
    "n_particles": Range(16, 100_000, low_open=False, high_open=False, integer=True),
    "entropy_threshold": Range(-10.0, 30.0, low_open=False, high_open=False, unit="nats"),
    "resample_threshold": Range(0.0, 1.0, low_open=False, high_open=False),
    "roughening": Range(0.0, 10.0, low_open=False, high_open=False),
    "reward_entropy": Range(0.0, 1e6, low_open=False, high_open=False),
    "credit": OneOf(("team", "agent")),
    "field_of_view": Range(0.0, 2.0 * math.pi, low_open=True, high_open=False, none="all around", unit="rad"),
    "detection_probability": Range(0.0, 1.0, low_open=True, high_open=False),
    "negative_information": Flag(),
    "target_motion": Range(0.0, 10.0, low_open=False, high_open=False, unit="m/s^0.5"),
}
#: Speed below which a vehicle keeps its last heading (the field of view's centre), m/s.
HEADING_SPEED = 1e-3

#: Per-agent info keys of the search task (:meth:`ca_env.task.SearchTask.infos`), the team belief, the same
#: for every agent: ``search_entropy`` (float, nats), ``search_target_entropy`` ``(T,)``, ``search_mean``
#: ``(T, 2)`` m, ``search_cov`` ``(T, 2, 2)`` m^2, ``search_localised`` (bool),
#: ``search_localisation_error`` (float, m) and ``search_bearings`` ``(N, T)`` rad (each vehicle's
#: bearing to each target this step, NaN where it took none).
SEARCH_INFO_KEYS = ("search_entropy", "search_target_entropy", "search_mean", "search_cov", "search_localised",
                    "search_localisation_error", "search_bearings")


def search_fields(report: dict[str, Any]) -> dict[str, Any]:
    """The :data:`SEARCH_INFO_KEYS` values from a belief report (:meth:`SearchBelief.info`)."""
    return {f"search_{key}": report[key] for key in
            ("entropy", "target_entropy", "mean", "cov", "localised", "localisation_error", "bearings")}


@dataclass(frozen=True)
class SearchParams:
    """The search task's parameters (module docstring); ``ValueError`` naming a bad one.

    Attributes:
        n_targets: number of targets T.
        region: half-width of the square search region centred on the origin, m.
        bearing_noise: standard deviation of a bearing, rad (at most 0.5: see
            :func:`bearing_log_likelihood`).
        detection_range: targets farther than this are not measured, m (None: no limit).
        sensing_period: steps between measurements (1: every step).
        n_particles: particles per target P.
        entropy_threshold: a target is localised once its entropy is at or below this, nats.
        resample_threshold: resample where the effective sample size < this times P.
        roughening: scale of the roughening kernel, times the regularised filter's optimal bandwidth (0: none).
        reward_entropy: reward per nat of entropy decrease.
        credit: ``"team"`` (shared reward) or ``"agent"`` (own bearings' decrease).
        field_of_view: full angle of the sensor's view, centred on the heading, rad (None: all around).
        detection_probability: chance that a target in the footprint is measured.
        negative_information: use a missed detection as information (else it is ignored).
        target_motion: the targets' random-walk intensity ``q``, m/s^0.5 (0: stationary).
    """

    n_targets: int = 1
    region: float = 25.0
    bearing_noise: float = 0.3
    detection_range: float | None = None
    sensing_period: int = 5
    n_particles: int = 2000
    entropy_threshold: float = -0.5
    resample_threshold: float = 0.5
    roughening: float = 1.0
    reward_entropy: float = 1.0
    credit: str = "team"
    field_of_view: float | None = None
    detection_probability: float = 1.0
    negative_information: bool = False
    target_motion: float = 0.0

    @property
    def limited(self) -> bool:
        """Whether a target can go unmeasured (a finite range, a field of view or missed detections)."""
        return self.detection_range is not None or self.field_of_view is not None or self.detection_probability < 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = SEARCH_PARAMS[f.name].check(f"task_params.{f.name} (task 'search')", getattr(self, f.name))
            object.__setattr__(self, f.name, value)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> "SearchParams":
        """Validated parameters from a ``task_params`` dict (unknown names raise ``ValueError``)."""
        unknown = set(params) - set(SEARCH_PARAMS)
        if unknown:
            raise ValueError(f"task_params: unknown parameter(s) {sorted(unknown, key=repr)} for task 'search'; "
                             f"accepted: {sorted(SEARCH_PARAMS)}")
        return cls(**params)


# --- the formulas ------------------------------------------------------------------------------


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """``angle`` wrapped to ``[-pi, pi)``, rad."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def bearing(sensors: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bearing from ``sensors`` to ``points`` (broadcast, ``(..., 2)`` m), rad in ``(-pi, pi]``."""
    d = np.asarray(points) - np.asarray(sensors)
    return np.arctan2(d[..., 1], d[..., 0])


def in_footprint(sensors: np.ndarray, headings: np.ndarray, points: np.ndarray, detection_range: float | None,
                 field_of_view: float | None) -> np.ndarray:
    """Whether ``points`` are in the sensors' footprint (module docstring), broadcast.

    Args:
        sensors: ``(..., 2)`` sensor positions, m.
        headings: ``(...)`` the sensors' headings, rad.
        points: ``(..., 2)`` points (targets or particles), m.
        detection_range: m, or None (no limit).
        field_of_view: full angle centred on the heading, rad, or None (all around).

    Returns:
        ``(...)`` bool: within ``detection_range`` and ``|wrap(bearing - heading)| <= field_of_view / 2``.
    """
    d = np.asarray(points, dtype=float) - np.asarray(sensors, dtype=float)
    inside = np.ones(d.shape[:-1], dtype=bool)
    if detection_range is not None:
        inside = inside & (np.hypot(d[..., 0], d[..., 1]) <= detection_range)
    if field_of_view is not None:
        off = wrap_angle(np.arctan2(d[..., 1], d[..., 0]) - headings)
        inside = inside & (np.abs(off) <= 0.5 * field_of_view)
    return inside


def missed_detection_log_likelihood(inside: np.ndarray, detection_probability: float) -> np.ndarray:
    """Log-likelihood of *no* detection of a target hypothesised at points whose footprint flags are
    ``inside``: ``log(1 - p_d)`` inside (floored at 1e-300 for ``p_d = 1``), 0 outside (never seen there)."""
    return np.where(inside, math.log(max(1.0 - detection_probability, 1e-300)), 0.0)


def _bearing_log_likelihood_kernel(cz, sz, sx, sy, px, py, noise):  # pragma: no cover - compiled
    dx, dy = px - sx, py - sy
    # (cz, sz) = (cos z, sin z) of the measured bearing z. The angle from the measured bearing to the particle's, in (-pi, pi]: atan2 of the
    # rotated offset, so no separate wrap.
    error = math.atan2(dy * cz - dx * sz, dx * cz + dy * sz)
    return -0.5 * (error / noise) ** 2


_COMPILED: dict[str, Any] = {}


def _compiled_kernel():
    """The kernel as a numpy ufunc (numba), compiled on first use and its machine code cached on disk
    where numba can write (as :mod:`shield.robust.primitives` does): numpy would spend a dozen temporaries of
    ``(B, N, T, P)`` on each evaluation, the filter's whole cost. Lazily, so that building an
    :class:`ca_env.EnvConfig` (which validates :class:`SearchParams`) does not load numba."""
    if "likelihood" not in _COMPILED:
        import numba

        signature = ["float64(float64, float64, float64, float64, float64, float64, float64)"]
        try:
            _COMPILED["likelihood"] = numba.vectorize(signature, cache=True)(_bearing_log_likelihood_kernel)
        except RuntimeError:  # no writable cache location: compile each time
            _COMPILED["likelihood"] = numba.vectorize(signature)(_bearing_log_likelihood_kernel)
    return _COMPILED["likelihood"]


def bearing_log_likelihood(measured: np.ndarray, sensors: np.ndarray, points: np.ndarray, noise: float) -> np.ndarray:
    """Log-likelihood of measured bearings given target positions, up to a constant.

    The wrapped Gaussian (issue 12; ref. [4] of the paper uses a Gaussian bearing sensor)
    kept to its nearest wrap: ``-0.5 (wrap(z - bearing(sensor, x)) / sigma)^2``. The
    neglected wraps weigh at most ``2 exp(-pi^2 / (2 sigma^2))`` of the peak, below 6e-9 for
    the accepted ``sigma <= 0.5`` rad. A compiled ufunc; the arguments broadcast.

    Args:
        measured: bearings ``z``, rad (broadcast against the others' leading axes).
        sensors: ``(..., 2)`` sensor positions, m.
        points: ``(..., 2)`` hypothesised target positions (particles), m.
        noise: ``sigma``, rad.
    """
    sensors, points = np.asarray(sensors, dtype=float), np.asarray(points, dtype=float)
    measured = np.asarray(measured, dtype=float)
    return _compiled_kernel()(np.cos(measured), np.sin(measured), sensors[..., 0], sensors[..., 1],
                              points[..., 0], points[..., 1], float(noise))


def weighted_moments(particles: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean ``(..., 2)`` and covariance ``(..., 2, 2)`` of ``(..., P, 2)`` particles with ``(..., P)`` weights summing to 1."""
    mean = np.matmul(weights[..., None, :], particles)[..., 0, :]
    centred = particles - mean[..., None, :]
    cov = np.matmul(np.swapaxes(centred, -1, -2) * weights[..., None, :], centred)  # (..., 2, P) @ (..., P, 2)
    return mean, cov


def gaussian_entropy(cov: np.ndarray) -> np.ndarray:
    """Entropy of a planar Gaussian, ``0.5 log((2 pi e)^2 det Sigma)`` nats, for ``(..., 2, 2)`` covariances.

    ``det Sigma`` is floored at 1e-12 m^4 so that a collapsed cloud stays finite.
    """
    det = cov[..., 0, 0] * cov[..., 1, 1] - cov[..., 0, 1] * cov[..., 1, 0]
    return _LOG_2_PI_E + 0.5 * np.log(np.maximum(det, _DET_FLOOR))


def regularisation_factor(cov: np.ndarray, particles: int, scale: float = 1.0) -> np.ndarray:
    """``(..., 2, 2)`` matrix ``A`` with ``A A^T = (scale h)^2 Sigma``: the regularised filter's kernel.

    The Gaussian kernel of the regularised particle filter (Musso, Oudjane & Le Gland 2001,
    "Improving regularised particle filters", in *Sequential Monte Carlo Methods in
    Practice*), with the optimal bandwidth for a Gaussian density,
    ``h = (4 / (P (d + 2)))^(1 / (d + 4)) = P^(-1/6)`` for ``d = 2``, times ``scale``.
    ``Sigma`` gets a 1e-9 m^2 ridge so that a collapsed cloud still factors.
    """
    h = scale * (4.0 / (particles * 4.0)) ** (1.0 / 6.0)
    return h * np.linalg.cholesky(cov + 1e-9 * np.eye(2))


def effective_sample_size(weights: np.ndarray) -> np.ndarray:
    """``1 / sum w^2`` over the last axis of normalised weights."""
    return 1.0 / np.sum(weights * weights, axis=-1)


def systematic_resample(weights: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Indices of a systematic resampling, every row at once.

    Row ``r`` draws ``P`` indices at the points ``(offsets[r] + k) / P``, ``k = 0..P-1``, of
    its weights' cumulative sum (Kitagawa 1996; one uniform per row).

    Args:
        weights: ``(..., P)`` normalised weights.
        offsets: ``(...)`` uniforms in ``[0, 1)``.

    Returns:
        ``(..., P)`` int indices into the last axis.
    """
    shape = weights.shape
    p = shape[-1]
    flat = weights.reshape(-1, p)
    rows = flat.shape[0]
    cumulative = np.cumsum(flat, axis=-1)
    cumulative[:, -1] = 1.0  # no index past the end from rounding
    # One searchsorted for all rows: row r's cumulative sum and points are shifted by r.
    shift = np.arange(rows)[:, None]
    points = (np.asarray(offsets, dtype=float).reshape(rows, 1) + np.arange(p)) / p
    index = np.searchsorted((cumulative + shift).ravel(), (points + shift).ravel(), side="right")
    return np.minimum(index.reshape(rows, p) - shift * p, p - 1).reshape(shape)


# --- the batched belief ------------------------------------------------------------------------


class SearchBelief:
    """Targets and the team's particle-filter belief for ``B`` copies of ``N`` vehicles.

    The state is public and read-only for callers: ``targets`` ``(B, T, 2)`` m (the truth,
    for metrics), ``particles`` ``(B, T, P, 2)`` m, ``weights`` ``(B, T, P)``, ``mean``
    ``(B, T, 2)``, ``cov`` ``(B, T, 2, 2)``, ``target_entropy`` ``(B, T)`` and ``entropy``
    ``(B,)`` nats, ``localised`` ``(B,)`` bool, and ``bearings`` ``(B, N, T)`` rad, the
    bearings measured in the last step (NaN where none was taken).

    Args:
        params: the search parameters.
        batch_size: copies B.
        n_agents: vehicles N.
        dt: control period, s (the moving targets' time step).
    """

    def __init__(self, params: SearchParams, batch_size: int, n_agents: int, dt: float = 0.05):
        self.params = params
        self.dt = float(dt)
        b, t, p = batch_size, params.n_targets, params.n_particles
        self.batch_size, self.n_agents = b, n_agents
        self.rngs = [np.random.default_rng() for _ in range(b)]
        self.targets = np.zeros((b, t, 2))
        self.particles = np.zeros((b, t, p, 2))
        self.weights = np.full((b, t, p), 1.0 / p)
        self.mean = np.zeros((b, t, 2))
        self.cov = np.zeros((b, t, 2, 2))
        self.target_entropy = np.zeros((b, t))
        self.entropy = np.zeros(b)
        self.localised = np.zeros(b, dtype=bool)
        self.bearings = np.full((b, n_agents, t), np.nan)
        self.headings = np.zeros((b, n_agents))  # rad, the centre of each field of view

    def reset(self, b: int, seed: int | None, positions: np.ndarray | None = None) -> None:
        """New targets and a uniform prior for copy ``b``; a seed re-creates its search generator.
        ``positions`` ``(N, 2)`` (the starts) set the headings towards the region's centre (+x at it)."""
        if seed is not None:
            self.rngs[b] = np.random.default_rng([int(seed), SEARCH_STREAM])
        if positions is not None:
            self.headings[b] = np.arctan2(-positions[:, 1], -positions[:, 0])
        rng, params = self.rngs[b], self.params
        r = params.region
        self.targets[b] = rng.uniform(-r, r, size=(params.n_targets, 2))
        self.particles[b] = rng.uniform(-r, r, size=(params.n_targets, params.n_particles, 2))
        self.weights[b] = 1.0 / params.n_particles
        self.bearings[b] = np.nan
        self._refresh(np.array([b]))

    def _refresh(self, index: np.ndarray) -> None:
        self.mean[index], self.cov[index] = weighted_moments(self.particles[index], self.weights[index])
        self.target_entropy[index] = gaussian_entropy(self.cov[index])
        self.entropy[index] = self.target_entropy[index].sum(axis=-1)
        self.localised[index] = (self.target_entropy[index] <= self.params.entropy_threshold).all(axis=-1)

    def sense(self, positions: np.ndarray, steps: np.ndarray, velocities: np.ndarray | None = None) -> np.ndarray:
        """Measure and update in the copies whose step count is a multiple of ``sensing_period``.

        Every copy due draws the same amount from its search generator (noise for each
        bearing, one resampling offset per target, roughening noise per particle, and with
        ``detection_probability < 1`` one uniform per bearing, last) whether or not it
        resamples or detects, so that its stream does not depend on the belief.

        Args:
            positions: ``(B, N, 2)`` the vehicles' positions after the step, m.
            steps: ``(B,)`` the copies' step counts after the step.
            velocities: ``(B, N, 2)`` their velocities, m/s: they turn the headings (None: kept).

        Returns:
            ``(B, N)`` the entropy decrease credited to each vehicle, nats (the team's on
            every vehicle with ``credit="team"``; 0 in copies not due).
        """
        params = self.params
        b, n = self.batch_size, self.n_agents
        t, p = params.n_targets, params.n_particles
        credit = np.zeros((b, n))
        self.bearings[:] = np.nan
        region = params.region
        if params.target_motion > 0.0:  # every copy's targets walk, every step (drawn before the sensing's draws)
            steps_noise = np.stack([rng.standard_normal((t, 2)) for rng in self.rngs])
            self.targets = np.clip(self.targets + params.target_motion * math.sqrt(self.dt) * steps_noise, -region, region)
        if velocities is not None and params.field_of_view is not None:
            moving = np.hypot(velocities[..., 0], velocities[..., 1]) > HEADING_SPEED
            self.headings = np.where(moving, np.arctan2(velocities[..., 1], velocities[..., 0]), self.headings)
        due = np.flatnonzero(steps % params.sensing_period == 0)
        if due.size == 0:
            return credit
        noise = np.empty((due.size, n, t))
        offsets = np.empty((due.size, t))
        jitter = np.empty((due.size, t, p, 2))
        chance = np.zeros((due.size, n, t))
        for k, c in enumerate(due.tolist()):
            rng = self.rngs[c]
            noise[k] = rng.standard_normal((n, t))
            offsets[k] = rng.uniform(size=t)
            jitter[k] = rng.standard_normal((t, p, 2))
            if params.detection_probability < 1.0:  # drawn last, so the other draws are those of p_d = 1
                chance[k] = rng.uniform(size=(n, t))
        if params.target_motion > 0.0:  # predict: the walk over the sensing period, then update
            spread = params.target_motion * math.sqrt(params.sensing_period * self.dt)
            walk = np.stack([self.rngs[c].standard_normal((t, p, 2)) for c in due.tolist()])
            self.particles[due] = np.clip(self.particles[due] + spread * walk, -region, region)
        sensors = positions[due]  # (D, N, 2)
        targets = self.targets[due]  # (D, T, 2)
        measured = wrap_angle(bearing(sensors[:, :, None, :], targets[:, None, :, :]) + params.bearing_noise * noise)
        headings = self.headings[due]  # (D, N)
        if params.limited:
            seen = in_footprint(sensors[:, :, None], headings[:, :, None], targets[:, None], params.detection_range,
                                params.field_of_view) & (chance < params.detection_probability)
        else:
            seen = np.ones(measured.shape, dtype=bool)
        self.bearings[due] = np.where(seen, measured, np.nan)
        particles, prior = self.particles[due], self.weights[due]  # (D, T, P, 2), (D, T, P)
        # (D, N, T, P): each vehicle's bearing of each target, for every particle.
        log_likelihood = bearing_log_likelihood(measured[..., None], sensors[:, :, None, None, :], particles[:, None],
                                                params.bearing_noise)
        if params.limited:
            if params.negative_information:  # not seen: the target is less likely where it would have been seen
                missed = missed_detection_log_likelihood(
                    in_footprint(sensors[:, :, None, None], headings[:, :, None, None], particles[:, None],
                                 params.detection_range, params.field_of_view), params.detection_probability)
            else:  # not seen: no measurement, no information
                missed = 0.0
            log_likelihood = np.where(seen[..., None], log_likelihood, missed)
        prior_entropy = self.target_entropy[due]
        if params.credit == "agent":
            own = _normalised(_log(prior)[:, None] + log_likelihood)
            own_entropy = gaussian_entropy(weighted_moments(particles[:, None], own)[1])  # (D, N, T)
            credit[due] = (prior_entropy[:, None] - own_entropy).sum(axis=-1)
        weights = _normalised(_log(prior) + log_likelihood.sum(axis=1))
        resample = effective_sample_size(weights) < params.resample_threshold * p  # (D, T)
        if resample.any():
            drawn = np.take_along_axis(particles, systematic_resample(weights, offsets)[..., None], axis=-2)
            factor = regularisation_factor(weighted_moments(particles, weights)[1], p, params.roughening)
            drawn = drawn + np.matmul(jitter, np.swapaxes(factor, -1, -2))  # each row: factor @ jitter
            particles = np.where(resample[..., None, None], drawn, particles)
            weights = np.where(resample[..., None], 1.0 / p, weights)
        self.particles[due], self.weights[due] = particles, weights
        self._refresh(due)
        if params.credit == "team":
            credit[due] = (prior_entropy.sum(axis=-1) - self.entropy[due])[:, None]
        return credit

    def localisation_error(self) -> np.ndarray:
        """``(B,)`` mean over targets of the distance from the belief mean to the target, m."""
        return np.linalg.norm(self.mean - self.targets, axis=-1).mean(axis=-1)

    def belief_sample(self, count: int, index: Sequence[int] | None = None) -> np.ndarray:
        """``(B', T, count, 2)`` equally weighted particles: a deterministic systematic resample (offset 0.5).

        The public accessor for controllers that plan on the belief (``agents.InfoSeeker``).
        """
        weights = self.weights if index is None else self.weights[index]
        particles = self.particles if index is None else self.particles[index]
        stride = max(1, particles.shape[-2] // count)
        chosen = systematic_resample(weights, np.full(weights.shape[:-1], 0.5))[..., ::stride][..., :count]
        return np.take_along_axis(particles, chosen[..., None], axis=-2)

    def summary(self, positions: np.ndarray, index: np.ndarray | None = None) -> np.ndarray:
        """``(B', N, T, 6)`` belief relative to each vehicle, unscaled: mean minus position (m),
        standard deviations (m), correlation, localised flag (layout: :mod:`ca_env.observation`)."""
        mean, cov, entropy = (self.mean, self.cov, self.target_entropy) if index is None else (
            self.mean[index], self.cov[index], self.target_entropy[index])
        std = np.sqrt(np.maximum(np.stack([cov[..., 0, 0], cov[..., 1, 1]], axis=-1), 0.0))  # (B', T, 2)
        correlation = cov[..., 0, 1] / np.maximum(std[..., 0] * std[..., 1], 1e-12)
        out = np.empty(positions.shape[:2] + (mean.shape[1], BELIEF_SLOT_SIZE))
        out[..., 0:2] = mean[:, None] - positions[:, :, None]
        out[..., 2:4] = std[:, None]
        out[..., 4] = np.clip(correlation, -1.0, 1.0)[:, None]
        out[..., 5] = (entropy <= self.params.entropy_threshold)[:, None]
        return out

    def info(self, b: int, particles: bool = False) -> dict[str, Any]:
        """Copy ``b``'s belief (the ``search_*`` infos, :func:`search_fields`): ``entropy``
        (team, nats), ``target_entropy`` ``(T,)``, ``mean`` ``(T, 2)``, ``cov`` ``(T, 2, 2)``, ``localised``,
        ``localisation_error`` (m), ``bearings`` ``(N, T)``; with ``particles`` also ``particles``
        ``(T, P, 2)`` and ``weights``."""
        report = {
            "entropy": float(self.entropy[b]), "target_entropy": self.target_entropy[b].copy(),
            "mean": self.mean[b].copy(), "cov": self.cov[b].copy(), "localised": bool(self.localised[b]),
            "localisation_error": float(np.linalg.norm(self.mean[b] - self.targets[b], axis=-1).mean()),
            "bearings": self.bearings[b].copy(),
        }
        if particles:
            report["particles"] = self.particles[b].copy()
            report["weights"] = self.weights[b].copy()
        return report


def _log(weights: np.ndarray) -> np.ndarray:
    """``log`` of weights, a weight that underflowed to 0 read as 1e-300 (so no -inf, no warning)."""
    return np.log(np.maximum(weights, 1e-300))


def _normalised(log_weights: np.ndarray) -> np.ndarray:
    """Weights from log-weights along the last axis, normalised (max subtracted first for range)."""
    w = np.exp(log_weights - log_weights.max(axis=-1, keepdims=True))
    return w / w.sum(axis=-1, keepdims=True)
