"""What each vehicle knows of the others: state broadcasts with a period, latency, loss and noise.

The paper's quadrotors broadcast their states over a radio at 10 Hz (Sec. VI). This module
models that link for a batch of ``B`` swarms of ``N`` vehicles, vectorized over
``(B, N, N)`` receiver x sender (entry ``[b, i, j]``: what vehicle i holds of vehicle j):

* **Broadcast.** Vehicle j sends its state at the times ``phase_j + k P``
  (``P = EnvConfig.broadcast_period``, ``phase_j`` uniform in ``[0, P)`` drawn at reset);
  the simulation is sampled every ``dt``, so a message carries the state of the first
  sample at or after its broadcast time, stamped with that sample's time. ``P = 0`` (or
  ``P <= dt``): at every sample.
* **Noise.** The broadcast position and velocity carry errors drawn uniformly in the
  disks (balls, with ``EnvConfig.dim = 3``: every vector here is ``(..., D)``, and every disk
  below a D-ball) of radius ``position_noise`` (m) and ``velocity_noise`` (m/s), once per message
  (every receiver of one message gets the same error): bounded, so that a guarantee can
  be stated (docs/robust-law.md, "Received views").
* **Latency.** A message reaches its receivers ``ceil(latency / dt)`` samples after it
  was sent (the first sample at or after ``send time + latency``).
* **Loss.** Each receiver misses each message with probability ``packet_loss``,
  independently (below 1: :class:`ca_env.EnvConfig` refuses 1, where no message would ever arrive).
* **Start.** At reset every vehicle holds one message from every other: the start state
  with its noise, age 0 (the vehicles exchanged states before the episode).

Each receiver keeps the last delivered message from each sender; the message's *age* is
the time since the state it carries was sampled, which the receiver knows from the stamp.
A vehicle's own state is exact.

* **Set filter (``EnvConfig.view_filter``, off by default).** Each message puts the sender's
  state now in a set (:func:`message_sets`): position within ``r_p = e_p + e_v tau + a tau^2 / 2``
  of ``p + v tau``, velocity within ``r_v = e_v + a tau`` of ``v`` (``a`` the sender's ``a_max``).
  Errors are drawn afresh for every message, so the centre of that set jumps by up to ``2 e_p``
  from one message to the next, although the vehicle barely moved. With the filter on, every
  receiver keeps, for every sender, one position disk and one velocity disk that hold the
  sender's true state: at each sample it propagates the previous ones over the step
  (:func:`propagate_sets`: any ``|a| <= a_max``) and replaces each by the smallest disk that
  holds its intersection with the set of the message held (:func:`intersect_disks`). Every
  set intersected holds the true state, so the result does (the filter is exact set
  membership, no statistics), and it lies inside the propagated previous set: what a
  receiver believes at the next sample is within what a one-step worst case of the sender
  from its present belief allows, as with exact states. The view then carries the disks'
  centres at age 0 and their radii per pair (:class:`ReceivedView`'s ``position_noise``,
  ``velocity_noise`` as ``(B, N, N)`` arrays). With intent on as well, a step whose input the
  receiver holds (the message stamped at the step's start, with its input) is propagated with
  that input (the disks move with it and grow by the velocity disk alone), so that the velocity
  disk no longer grows by ``a_max dt`` per step and successive messages shrink both disks.

* **Intent (``EnvConfig.message_intent``, off by default).** A vehicle decides its input at a
  sample and then broadcasts; with this option the message also carries that input ``u``, the
  one the sender applies over the control period from the message's stamp (it keeps to it by
  construction: the simulation attaches the input the core applied). A message delivered no
  earlier than one period after its stamp (latency > 0) then tells the sender's state one period
  later up to the errors alone: the receiver advances it (:func:`advance_by_intent`,
  ``p + v dt + u dt^2 / 2``, ``v + u dt``, position error ``e_p + e_v dt``, velocity error ``e_v``)
  and counts the age from there, so that only the rest of the age carries ``a_max``: the set's
  radii lose ``a_max dt`` (velocity) and ``a_max (tau^2 - (tau - dt)^2) / 2`` (position) against
  :func:`message_sets` of the bare message. A message delivered at its stamp (no latency) is
  used before its input is known and stays bare. Inputs beyond the first period are not
  announced (a commitment over several periods would bind the sender's law: not modelled).

All randomness (phases, noise, loss) comes from one
generator per copy, seeded from the reset seed on a stream separate from the scenario's,
so turning these conditions on does not change the starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ca_env.config import CONDITION_FIELDS

#: The spawn key of the communication stream of a reset seed (the scenario uses the seed itself).
COMMS_STREAM = (11,)

#: Bytes per receiver-sender pair at the peak of a step of a core with these conditions on: the
#: held messages and their stamps (40), the dense distances (8) and a step's deliveries and view.
#: Measured as the peak resident memory of ``ca-eval --scenario random --shield none --seeds 1
#: --max-steps 20`` with the starmac conditions at N = 2,000 and 3,000 (0.65 and 1.16 GB: 103 bytes
#: per added pair); :class:`ca_env.core.SwarmCore` refuses a swarm whose tables cannot fit
#: (:func:`ca_env.config.check_pair_memory`).
LINK_BYTES_PER_PAIR = 100


@dataclass(frozen=True)
class ReceivedView:
    """What every vehicle believes about every vehicle, ``B`` copies of ``N`` receivers x ``N`` senders.

    Attributes:
        positions: ``(B, N, N, 2)`` m, ``[b, i, j]`` the position in the last message vehicle i
            received from j (the state at its stamp, not extrapolated; with intent, one period after its
            stamp where its input is known; with the set filter, the centre of i's disk of j now);
            ``[b, i, i]`` exact.
        velocities: ``(B, N, N, 2)`` m/s, likewise.
        ages: ``(B, N, N)`` s, time since the state of that message was sampled (0 on the diagonal; with intent
            counted from one period after the stamp where the input is known; 0 with the set filter).
        position_noise: m, bound on a message's position error; with the set filter
            (``EnvConfig.view_filter``) a ``(B, N, N)`` array, the radius of each receiver's
            position disk of each sender around ``positions`` (then the state now, age 0).
        velocity_noise: m/s, likewise for the velocity.
    """

    positions: np.ndarray
    velocities: np.ndarray
    ages: np.ndarray
    position_noise: float
    velocity_noise: float

    def receiver(self, b: int, i: int) -> "ReceivedView":
        """The view of vehicle ``i`` of copy ``b`` alone: arrays ``(N, 2)`` and ``(N,)``."""
        pick = lambda bound: bound if np.ndim(bound) == 0 else bound[b, i]  # noqa: E731
        return ReceivedView(self.positions[b, i], self.velocities[b, i], self.ages[b, i], pick(self.position_noise),
                            pick(self.velocity_noise))


def perfect_view(positions: np.ndarray, velocities: np.ndarray) -> ReceivedView:
    """The view with perfect information: every receiver holds every exact state, age 0.

    Args:
        positions, velocities: ``(B, N, 2)`` m, m/s.
    """
    b, n, dim = positions.shape
    return ReceivedView(np.broadcast_to(positions[:, None], (b, n, n, dim)),
                        np.broadcast_to(velocities[:, None], (b, n, n, dim)), np.zeros((b, n, n)), 0.0, 0.0)


def uniform_disk(rng: np.random.Generator, radius: float, shape: tuple[int, ...]) -> np.ndarray:
    """``shape + (2,)`` points uniform in the disk of ``radius`` (polar sampling with ``r = R sqrt(u)``)."""
    u = rng.random(shape + (2,))
    r = radius * np.sqrt(u[..., 0])
    angle = 2.0 * np.pi * u[..., 1]
    return np.stack([r * np.cos(angle), r * np.sin(angle)], axis=-1)


def uniform_ball(rng: np.random.Generator, radius: float, shape: tuple[int, ...], dim: int = 2) -> np.ndarray:
    """``shape + (dim,)`` points uniform in the ``dim``-ball of ``radius``: :func:`uniform_disk` in the plane; in
    space ``r = R u^(1/3)``, ``z = 1 - 2 u'`` and an azimuth ``2 pi u''`` (uniform on the sphere, then in volume)."""
    if dim == 2:
        return uniform_disk(rng, radius, shape)
    u = rng.random(shape + (3,))
    r = radius * np.cbrt(u[..., 0])
    z = 1.0 - 2.0 * u[..., 1]
    rho = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    angle = 2.0 * np.pi * u[..., 2]
    return np.stack([r * rho * np.cos(angle), r * rho * np.sin(angle), r * z], axis=-1)


def message_sets(positions, velocities, ages, *, position_noise, velocity_noise, a_max):
    """The sets a message of age ``tau`` puts the sender's state in now (module docstring).

    A message states ``(p, v)`` within ``e_p``, ``e_v`` of the true state at its stamp; since then the
    sender applied some ``|a| <= a_max``, so now its position lies within
    ``r_p = e_p + e_v tau + a_max tau^2 / 2`` of ``p + v tau`` and its velocity within ``r_v = e_v + a_max tau`` of ``v``.

    Args:
        positions, velocities: ``(..., 2)`` the messages, m, m/s.
        ages: ``(...)`` s.
        position_noise, velocity_noise: ``e_p`` m, ``e_v`` m/s (scalars or broadcasting to ``ages``).
        a_max: the senders' bounds, m/s^2 (scalar or broadcasting to ``ages``).

    Returns:
        ``(centres (..., 2), velocities (..., 2), r_p (...), r_v (...))``.
    """
    ages = np.asarray(ages, dtype=float)
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), ages.shape)
    centres = np.asarray(positions, dtype=float) + np.asarray(velocities, dtype=float) * ages[..., None]
    r_p = position_noise + velocity_noise * ages + 0.5 * a_max * ages * ages
    r_v = velocity_noise + a_max * ages
    return centres, np.asarray(velocities, dtype=float), r_p, r_v


def advance_by_intent(positions, velocities, intents, dt):
    """A message's state one control period after its stamp under the input it announced (module docstring,
    "Intent"): ``(p + v dt + u dt^2 / 2, v + u dt)``; the state's errors grow to ``e_p + e_v dt`` and ``e_v``.

    Args:
        positions, velocities, intents: ``(..., 2)`` m, m/s, m/s^2; dt: s.
    """
    return positions + velocities * dt + intents * (0.5 * dt * dt), velocities + intents * dt


def propagate_sets(centres, r_p, velocities, r_v, a_max, dt):
    """Position and velocity disks one step ``dt`` later, for any acceleration ``|a| <= a_max`` during it.

    ``p' = p + v dt + e`` with ``|e| <= a_max dt^2 / 2`` and ``|v - w| <= r_v``, so ``|p' - (c + w dt)| <=
    r_p + r_v dt + a_max dt^2 / 2``; ``|v' - w| <= r_v + a_max dt``.

    Args:
        centres, velocities: ``(..., 2)`` m, m/s; r_p, r_v: ``(...)`` m, m/s; a_max: m/s^2 broadcasting to ``r_p``; dt: s.

    Returns:
        ``(centres, r_p, velocities, r_v)`` after the step.
    """
    return centres + velocities * dt, r_p + r_v * dt + 0.5 * a_max * dt * dt, velocities, r_v + a_max * dt


def intersect_disks(c1, r1, c2, r2):
    """The smallest disk that holds the intersection of disks ``(c1, r1)`` and ``(c2, r2)``.

    With ``d = |c2 - c1|``: one disk inside the other gives the inner one; otherwise the lens's chord lies at
    ``x = (d^2 + r1^2 - r2^2) / (2 d)`` from ``c1``, with half-length ``h = sqrt(r1^2 - x^2)``. When the chord's
    foot lies between the centres (``0 < x < d``) both caps are minor (height at most ``h``), so the disk of
    radius ``h`` about the chord's midpoint holds the lens; otherwise the lens holds a diameter of the disk on
    the far side of its chord, which is then the smallest. The lens's radius carries an allowance for rounding
    (about ``1e-8`` of the radii). Disks that do not meet (which sets holding one true
    state cannot do, bar rounding) give the second disk (the newer information).

    Args:
        c1, c2: ``(..., 2)``; r1, r2: ``(...)`` >= 0.

    Returns:
        ``(centre (..., 2), radius (...))``.
    """
    offset = c2 - c1
    d = np.sqrt(np.add.reduce(offset * offset, axis=-1))
    safe = np.where(d > 0.0, d, 1.0)
    x = (d * d + r1 * r1 - r2 * r2) / (2.0 * safe)
    # (r1 - x)(r1 + x) is r1^2 - x^2 with less cancellation; the square root still turns a rounding error e of
    # it into up to sqrt(e) ~ 1e-8 r1, so the lens's radius carries that allowance (and one for the centre's
    # rounding): a set collapsed onto its true state by repeated intersections must still hold it.
    h = np.sqrt(np.maximum((r1 - x) * (r1 + x), 0.0))
    lens_centre = c1 + offset * (x / safe)[..., None]
    scale = np.sqrt(np.add.reduce(c1 * c1, axis=-1))
    h = h + 1e-8 * (r1 + r2 + d) + 1e-12 * (1.0 + scale)
    inner_first = d + r1 <= r2  # disk 1 inside disk 2
    inner_second = d + r2 <= r1
    apart = d >= r1 + r2
    radius = np.where(x <= 0.0, r1, np.where(x >= d, r2, h))
    centre = np.where((x <= 0.0)[..., None], c1, np.where((x >= d)[..., None], c2, lens_centre))
    radius = np.where(inner_first, r1, np.where(inner_second | apart, r2, radius))
    centre = np.where(inner_first[..., None], c1, np.where((inner_second | apart)[..., None], c2, centre))
    return centre, radius


def broadcasts(steps: np.ndarray, phase: np.ndarray, period: float, dt: float) -> np.ndarray:
    """``(B, N)`` bool: whether vehicle j sends at sample ``steps[b]`` (a broadcast time in ``((s-1) dt, s dt]``).

    Args:
        steps: ``(B,)`` sample index ``s >= 1`` of each copy.
        phase: ``(B, N)`` s, in ``[0, period)``.
        period: s (``<= dt``: every sample).
        dt: s.
    """
    if period <= dt:
        return np.ones(phase.shape, dtype=bool)
    now = steps[:, None] * dt - phase
    # A small tolerance so that a broadcast time on a sample counts at that sample.
    tol = 1e-9 * dt
    return np.floor((now + tol) / period) > np.floor((now - dt + tol) / period)


class Comms:
    """The broadcast link of ``B`` swarms (module docstring); :class:`ca_env.core.SwarmCore` owns one.

    Args:
        config: the :class:`ca_env.EnvConfig` (its condition fields).
        batch_size: ``B``.
    """

    def __init__(self, config, batch_size: int):
        n = config.n_agents
        dim = self.dim = config.dim  # D: every state vector below is (..., D)
        self.config = config
        self.delay = int(math.ceil(config.latency / config.dt - 1e-9)) if config.latency > 0 else 0
        self.rngs = [np.random.default_rng() for _ in range(batch_size)]
        self.phase = np.zeros((batch_size, n))
        slots = self.delay + 1  # messages in flight, by the sample they were sent at
        self.sent_positions = np.zeros((slots, batch_size, n, dim))
        self.sent_velocities = np.zeros((slots, batch_size, n, dim))
        self.sent = np.zeros((slots, batch_size, n), dtype=bool)
        self.positions = np.zeros((batch_size, n, n, dim))
        self.velocities = np.zeros((batch_size, n, n, dim))
        self.stamps = np.zeros((batch_size, n, n), dtype=np.int64)
        # Intent (module docstring): the input each message announces, and whether it is known.
        self.intent = config.message_intent
        if self.intent:
            self.sent_intents = np.zeros((slots, batch_size, n, dim))
            self.sent_known = np.zeros((slots, batch_size, n), dtype=bool)
            self.intents = np.zeros((batch_size, n, n, dim))
            self.known = np.zeros((batch_size, n, n), dtype=bool)
        # The set filter's disks (module docstring), [b, i, j]: receiver i's sets of sender j now.
        self.filtered = config.view_filter
        if self.filtered:
            self.a_max = np.broadcast_to(config.a_max_array, (n,))[None, None, :]
            self.set_centres = np.zeros((batch_size, n, n, dim))
            self.set_velocities = np.zeros((batch_size, n, n, dim))
            self.set_r_p = np.zeros((batch_size, n, n))
            self.set_r_v = np.zeros((batch_size, n, n))

    def _noisy(self, rng: np.random.Generator, positions: np.ndarray, velocities: np.ndarray):
        """One copy's broadcast states ``(N, D)`` with their errors (uniform in the D-ball)."""
        n = positions.shape[0]
        return (positions + uniform_ball(rng, self.config.position_noise, (n,), self.dim),
                velocities + uniform_ball(rng, self.config.velocity_noise, (n,), self.dim))

    def reset(self, indices, seeds, positions: np.ndarray, velocities: np.ndarray) -> None:
        """New episodes in copies ``indices`` (``seeds`` as :meth:`SwarmCore.reset` got them), from their starts.

        Args:
            indices: copies reset.
            seeds: one seed per index (None keeps drawing from the copy's generator), or None.
            positions, velocities: ``(B, N, 2)`` the core's state after the reset.
        """
        config = self.config
        n = config.n_agents
        for position, b in enumerate(indices):
            if seeds is not None and seeds[position] is not None:
                self.rngs[b] = np.random.default_rng(np.random.SeedSequence(seeds[position], spawn_key=COMMS_STREAM))
            rng = self.rngs[b]
            self.phase[b] = rng.uniform(0.0, config.broadcast_period, n) if config.broadcast_period > 0 else 0.0
            p, v = self._noisy(rng, positions[b], velocities[b])
            self.positions[b] = p[None]
            self.velocities[b] = v[None]
            self.stamps[b] = 0
            self.sent[:, b] = False
            if self.intent:  # the start exchange announced no input
                self.sent_known[:, b] = False
                self.known[b] = False
            if self.filtered:  # the start message's sets (age 0)
                self.set_centres[b] = p[None]
                self.set_velocities[b] = v[None]
                self.set_r_p[b] = config.position_noise
                self.set_r_v[b] = config.velocity_noise

    def after_step(self, positions: np.ndarray, velocities: np.ndarray, steps: np.ndarray,
                   applied: np.ndarray | None = None) -> None:
        """Broadcast and deliver at the new sample ``steps`` ``(B,)`` of the states ``(B, N, 2)``.

        Args:
            applied: ``(B, N, 2)`` m/s^2, the inputs applied over the step just flown: with intent (module
                docstring) the messages sent at the previous sample announce them (None: none announced).
        """
        config = self.config
        b, n, _ = positions.shape
        rows = np.arange(b)
        if self.intent:
            previous = (steps - 1) % (self.delay + 1)
            if applied is not None:
                self.sent_intents[previous, rows] = applied
            self.sent_known[previous, rows] = applied is not None
        sending = broadcasts(steps, self.phase, config.broadcast_period, config.dt)
        noisy = [self._noisy(rng, positions[k], velocities[k]) for k, rng in enumerate(self.rngs)]
        slot = steps % (self.delay + 1)
        self.sent_positions[slot, rows] = np.stack([p for p, _ in noisy])
        self.sent_velocities[slot, rows] = np.stack([v for _, v in noisy])
        self.sent[slot, rows] = sending
        if self.intent:  # announced once the input is applied (the next call's `applied`)
            self.sent_known[slot, rows] = False
        # The messages sent `delay` samples ago arrive now (those of the start are already held).
        due = (steps - self.delay) % (self.delay + 1)
        arriving = self.sent[due, rows] & (steps - self.delay >= 1)[:, None]  # (B, N) by sender
        delivered = np.broadcast_to(arriving[:, None, :], (b, n, n))
        if config.packet_loss > 0:
            lost = np.stack([rng.random((n, n)) for rng in self.rngs]) < config.packet_loss
            delivered = delivered & ~lost
        delivered = delivered & ~np.eye(n, dtype=bool)
        where = np.nonzero(delivered)
        sender = where[2]
        self.positions[where] = self.sent_positions[due[where[0]], where[0], sender]
        self.velocities[where] = self.sent_velocities[due[where[0]], where[0], sender]
        self.stamps[where] = (steps - self.delay)[where[0]]
        if self.intent:
            self.intents[where] = self.sent_intents[due[where[0]], where[0], sender]
            self.known[where] = self.sent_known[due[where[0]], where[0], sender]
        if self.filtered:
            self._filter(steps)

    def _filter(self, steps: np.ndarray) -> None:
        """One sample of the set filter (module docstring): propagate every disk over the step, then intersect
        it with the set of the message held now."""
        config = self.config
        dt = config.dt
        centres, r_p, velocities, r_v = propagate_sets(self.set_centres, self.set_r_p, self.set_velocities,
                                                       self.set_r_v, self.a_max, dt)
        if self.intent:
            # The step just flown is known where the message stamped at its start is held with its input: the
            # disks move with that input and grow by the velocity disk alone (no a_max).
            known = self.known & (self.stamps == (steps - 1)[:, None, None])
            if known.any():
                ahead, ahead_v = advance_by_intent(self.set_centres, self.set_velocities, self.intents, dt)
                centres = np.where(known[..., None], ahead, centres)
                velocities = np.where(known[..., None], ahead_v, velocities)
                r_p = np.where(known, self.set_r_p + self.set_r_v * dt, r_p)
                r_v = np.where(known, self.set_r_v, r_v)
        ages = (steps[:, None, None] - self.stamps) * dt
        held_p, held_v, held_ages, errors = self._messages(ages)
        m_centres, m_velocities, m_r_p, m_r_v = message_sets(held_p, held_v, held_ages, a_max=self.a_max, **errors)
        self.set_centres, self.set_r_p = intersect_disks(centres, r_p, m_centres, m_r_p)
        self.set_velocities, self.set_r_v = intersect_disks(velocities, r_v, m_velocities, m_r_v)

    def _messages(self, ages: np.ndarray):
        """The held messages as :func:`message_sets` takes them: ``(positions, velocities, ages)`` and the errors
        as keywords; with intent, a message whose input is known advanced one period (module docstring)."""
        config = self.config
        p, v = self.positions, self.velocities
        e_p, e_v = config.position_noise, config.velocity_noise
        if not self.intent or not self.known.any():
            return p, v, ages, {"position_noise": e_p, "velocity_noise": e_v}
        dt = config.dt
        # Known only for messages delivered at least one period after their stamp (ages >= dt).
        known = self.known & (ages >= dt - 1e-12)
        ahead_p, ahead_v = advance_by_intent(p, v, self.intents, dt)
        p = np.where(known[..., None], ahead_p, p)
        v = np.where(known[..., None], ahead_v, v)
        ages = np.where(known, np.maximum(ages - dt, 0.0), ages)
        return p, v, ages, {"position_noise": np.where(known, e_p + e_v * dt, e_p),
                            "velocity_noise": np.full(ages.shape, float(e_v))}

    def view(self, positions: np.ndarray, velocities: np.ndarray, steps: np.ndarray) -> ReceivedView:
        """The :class:`ReceivedView` now: the held messages, their ages, and each vehicle's exact own state."""
        n = positions.shape[1]
        diagonal = np.arange(n)
        if self.filtered:  # the filter's disks now (age 0), their radii per pair; own state exact
            p, v = self.set_centres.copy(), self.set_velocities.copy()
            r_p, r_v = self.set_r_p.copy(), self.set_r_v.copy()
            p[:, diagonal, diagonal] = positions
            v[:, diagonal, diagonal] = velocities
            r_p[:, diagonal, diagonal] = 0.0
            r_v[:, diagonal, diagonal] = 0.0
            return ReceivedView(p, v, np.zeros(r_p.shape), r_p, r_v)
        ages = (steps[:, None, None] - self.stamps) * self.config.dt
        p, v, ages, errors = self._messages(ages)
        p, v, ages = p.copy(), v.copy(), np.array(ages, dtype=float)
        p[:, diagonal, diagonal] = positions
        v[:, diagonal, diagonal] = velocities
        ages[:, diagonal, diagonal] = 0.0
        return ReceivedView(p, v, ages, errors["position_noise"], errors["velocity_noise"])


#: The named links of ``--conditions PRESET`` (issue 24), name -> EnvConfig condition fields:
#:
#: * ``starmac``: the STARMAC testbed's link (paper Sec. VI: 10 Hz broadcasts) with a latency,
#:   loss and GPS-like errors (issue 11): 10 Hz, 50 ms, 10 % loss, 0.1 m, 0.1 m/s.
#: * ``crazyswarm``: motion-capture-grade sensing as Crazyswarm flies it (J. A. Preiss et al.,
#:   "Crazyswarm: A large nano-quadcopter swarm", ICRA 2017, measured 26 ms latency for 49
#:   vehicles): 100 Hz, 26 ms, 1 % loss, 0.02 m, 0.05 m/s.
CONDITION_PRESETS = {
    "starmac": {"broadcast_period": 0.1, "latency": 0.05, "packet_loss": 0.1, "position_noise": 0.1,
                "velocity_noise": 0.1},
    "crazyswarm": {"broadcast_period": 0.01, "latency": 0.026, "packet_loss": 0.01, "position_noise": 0.02,
                   "velocity_noise": 0.05},
}


def describe_preset(name: str) -> str:
    """One line of words for preset ``name`` of :data:`CONDITION_PRESETS` (help texts), e.g.
    ``"10 Hz broadcasts, 50 ms latency, 10 percent loss, 0.1 m and 0.1 m/s errors"``."""
    fields = CONDITION_PRESETS[name]
    period = fields.get("broadcast_period", 0.0)
    rate = f"{1.0 / period:g} Hz broadcasts" if period > 0 else "broadcasts at every step"
    return (f"{rate}, {1000.0 * fields.get('latency', 0.0):g} ms latency, "
            f"{100.0 * fields.get('packet_loss', 0.0):g} percent loss, {fields.get('position_noise', 0.0):g} m and "
            f"{fields.get('velocity_noise', 0.0):g} m/s errors")


#: Every key a conditions dict (``--conditions`` JSON) may hold: the link fields and the vehicle-side ones.
CONDITION_KEYS = tuple(CONDITION_FIELDS) + ("non_cooperative", "v_max", "observe_received_view", "view_filter",
                                            "message_intent")


def checked_conditions(conditions: Any) -> dict[str, Any]:
    """``conditions`` (a preset name of :data:`CONDITION_PRESETS` or a dict of EnvConfig condition fields) as a dict.

    Raises:
        ValueError: an unknown preset or a key that is not a condition field (``broadcast_period``,
            ``latency``, ``packet_loss``, ``position_noise``, ``velocity_noise``, ``non_cooperative``,
            ``v_max``, ``observe_received_view``, ``view_filter``, ``message_intent``).
    """
    if conditions is None:
        return {}
    if isinstance(conditions, str):
        if conditions not in CONDITION_PRESETS:
            raise ValueError(f"unknown conditions preset {conditions!r}; choose one of {sorted(CONDITION_PRESETS)} "
                             "or give a JSON object of EnvConfig condition fields")
        return dict(CONDITION_PRESETS[conditions])
    allowed = set(CONDITION_KEYS)
    unknown = sorted(set(conditions) - allowed)
    if unknown:
        raise ValueError(f"conditions: unknown field(s) {unknown}; accepted: {sorted(allowed)}")
    return dict(conditions)


def parse_conditions(text: str | None) -> dict[str, Any]:
    """A command line's conditions: a preset name, a JSON object of condition fields, or None (none)."""
    import json

    if text is None:
        return {}
    text = text.strip()
    if text.startswith("{"):
        def reject(constant: str):
            raise ValueError(f"{constant} is not a finite number")

        try:
            value = json.loads(text, parse_constant=reject)
        except ValueError as error:
            raise ValueError(f"conditions: not a JSON object ({error})") from None
        if not isinstance(value, dict):
            raise ValueError("conditions: not a JSON object")
        return checked_conditions(value)
    return checked_conditions(text)
