"""The search task's nominal controller: mutual-information seeking on the particle belief.

In the spirit of the paper's ref. [4] (Hoffmann, Waslander & Tomlin, "Mutual Information
Methods with Particle Filters for Mobile Sensor Network Control", CDC 2006), used by the
paper in Sec. V-C (Fig. 11; ``docs/paper-notes.md``): every vehicle picks, from a small
candidate set, the motion whose next bearing measurement is expected to tell the team the
most about the targets, given the particle belief, with the *pairwise-node approximation*
for the other vehicles' measurements:

    I(X; Z_i, Z_others) ~ I(X; Z_i) - sum_j I(Z_i; Z_j)

(the single-node information of its own measurement, less its redundancy with each other
vehicle's). Adapted here, and said so:

* **Candidates** are velocity set-points (hover, or 8 headings at ``speed``), tracked by
  ``a = damping (v_c - v)`` saturated at ``a_max``, so speeds stay bounded; the measurement
  is predicted at ``p + v_c * horizon``, the others' at their constant-velocity positions
  ``p_j + v_j * horizon``, read from the observation's neighbour slots (so with ``K < N - 1``
  only the K nearest are discounted).
* **Information** of a predicted measurement: the bearing given the belief is a Gaussian
  mixture (one component per particle of an equally weighted systematic resample of the
  belief, the bearing noise's variance), and ``I(X; Z) = H(Z) - H(Z | X)`` is estimated by
  the pairwise-distance lower bound of Kolchinsky & Tracey (2017, "Estimating mixture
  entropy with pairwise distances", Entropy 19, 361) with the Bhattacharyya distance,
  which for components of one variance is
  ``I(X; Z) ~ -mean_m log mean_m' exp(-(mu_m - mu_m')^2 / (8 sigma^2))`` (0 when every
  particle gives the same bearing). Ref. [4] integrates over a discretised measurement
  instead; this estimate needs no grid and is vectorised over particle pairs. Given X, the
  vehicles' measurements are independent, so the redundancy of two is
  ``I(Z_i; Z_j) = I(X; Z_i) + I(X; Z_j) - I(X; Z_i, Z_j)``, the joint's kernel the product
  of the two 1-D ones. The targets' filters are independent: information sums over targets.
* The sensor's footprint (a finite ``detection_range``, a ``field_of_view``, a
  ``detection_probability`` below 1) is not modelled: every particle is taken as measured.

It reads the observation (own position and velocity, neighbour slots) and the belief
through a public accessor, ``SwarmCore.search.belief_sample`` (:meth:`InfoSeeker.bind`).
"""

from __future__ import annotations

import numpy as np

from ca_env.config import EnvConfig
from ca_env.dynamics import project_to_disk
from ca_env.observation import OWN_POSITION, OWN_VELOCITY, SLOT_MASK, SLOT_POSITION, SLOT_VELOCITY, neighbor_slots
from agents.base import ArrayPolicy
from ca_env.search import bearing, wrap_angle


def mixture_information(kernel: np.ndarray) -> np.ndarray:
    """The pairwise-distance estimate ``-mean_m log mean_m' kernel[m, m']`` over the last two axes, nats."""
    return -np.mean(np.log(np.mean(kernel, axis=-1)), axis=-1)


def bearing_kernel(means: np.ndarray, noise: float) -> np.ndarray:
    """``(..., M) -> (..., M, M)``: ``exp(-wrap(mu_m - mu_m')^2 / (8 sigma^2))``, the Bhattacharyya
    coefficients of two bearing components of standard deviation ``noise`` (rad)."""
    difference = wrap_angle(means[..., :, None] - means[..., None, :])
    return np.exp(-0.125 * (difference / noise) ** 2)


class InfoSeeker(ArrayPolicy):
    """Mutual-information seeking over a candidate set (module docstring).

    Args:
        config: a search-task configuration (``task="search"``).
        speed: cruise speed of the 8 heading candidates, m/s.
        horizon: look-ahead to the predicted measurement, s.
        damping: 1/s, velocity-error gain of the set-point tracker.
        samples: particles per target the information is computed on (M).
        pairwise: discount the redundancy with the other vehicles' measurements.

    Raises:
        ValueError: the configuration's task is not ``"search"``.
    """

    def __init__(self, config: EnvConfig, speed: float = 2.0, horizon: float = 1.0, damping: float = 1.2,
                 samples: int = 64, pairwise: bool = True):
        if config.search is None:
            raise ValueError(f"InfoSeeker needs a search-task config (task='search'), got task={config.task!r}")
        self.noise = config.search.bearing_noise
        self.n_targets = config.n_targets
        self.position_scale = config.position_scale
        self.velocity_scale = config.velocity_scale
        self.a_max = config.a_max if isinstance(config.a_max, float) else np.asarray(config.a_max)[:, None]
        self.speed, self.horizon, self.damping = speed, horizon, damping
        self.samples, self.pairwise = samples, pairwise
        headings = 2.0 * np.pi * np.arange(8) / 8
        #: ``(C, 2)`` velocity set-points, m/s: hover first, then 8 headings.
        self.candidates = np.concatenate([np.zeros((1, 2)), speed * np.stack([np.cos(headings), np.sin(headings)], -1)])
        self.source = None

    def bind(self, simulation) -> "InfoSeeker":
        """Read the belief from ``simulation``: a :class:`ca_env.SwarmCore` (its public ``search``) or an
        env with a public ``core`` (:class:`ca_env.SwarmEnv`)."""
        core = getattr(simulation, "core", simulation)
        if getattr(core, "search", None) is None:
            raise ValueError("InfoSeeker.bind needs a simulation of the search task (its .search belief)")
        self.source = core.search
        return self

    def information(self, observations: np.ndarray) -> np.ndarray:
        """``(B, N, C)`` the approximate information of each candidate, nats (observations ``(B, N, D)``)."""
        if self.source is None:
            raise RuntimeError("InfoSeeker has no belief to read: call bind(core or env) first")
        particles = self.source.belief_sample(self.samples)  # (B, T, M, 2)
        if particles.shape[0] != observations.shape[0]:
            raise ValueError(f"observations cover {observations.shape[0]} copies, the bound belief {particles.shape[0]}")
        position = observations[..., OWN_POSITION] * self.position_scale
        velocity = observations[..., OWN_VELOCITY] * self.velocity_scale
        # own predicted sensor positions (B, N, C, 2) and their bearings to every particle (B, N, C, T, M)
        own = position[:, :, None] + self.candidates * self.horizon
        own_means = bearing(own[:, :, :, None, None], particles[:, None, None])
        own_kernel = bearing_kernel(own_means, self.noise)
        own_information = mixture_information(own_kernel)  # (B, N, C, T)
        value = own_information.sum(axis=-1)
        if self.pairwise:
            slots = neighbor_slots(observations, self.n_targets)  # (B, N, K, 5)
            if slots.shape[-2] > 0:
                others = (position[:, :, None] + slots[..., SLOT_POSITION] * self.position_scale
                          + (velocity[:, :, None] + slots[..., SLOT_VELOCITY] * self.velocity_scale) * self.horizon)
                other_kernel = bearing_kernel(bearing(others[:, :, :, None, None], particles[:, None, None]), self.noise)
                other_information = mixture_information(other_kernel)  # (B, N, K, T)
                joint = mixture_information(own_kernel[:, :, :, None] * other_kernel[:, :, None])  # (B, N, C, K, T)
                redundancy = own_information[:, :, :, None] + other_information[:, :, None] - joint
                value = value - np.einsum("bnckt,bnk->bnc", redundancy, slots[..., SLOT_MASK])
        return value

    def act_array(self, observations: np.ndarray) -> np.ndarray:
        """``(B, N, D)`` (or ``(N, D)`` for one copy) observations -> actions in the unit disk."""
        single = observations.ndim == 2
        batch = np.asarray(observations, dtype=float)[None] if single else np.asarray(observations, dtype=float)
        choice = np.argmax(self.information(batch), axis=-1)  # (B, N)
        set_point = self.candidates[choice]
        velocity = batch[..., OWN_VELOCITY] * self.velocity_scale
        actions = project_to_disk(self.damping * (set_point - velocity) / self.a_max, 1.0)
        return actions[0] if single else actions
