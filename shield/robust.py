"""The robust many-vehicle law: stopping-corridor separation (our own design).

The paper's many-vehicle rules (Sec. IV, eqs. (19)-(20)) do not keep separation in
dense symmetric scenes (docs/paper-notes.md section 6). This law keeps the paper's structure, a
decentralized switching law that leaves the nominal input alone until a vehicle is on
or inside an avoid set, but replaces the avoid set and the combination rule by ones
with an inductive safety argument for the sampled-data loop.

**Stopping corridor.** Braking at full authority from speed ``v`` (Sec. IV-B.4 uses the
same manoeuvre) moves a vehicle along a straight segment of length
``l(v) = v^2 / (2 a) + min(a dt^2 / 8, v dt / 2)`` (:func:`stopping_length`); the second
term bounds how far the sampled braking of :func:`ca_env.dynamics.braking_acceleration`
(the braking this law applies) overshoots the
continuous stopping point. Vehicle j, whose next input i does not know, may first apply
any ``|a_j| <= a_j,max`` for one step and then brake. Every point of that motion lies
within ``rho_j = v_j dt + (3/2 + 1/8) a_j dt^2`` of the *corridor*
``W_j = [p_j, p_j + v_j/|v_j| (v_j dt + v_j^2 / (2 a_j))]``:

* during the step, ``|p_j(t) - (p_j + v_j t)| <= a_j dt^2 / 2``;
* the braking start moves by at most ``a_j dt^2 / 2``; its end by at most
  ``a_j dt^2 / 2 + (v_j + a_j dt) dt + a_j dt^2 / 8``, since ``v -> v |v| / (2 a)`` is
  Lipschitz with constant ``|v| / a`` and ``|delta v| <= a_j dt``.

**Avoid set.** ``A_ij = {segment_distance(W_i, W_j) < d_min + rho_i + rho_j}``: both
vehicles' possible next-step-then-brake motions can come within ``d_min``. It is
symmetric (``A_ij = A_ji``) and, like eq. (20)'s region, grows with the speeds.
``threats`` counts the neighbours j with the state in ``A_ij``.

**Switching law.** Vehicle i keeps its nominal input unless, for some threat j, the
input fails the *certificate*: i's exact motion over the step (its chord, widened by the
parabola's ``a_i dt^2 / 8`` sag) stays ``d_min + a_j dt^2 / 2`` from ``W_j``, and its
stopping segment from the resulting state stays ``d_min + rho_j`` from ``W_j``. Outside every ``A_ij`` any input passes, so the
law overrides only on or inside an avoid-set boundary. When it overrides, the vehicle
aims for its nominal direction turned 90 degrees clockwise, at full authority, and takes
the certified candidate closest to that aim (the aim itself, full or half authority in 16
directions around the nominal, half the nominal, coasting, braking; standing still is
penalised so that a boxed-in vehicle backs out). Every vehicle turning the same way is a
consistent right-of-way that breaks exactly symmetric deadlocks: head-on pairs pass each
other and converging groups circulate like a roundabout. A threatened vehicle slower
than ``creep_speed`` follows this rule even when its nominal input would pass, so that a
jammed group keeps turning instead of being pulled back into the jam every other step.
With no certified candidate the vehicle brakes. The rule only chooses among certified
inputs, so it cannot affect safety; it commutes with rotations, translations and
relabelling of the vehicles (tested), except at ties between equally good candidates
(two directions mirrored about the aim, or every direction for a recovering vehicle with
no nominal input).

**Ties.** Certified candidates whose cost lies within ``1e-9 a_max`` of the cheapest are tied
(:data:`shield.robust_compiled.TIE`); of those a vehicle of even index in its row takes the lowest
candidate column, one of odd index the highest (:func:`_tie_break`), in both engines alike. Mirrored
candidates then go opposite ways for neighbouring indices, which breaks symmetric jams. Until
2026-12-23 rounding in the heading picked one of a tie, which broke them too but differed between the
engines; an exactly equivariant tie-break (the candidate furthest right) had measured worse on the
validation rows (antipodal 64: 69 vehicles deadlocked against 9; all rows: 349 against 263, still 0
violations). The parity rule deadlocked 143 vehicles where rounding deadlocked 170 over 50 cells of the
leaderboard and the validation rows, 0 violations (docs/robust-selection.md, 2026-12-23).

**Removed options.** ``selection="least-change"`` with ``aim_weight`` and ``refine``, ``yield_priority``
with ``yield_turn``, and ``horizon`` with ``horizon_margin`` chose among certified inputs, or changed what was
proposed to the certificate, and measured worse than the default on the leaderboard's rows
(docs/robust-selection.md keeps their figures). They were removed from the code on 2026-12-23; passing one
raises ``ValueError`` (:data:`REMOVED_OPTIONS`).

**Why it is safe.** Let ``S`` be "every pair's stopping segments are at least d_min
apart", the stopping segment of vehicle i being ``[p_i, p_i + v_i/|v_i| l(v_i)]`` with the
sampled stopping length ``l`` above. :func:`certified_start` is exactly this condition,
pair by pair; it is what a start must meet for the claim below to hold (vehicles at rest
at least ``d_min`` apart meet it), with every position within :data:`POSITION_RANGE` (1e5 m) of the
origin at every step, where the 1e-9 m slack covers floating-point rounding (the law and
:func:`certified_start` refuse positions beyond it). Each step, every vehicle either applies an input certified against every
neighbour's worst case, or brakes. For a pair: if either vehicle is certified, the
certificate covers whatever the other does; if both brake, their new stopping segments
lie inside the old ones. So ``S`` holds at every sample and the separation holds in
continuous time during every step. The argument needs ``S`` at the start (e.g.
vehicles at rest at least ``d_min`` apart), uses only broadcast positions and
velocities plus the vehicle's own nominal input (no joint optimisation), and assumes
every vehicle runs the law. It says nothing about reaching goals: deadlock is
possible, and the right-of-way rule is a heuristic that resolves the symmetric cases.

**A time-aware certificate (option ``certificate="timed"``, an experiment).** ``S`` keeps
where two vehicles could stop apart whenever they would get there, so it overrides vehicles
that would cross each other's path seconds apart. :mod:`shield.timed` certifies instead the
weaker invariant "if both brake from now on, they stay ``d_min`` apart at every time", with
its own certificate (against a tube around each neighbour's braking after any one input) and
safety argument; ``S`` implies it, so the certified start is the same. It covers exact states
and received views with the same right-of-way rule, ``creep_speed`` included (measured in
docs/robust-selection.md).

**Recovery.** A pair outside ``S`` (a start outside it, a fault, a vehicle that did not
run the shield) can certify no input, and braking alone would leave two vehicles at rest
inside ``d_min`` there for ever. Such a pair *recovers* instead: each of the two accepts
only inputs that move it away from the other, measured along ``u``, the unit vector from
the other to itself at the start of the step: its away speed ``w = v . u`` must reach
``min(w + a dt / 2, recover_speed)`` by the end of the step (or stay at least
``recover_speed`` once there); a vehicle still closing (``w < 0``) must push away along
``u`` at full authority. Against its other threats it still needs the certificate. When both vehicles of the pair have ``w >= 0`` (at rest, or already
separating) and both run the law, each one's position along its ``u`` is non-decreasing
within the step (its velocity along ``u`` is linear in time and non-negative at both
ends), so the distance, which is at least the gap along ``u``, never decreases; braking,
the fallback, keeps ``w >= 0`` too. The away speed grows by ``a dt / 2`` per step, so the
pair regains ``d_min``, and then ``S`` (its stopping segments point apart), in bounded
time, after which the certificate takes over. Pairs in ``S`` stay in ``S`` as before. A
recovering vehicle takes the accepted candidate closest to its nominal input (least
change), with a full-authority escape away from its recovering neighbours among the
candidates. Recovery needs the pair to start at rest or separating: a pair already closing
inside ``d_min`` may lose more distance before it turns.

Recovery and the certificate meet at one threshold, :func:`certified_gap` (``d_min`` plus the 1e-9 m
floating-point slack that every certificate comparison carries): a pair whose stopping segments are closer
than that recovers, so no pair is left between the two (at rest ``2 - 1e-12`` m apart for ``d_min = 2`` it
would certify no input and brake for ever). The one exception is a pair still in ``S`` (gap at least
``d_min``) with a vehicle closing on the other (``w < 0``): braking keeps ``S`` for it ("Why it is safe"),
while recovery is argued only for pairs at rest or separating, so it keeps certifying or braking. A pair in
``S`` that is at rest or separating may recover; the argument above (the distance never decreases) covers it.

With per-vehicle ``a_max`` each vehicle brakes with its own authority and bounds the
other's uncertainty with the other's authority; nothing is assumed equal.

**Speed limit.** With ``EnvConfig.v_max`` the env applies
:func:`ca_env.dynamics.speed_limited` to every input (the speed stays within ``v_max``
during the whole step). The law certifies its candidates and the nominal input as that
function makes them (``v_max`` option, which :meth:`shield.Shield.for_config` sets from the
config), so what it certified is what flies. Braking only reduces the speed, so the limit
never changes it and the fallback stays feasible. A neighbour's worst case (any
``|a| <= a_max`` for one step, then braking) includes every speed-limited motion, so the
argument below holds unchanged. ``v_max`` may differ between vehicles (one value per
vehicle, ``EnvConfig.v_max`` as a sequence): each certifies its own inputs under its own limit.

**What each vehicle must know of the others (heterogeneous fleets).** For the argument to
hold, vehicle i must know

* its own ``a_max`` and ``v_max`` exactly: it certifies its input as the dynamics fly it
  (:func:`ca_env.dynamics.speed_limited` under its own limit) and brakes with its own authority;
* every neighbour j's ``a_max`` exactly. It enters both ways: ``rho_j`` (one step of any
  ``|a_j| <= a_j``) and, with received views, the set radii ``r_p``, ``r_v`` need an upper
  bound on ``a_j``, while the corridor ``W_j`` (j's braking distance ``v_j^2 / (2 a_j)``)
  and the blur's Lipschitz constant ``dt + s_j / a_j`` need a lower bound. The law takes one
  value for both, so it must be j's true bound (an interval would need both ends);
* of every neighbour j's ``v_max`` only an upper bound, and no limit at all (None) is safe.
  With exact states j's limit is not used against j (its worst case, any ``|a_j| <= a_j``
  then braking, contains every speed-limited motion); with received views it caps the top
  speed ``s_j`` below, and a larger cap only grows ``rho_j`` and ``blur_j``. The law takes
  one array for its own limit and the neighbours' (``v_max`` option, per vehicle), so the
  claim (:func:`compensated_claim`) asks for the env's limits, vehicle by vehicle.

**Received views (issue 11).** With the communication and sensing conditions of
:mod:`ca_env.comms` vehicle i knows vehicle j only through j's last message received:
``(p, v)``, of age ``tau``, within ``e_p``, ``e_v`` of j's true state at its stamp. Since then
j applied some ``|a| <= a_j``, so j's state now lies in the set (:func:`neighbour_sets`)
``|p_j - (p + v tau)| <= r_p = e_p + e_v tau + a_j tau^2 / 2``, ``|v_j - v| <= r_v = e_v + a_j tau``
(its speed at most its ``v_max``). Over that set, j's corridor and stopping segment lie within
``blur_j = r_p + r_v (dt + s_j / a_j)`` (Hausdorff) of those drawn from ``(p + v tau, v)``,
with ``s_j = min(|v| + r_v, v_max_j)`` the top speed (j's own limit) (:func:`set_blur`: the corridor's far end
``v dt + v |v| / (2 a)`` is Lipschitz with constant ``dt + |v| / a``), and its ``rho`` is at
most that of speed ``s_j``. The compensated law (:func:`robust_view_law`) runs the rules
above on vehicle i's view with j's corridor drawn from the extrapolated state, ``rho_j``
taken at ``s_j``, and every clearance against j (the avoid set, both certificate
clearances) grown by ``blur_j``; i's own state is exact. A pair recovers only when it is
outside ``S`` for every state the sets allow (gap ``< d_min - blur_i - blur_j`` in the view;
with no blur on the pair, the exact states' threshold of "Recovery"),
so a pair in ``S`` never recovers. The argument "Why it is safe" then carries over word for
word: i's input is certified against every state of j's set, the true state among them,
so "the certificate covers whatever the other does" still holds, and braking pairs do not
depend on what either believes. The claim holds exactly under :func:`compensated_claim`
(every vehicle runs the compensated law; its noise bounds at least the env's; the env's
``v_max`` certified) from a :func:`certified_start` of the true states. It needs no bound
on the age: every vehicle holds a message from every other from the start exchange on,
and each set is bounded for any finite ``tau``. Loss (and latency) make ``tau`` grow; the
set grows with ``tau^2``, the neighbour becomes a threat from farther away, fewer inputs
certify, and the vehicle brakes: safety is kept, progress is not. Because the in-step
clearance is measured from the vehicle's current position, two vehicles that come to rest
within ``d_min + blur_i + blur_j`` of each other (in the view) certify no input and stay
braked: position error costs liveness (measured in docs/conditions.md). Without
compensation (``compensate=False``) the law takes messages as exact current states and
makes no claim.

**Why position error parks the swarm, and the link options that keep it moving (issue 24).** Measured
(docs/liveness.md): antipodal-8 with 2 cm of position error alone parks every vehicle, but with the same
law assuming 2 cm while the errors are zero, or are one fixed draw per vehicle for the whole episode, every
vehicle reaches its goal. So neither the disk's blur nor the recovery threshold parks the swarm by itself:
the errors drawn afresh for every message do. The believed position of a neighbour jumps by up to
``2 e_p`` from one message to the next, so a pair certified at one sample can look ``2 e_p`` closer at the
next one, inside the band where every input fails the in-step clearance (measured from the vehicle's
current position) and recovery is not allowed (the pair may still be in ``S``): vehicles brake at random,
the right-of-way roundabout never forms, and the ring of vehicles around the centre freezes about
``d_min + 2 e_p`` apart. A latency of one step adds ``a_max dt`` to every velocity radius, the same
freeze. Two options of the link (:mod:`ca_env.comms`) shrink the sets the law is handed, while every set
still holds the true state, so that the argument above carries over unchanged (condition 6 of
:func:`compensated_claim`): ``EnvConfig.message_intent`` (each message announces the input of the period
from its stamp, so a message one step old costs no ``a_max``) and ``EnvConfig.view_filter`` (each receiver
intersects its message sets over time, so the belief no longer jumps). The law takes the filter's per-pair
radii as its noise bounds (:func:`robust_view_law`). Neither changes the law: the default shield stays the
same switching filter, on smaller sets.

**Separating from rest (option ``separate``, off by default).** With position error, two
vehicles can come to rest within ``d_min + blur`` of each other in their views, where no
input passes the certificate (its clearances are measured from the vehicle's current
position): they stay braked for ever. With ``separate=True`` a vehicle exactly at rest
(``v_i = 0``; braking stops exactly) may also take, against a threat j, an input ``a`` that
moves it straight away from everything j's stopping segment can be: with ``u = a / |a|``,
``u . (p_i - q) >= blur_j`` for both ends ``q`` of j's believed stopping segment
(:func:`_separates`; ``blur_j = 0`` for exact states), i.e. j's whole possible stopping
segment ``Sigma_j`` (within ``blur_j`` of the believed one, :func:`set_blur`) lies behind the
half-plane through ``p_i`` normal to ``u``. Every point ``x`` of i's motion over the step
(``p_i + a t^2 / 2``) and of its new stopping segment is ``p_i`` plus a non-negative multiple
of ``u``, so ``u . (x - q) >= u . (p_i - q)`` for every ``q`` in ``Sigma_j``. Safety, pair by
pair, for what j does in the same step: (1) j certified against i: j's certificate covers
any one step of i followed by braking, as before; (2) j brakes: j stays on its stopping
segment ``Sigma_j``, and the distance from x to ``Sigma_j`` is a convex function of x whose
gradient at ``p_i`` is ``(p_i - pi) / |p_i - pi|`` for the nearest point ``pi`` of ``Sigma_j``, a
direction with a non-negative dot product with every such ``x - p_i``; so the distance is at
least ``dist(p_i, Sigma_j) >= d_min`` (``S`` held) during the step and from the new stopping
segment; (3) j separates from i too (j at rest): with the true direction
``u* = (p_i - p_j) / |p_i - p_j|`` (``p_j`` lies in i's region of j and ``p_i`` in j's region of i),
``|x_i - x_j| >= u* . (x_i - x_j) >= |p_i - p_j| >= d_min`` for all points of both motions and
both new stopping segments. So ``S`` holds at the next sample in every case, and the
argument "Why it is safe" carries over (a pair in S never recovers, as before). The rule
only adds certified inputs for vehicles at rest; the candidate choice is unchanged. The option
``separate_moving`` (issue 24, off by default) widens the rule to moving vehicles: the cone of the
velocities before and after the step must point away (:mod:`shield.separation` gives its argument);
on received views it keeps the swarm moving (docs/liveness.md).

**Non-cooperative vehicles.** A vehicle that does not run the law (``EnvConfig.non_cooperative``)
breaks the argument's "if both brake" case: a cooperative vehicle that finds no certified
input brakes, and the other may fly into it. A cooperative vehicle must then take the whole
avoidance itself (the "single" authority of eqs. (15)-(17), docs/paper-notes.md section 2).
The option ``non_cooperative`` (a per-vehicle mask; :meth:`shield.Shield.for_config` sets it
from the env with exact states) does so against a vehicle j on a *known course*: the law replaces j's corridor ``W_j`` by its
future ray ``R_j = {p_j + v_j t, t >= 0}`` (a point for j at rest: a static obstacle), with
``rho_j = 0`` and no ``a_j dt^2 / 2`` in the in-step clearance, since j's motion is known.
The ray is drawn as a segment that reaches farther from ``p_j`` than any point of any
vehicle's step or stopping segment (the positions' extent plus the largest corridor and
``rho``), so every distance the law measures to it is the distance to the whole ray. The
invariant is, pair by pair, ``S`` for two cooperative vehicles and "i's stopping segment is
at least ``d_min`` from ``R_j``" for a cooperative i and a non-cooperative j
(:func:`course_gaps`; :func:`certified_start` with the mask). If i applies a certified input,
j's actual motion over the step lies on ``R_j``, so i's chord (widened by its sag) keeps
``d_min`` from j at every instant, and i's new stopping segment keeps it from ``R_j``, which
contains j's new ray. If i brakes, its motion stays on its stopping segment and its new one
lies inside the old one, while j's new ray lies inside its old one: the distance cannot
decrease. Pairs of two cooperative vehicles keep the argument above (the mask changes
nothing for them). So from a start meeting that invariant, no pair with a cooperative
vehicle comes closer than ``d_min``, provided each non-cooperative vehicle's ray at every
sample lies inside its previous one. Flying a constant velocity (zero nominal input, what
:func:`compensated_claim`'s ``coasting`` declares, and what is tested) is the case covered;
the same argument covers slowing or speeding up along the ray without reversing, untested.
Not covered: a vehicle that turns or accelerates off its ray (a GoalSeeker starting from rest,
a Pursuer: no guarantee; against a pursuer with equal or greater authority none may exist),
pairs of two non-cooperative vehicles (the start condition certifies them only if their
constant-velocity courses never come within ``d_min``), received views (the ray of an
uncertain velocity is not within a bounded distance of the believed one: :func:`robust_view_law`
refuses the option), and the ``separate`` option (refused with it). The ray makes every
vehicle a candidate partner of a non-cooperative one (``O(N)`` pairs each).
docs/conditions.md gives the measured figures, pursuers included.

**Outputs.** ``active`` is exactly "the applied input differs from the nominal".
``engaged`` marks the vehicles whose input the switching rule chose, including slow
threatened vehicles kept turning by ``creep_speed`` whose choice may equal the nominal.

**Computation.** O(N log N + P), vectorized over the batch and the pairs; no loop over
vehicles or pairs in numpy. Candidate pairs come from a sweep over positions sorted by strip
and x (:func:`candidate_pairs`; the sweep itself is a compiled loop,
:func:`shield.robust_compiled.sweep_pairs_kernel`), not from an all-pairs matrix, and only the pairs
whose corridors threaten are measured further, so the cost grows linearly with N at a
fixed density (``ca-bench scale``). Points are complex
numbers ``x + iy``, so one numpy call does a vector operation, and the segment distance
is a compiled ufunc (:func:`shield.segments.segment_distance`). Three bounds make the
certificate cheap without changing its outcome:

* every input's step ends within ``r_i = a_i dt^2 / 2`` of the coasting end
  ``p_i + v_i dt``, so its chord is within ``r_i`` (Hausdorff) of the coasting chord, and
  one distance per pair decides the chord test for every input except where it lies
  within ``r_i`` of the threshold (those are measured input by input);
* for the same reason every stopping segment starts within ``r_i`` of the coasting end:
  a pair whose coasting chord is closer to ``W_j`` than the in-step clearance less
  ``r_i``, or whose coasting end is closer than ``d_min + rho_j - r_i``, fails every
  input, so that vehicle brakes without trying the candidates (the rule would pick
  braking anyway);
* only vehicles that override try the candidates, and only against their own threats.

``engine="compiled"`` runs these same steps as one compiled loop (:mod:`shield.robust_compiled`;
opt-in, for the options it covers): numpy's per-call overhead, not the arithmetic, is most of
a call below some thousand vehicles. The numpy form here is the default. Every formula here is a
scalar primitive of that module, called through its ufunc (:data:`shield.segments.PRIMITIVE`), so the
two engines round alike and give bit-identical outputs.
"""

from __future__ import annotations

import functools
import inspect
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ca_env.config import (
    A_MAX_RANGE, D_MIN_RANGE, DT_RANGE, NOMINAL_LIMIT, POSITION_LIMIT, VELOCITY_LIMIT, EnvConfig, Flag, Range, check_pair_memory, real_array, within_bound,
)
from ca_env.comms import message_sets
from ca_env.dynamics import project_to_disk, speed_limited
from shield.geometry import pair_mask
from shield import robust_compiled
from shield.braking import (direction, recovery_accepts, repulsion, right_of_way_heading, stopping_length,
                            uncertainty_radius)
from shield.segments import PRIMITIVE, as_complex, segment_distance
from shield.separation import cone_separates
from shield.result import CapsuleRegions, ShieldResult

# Candidate fan around a vehicle's heading: 16 directions at full and at half authority,
# as complex factors on the unit heading.
FAN = np.repeat([1.0, 0.5], 16) * np.exp(1j * np.tile(np.arange(16) * np.pi / 8, 2))
_SLACK = 1e-9  # floating-point slack on every certificate comparison, m
_COAST, _BRAKE = 1 + FAN.size + 1, 1 + FAN.size + 2  # columns of the candidate table (see robust_law)
_EMPTY = np.zeros(0, dtype=np.int64)
#: Which implementation runs the law (robust_law's ``engine``).
ENGINES = ("numpy", "compiled")
#: The certificates of ``robust_law(certificate=...)``: the stopping corridors (default) and the
#: time-aware experiment of :mod:`shield.timed`.
CERTIFICATES = ("stopping", "timed")
#: Options of robust_law that measured worse than the default and were removed from the code on 2026-12-23:
#: name -> what it did. Passing one raises ``ValueError`` (:func:`check_removed_options`).
REMOVED_OPTIONS = {name: f"{what}; removed on 2026-12-23: it measured worse than the default (its figures are in "
                          "docs/robust-selection.md)" for name, what in (
    ("selection", "selection='least-change', the certified input closest to the nominal"),
    ("aim_weight", "least change's weight on the right-of-way aim"),
    ("refine", "least change's bisection steps"),
    ("yield_priority", "the give-way priority by index"),
    ("yield_turn", "the give-way priority's turn"),
    ("horizon", "the early corrections for pairs on a collision course"),
    ("horizon_margin", "the early corrections' miss distance"))}
_NO_REGIONS = CapsuleRegions.empty()


def _stopping_segments(positions, velocities, a_max, dt):
    """``(start, end)``, complex ``(..., N)``: the ends of every vehicle's stopping segment."""
    positions = np.asarray(positions, dtype=float)
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), positions.shape[:-1])
    start = as_complex(positions)
    velocity = as_complex(np.asarray(velocities, dtype=float))
    speed = np.abs(velocity)
    return start, start + velocity * (stopping_length(speed, a_max, dt) / np.maximum(speed, 1e-300))


def stopping_gaps(positions, velocities, *, a_max, dt) -> np.ndarray:
    """``(..., N, N)`` distances between the vehicles' stopping segments, m (``inf`` on the diagonal).

    The stopping segment of vehicle i is ``[p_i, p_i + v_i/|v_i| l(v_i)]`` with
    :func:`stopping_length`: where sampled braking at full authority can take it.

    Args:
        positions, velocities: ``(..., N, 2)`` m, m/s.
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: control period, s.
    """
    start, end = _stopping_segments(positions, velocities, a_max, dt)
    gaps = segment_distance(start[..., :, None], end[..., :, None], start[..., None, :], end[..., None, :])
    n = start.shape[-1]
    gaps[..., np.arange(n), np.arange(n)] = np.inf
    return gaps


def uncertified_pairs(positions, velocities, *, d_min, a_max, dt, non_cooperative=None):
    """The pairs outside the start condition of :func:`certified_start`, found without an ``N x N`` array.

    The pairs whose stopping segments can be closer than ``d_min`` are among those with
    ``|p_k - p_l| < d_min + l_k + l_l`` (``l`` the segments' lengths), which the law's own sweep
    finds (:func:`candidate_pairs`); their segment distance is then tested both ways round, as
    :func:`stopping_gaps` computes entries ``[k, l]`` and ``[l, k]``. With ``non_cooperative``
    (rays, which have no length bound) the gaps come from :func:`course_gaps`.

    Args:
        positions, velocities: ``(..., N, 2)`` m, m/s.
        d_min: m.
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: control period, s.
        non_cooperative: as in :func:`certified_start`.

    Returns:
        ``(copy, i, j)`` int64 arrays sorted by ``(copy, i, j)``, ``i < j``: ``copy`` indexes the
        flattened batch axes (``0`` without them).

    Raises:
        ValueError: naming the argument, for arrays of the wrong shape (``a_max`` and ``non_cooperative``: a scalar
            or one value per vehicle), NaN or infinite values, positions beyond :data:`POSITION_RANGE` (where the
            claim does not hold), or ``d_min``, ``a_max``, ``dt`` outside the model's ranges.
    """
    positions, velocities, a_max = _checked_states("uncertified_pairs", positions, velocities, d_min, a_max, dt,
                                                   non_cooperative)
    n = positions.shape[-2]
    if non_cooperative is not None and np.any(non_cooperative):
        failing = course_gaps(positions, velocities, non_cooperative, a_max=a_max, dt=dt).reshape(-1, n, n) < d_min
        copy, i, j = np.nonzero(np.triu(failing | failing.transpose(0, 2, 1), 1))
        return copy.astype(np.int64), i.astype(np.int64), j.astype(np.int64)
    start, end = (part.reshape(-1) for part in _stopping_segments(positions, velocities, a_max, dt))
    length = np.abs(end - start)
    copies = start.size // n if n else 0
    # The reach grows by a relative 1e-9 so that rounding in the sweep's test cannot drop a pair.
    reach = length * (1.0 + 1e-9) + 1e-9
    k, l = candidate_pairs(start, reach, np.repeat(np.arange(copies), n) if copies > 1 else None, d_min)
    k, l = np.minimum(k, l), np.maximum(k, l)
    failing = (segment_distance(start[k], end[k], start[l], end[l]) < d_min) | (
        segment_distance(start[l], end[l], start[k], end[k]) < d_min)
    k, l = k[failing], l[failing]
    order = np.lexsort((l, k))
    k, l = k[order], l[order]
    return k // n, k % n, l % n


def certified_start(positions, velocities, *, d_min, a_max, dt, non_cooperative=None) -> np.ndarray:
    """The start condition the robust law's safety claim needs, pair by pair.

    True where the two vehicles' stopping segments (:func:`stopping_gaps`) are at least
    ``d_min`` apart: the invariant ``S`` of the module docstring. From a state where every
    pair is certified, every vehicle running this law, no pair comes closer than ``d_min``
    at any time. Vehicles at rest are certified exactly when they are ``d_min`` apart.
    The pairs that fail come from :func:`uncertified_pairs` (which at swarm scale is what
    :func:`ca_env.episode.check_starts` calls, through :meth:`shield.Shield.uncertified_pairs`).

    Args:
        positions, velocities: ``(..., N, 2)`` m, m/s.
        d_min: m.
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: control period, s.
        non_cooperative: the law's option of that name (module docstring, "Non-cooperative vehicles"):
            with it, :func:`course_gaps` replaces :func:`stopping_gaps`.

    Returns:
        ``(..., N, N)`` bool, symmetric, True on the diagonal.

    Raises:
        ValueError: as :func:`uncertified_pairs`.
    """
    positions = _checked_states("certified_start", positions, velocities, d_min, a_max, dt, non_cooperative)[0]
    return pair_mask(positions.shape[:-2], positions.shape[-2], uncertified_pairs(
        positions, velocities, d_min=d_min, a_max=a_max, dt=dt, non_cooperative=non_cooperative))


def _checked_states(where: str, positions, velocities, d_min, a_max, dt, non_cooperative):
    """``(positions, velocities, a_max)`` as float arrays (``a_max`` a scalar or ``(..., N)``) for the start
    condition's functions, or ``ValueError`` naming the argument (:func:`uncertified_pairs`, "Raises")."""
    positions = real_array(f"{where}: positions", positions)
    velocities = real_array(f"{where}: velocities", velocities)
    if positions.ndim < 2 or positions.shape[-1] != 2:
        raise ValueError(f"{where}: positions must have shape (..., N, 2), got {positions.shape}")
    if velocities.shape != positions.shape:
        raise ValueError(f"{where}: velocities has shape {velocities.shape}, expected {positions.shape} like positions")
    check_positions(positions)
    within_bound(f"{where}: velocities", velocities, VELOCITY_LIMIT, "m/s")
    Range(D_MIN_RANGE[0], D_MIN_RANGE[1], low_open=True, high_open=False, unit="m").check(f"{where}: d_min", d_min)
    Range(DT_RANGE[0], DT_RANGE[1], low_open=False, high_open=False, unit="s").check(f"{where}: dt", dt)
    vehicles = positions.shape[:-1]
    a_max = real_array(f"{where}: a_max", a_max)
    if a_max.ndim and vehicles[-1]:
        a_max = _per_vehicle("a_max", a_max, vehicles).reshape(vehicles)
    if a_max.size and not (A_MAX_RANGE[0] <= np.min(a_max) and np.max(a_max) <= A_MAX_RANGE[1]):
        raise ValueError(f"{where}: a_max must be finite, each in [{A_MAX_RANGE[0]:g}, {A_MAX_RANGE[1]:g}] m/s^2")
    if vehicles[-1]:
        _flat_mask(non_cooperative, vehicles)
    return positions, velocities, a_max


def course_gaps(positions, velocities, non_cooperative, *, a_max, dt) -> np.ndarray:
    """``(..., N, N)`` gaps, m, of the invariant against non-cooperative vehicles on known courses (``inf`` on the diagonal).

    Module docstring, "Non-cooperative vehicles": a cooperative vehicle is its stopping segment
    (:func:`stopping_gaps`), a non-cooperative one its future ray ``{p + v t, t >= 0}``. A pair of
    cooperative vehicles gets the distance between their stopping segments, a cooperative and a
    non-cooperative one the distance from the stopping segment to the ray, and two
    non-cooperative ones their closest approach at constant velocities, ``min_{t >= 0} |dp + dv t|``.

    Args:
        positions, velocities: ``(..., N, 2)`` m, m/s.
        non_cooperative: bool mask broadcasting to ``(..., N)``.
        a_max: scalar or ``(..., N)`` m/s^2.
        dt: control period, s.
    """
    positions = np.asarray(positions, dtype=float)
    a_max = np.broadcast_to(np.asarray(a_max, dtype=float), positions.shape[:-1])
    free = np.broadcast_to(np.asarray(non_cooperative, dtype=bool), positions.shape[:-1])
    start = as_complex(positions)
    velocity = as_complex(np.asarray(velocities, dtype=float))
    speed = np.abs(velocity)
    unit = velocity / np.where(speed > 0.0, speed, 1.0)
    stop = stopping_length(speed, a_max, dt)
    # A ray's far end beyond every point of every stopping segment (and of every relative
    # start), so that distances to the drawn segment are distances to the ray.
    extent = float(np.ptp(start.real)) + float(np.ptp(start.imag)) if start.size else 0.0
    ray = extent + float(np.max(stop, initial=0.0)) + 1.0
    end = start + unit * np.where(free, ray, stop)
    gaps = segment_distance(start[..., :, None], end[..., :, None], start[..., None, :], end[..., None, :])
    relative = start[..., None, :] - start[..., :, None]
    closing = velocity[..., None, :] - velocity[..., :, None]
    rate = np.abs(closing)
    origin = np.zeros_like(relative)
    # Closest approach of two coasting vehicles: the origin's distance to the relative ray
    # (its nearest point lies within |dp| of dp, hence within the drawn length `ray`).
    approach = segment_distance(origin, origin, relative, relative + (closing / np.where(rate > 0.0, rate, 1.0)) * ray)
    both = free[..., :, None] & free[..., None, :]
    gaps = np.where(both, approach, gaps)
    n = positions.shape[-2]
    gaps[..., np.arange(n), np.arange(n)] = np.inf
    return gaps


def candidate_pairs(position: np.ndarray, reach: np.ndarray, batch: np.ndarray | None, d_min: float):
    """Pairs ``(k, l)``, ``k != l`` in the same batch row, with ``|p_k - p_l| < d_min + reach_k + reach_l``.

    Vehicles are binned into horizontal strips one window high, each batch row in its own
    run of strips, and sorted by (strip, x): a pair closer than the window lies in one
    strip or in two adjacent ones, and within a window in x. The cost grows with the
    number of nearby pairs, not with N^2.

    Args:
        position: ``(M,)`` complex flat positions ``x + iy``, m.
        reach: ``(M,)`` interaction reaches, m.
        batch: ``(M,)`` batch-row index of each vehicle, or None for a single row.
        d_min: m.

    Returns:
        ``(k, l)`` index arrays, each unordered pair once.
    """
    # The sort keys and the sweep are one compiled loop (shield.robust_compiled): in numpy
    # the sweep's index arrays and gathers over every candidate cost more than the sort.
    return robust_compiled.candidate_pairs(position, reach, batch, d_min)


@dataclass(frozen=True)
class CorridorRegions:
    """The regions the law tested, to draw: each threatened vehicle's corridor ``W_i`` widened
    by ``d_min / 2 + rho_i``.

    Two such capsules overlap exactly when ``segment_distance(W_i, W_j) < d_min + rho_i +
    rho_j``, i.e. when the pair is in the avoid set ``A_ij``. The law keeps references to
    arrays it computed anyway; :meth:`select` builds the outlines only when asked.

    Attributes:
        state: the law's flat per-vehicle arrays.
        k, l: ``(P,)`` flat indices of the threat pairs.
        threats: ``(M,)`` threats per vehicle.
        n: vehicles per batch row.
        d_min: m.
    """

    state: "_State"
    k: np.ndarray
    l: np.ndarray
    threats: np.ndarray
    n: int
    d_min: float

    def capsules(self) -> CapsuleRegions:
        """The corridors as :class:`shield.result.CapsuleRegions` for the whole batch."""
        owners = np.flatnonzero(self.threats)
        as_vectors = lambda values: np.stack([values.real, values.imag], axis=-1)  # noqa: E731
        n, state = self.n, self.state
        return CapsuleRegions(owners // n, as_vectors(state.position[owners]), as_vectors(state.corridor_end[owners]),
                              0.5 * self.d_min + state.rho[owners], self.k // n,
                              np.stack([self.k % n, self.l % n], axis=-1))

    def select(self, copy: int) -> tuple[list[np.ndarray], np.ndarray]:
        """``(outlines, pairs)`` of batch row ``copy`` (see :attr:`shield.ShieldResult.regions`)."""
        return self.capsules().select(copy)


@dataclass(frozen=True)
class ViewRegions:
    """The regions :func:`robust_view_law` tested, to draw: in copy b, each threatened
    vehicle i's own corridor (exact) and the corridors of its threats as i believes them
    (drawn from j's extrapolated message), each widened by ``d_min / 2 + rho + blur``
    (``blur`` 0 for i's own), so that two capsules of one view overlap exactly when i counts
    the pair as a threat. A neighbour threatened by several vehicles appears once per view.

    Attributes:
        rows: the :class:`CorridorRegions` over receiver rows ``(b, i)`` (row ``b N + i``).
        blur: ``(M,)`` m, or None (no compensation).
    """

    rows: CorridorRegions
    blur: np.ndarray | None

    def capsules(self) -> CapsuleRegions:
        """The corridors as :class:`shield.result.CapsuleRegions`, copy by copy (rows ``b N .. b N + N - 1`` of copy b)."""
        regions, n = self.rows, self.rows.n
        owners = np.flatnonzero(regions.threats)
        as_vectors = lambda values: np.stack([values.real, values.imag], axis=-1)  # noqa: E731
        radius = 0.5 * regions.d_min + regions.state.rho[owners] + (0.0 if self.blur is None else self.blur[owners])
        return CapsuleRegions(owners // n // n, as_vectors(regions.state.position[owners]),
                              as_vectors(regions.state.corridor_end[owners]), radius, regions.k // n // n,
                              np.stack([regions.k % n, regions.l % n], axis=-1))

    def select(self, copy: int) -> tuple[list[np.ndarray], np.ndarray]:
        """``(outlines, pairs)`` of copy ``copy`` (see :attr:`shield.ShieldResult.regions`); pairs ``(i, j)``: i's threats."""
        return self.capsules().select(copy)


class _State(NamedTuple):
    """The law's flat per-vehicle arrays, ``(M,)``; points are complex ``x + iy``."""

    position: np.ndarray  # m
    velocity: np.ndarray  # m/s
    coast_end: np.ndarray  # position after a step without input, m
    corridor_end: np.ndarray  # far end of the corridor W, m
    a_max: np.ndarray  # m/s^2
    rho: np.ndarray  # m


def _step_and_stop(src, inputs: np.ndarray, state: _State, dt: float):
    """Where inputs take vehicles ``src`` over one step, and where braking then stops them.

    Args:
        src: indices into the flat arrays, broadcastable against ``inputs``.
        inputs: complex accelerations, m/s^2.

    Returns:
        ``(middle, end)``: the position after the step and the end of its stopping segment, m.
    """
    middle = PRIMITIVE["step_end"](state.coast_end[src], inputs, dt)
    return middle, PRIMITIVE["step_stop"](middle, state.velocity[src], inputs, state.a_max[src], dt)


def _clearances(src, dst, state: _State, dt: float, d_min: float):
    """The certificate's two clearances from ``W_dst``, m: ``(during, after)`` the step.

    During the step j strays at most ``a_j dt^2 / 2`` from its corridor and i at most its
    parabola's sag ``a_i dt^2 / 8`` from the chord; from the next sample on, j may stray
    by ``rho_j``. Both carry the floating-point slack.
    """
    during = PRIMITIVE["during"](certified_gap(d_min), state.a_max[dst], state.a_max[src], dt)
    return during, certified_gap(d_min) + state.rho[dst]


def certified_gap(d_min):
    """``d_min`` plus the floating-point slack (``1e-9`` m): the distance every certificate comparison needs, and the
    one threshold of recovery: a pair whose stopping segments are closer than this recovers (module docstring,
    "Recovery"), unless it may still be in ``S`` while closing, where braking keeps ``S``."""
    return d_min + _SLACK


def _chords_clear(src, dst, middle, coast_gap, reach, during, state: _State) -> np.ndarray:
    """Whether step chords ``[p_src, middle]`` clear ``W_dst`` by ``during``.

    Every input's step ends within ``reach = a dt^2 / 2`` of the coasting end, so its
    chord lies within that (Hausdorff) distance of the coasting chord, whose distance
    ``coast_gap`` to ``W_dst`` is known: that decides nearly every pair at once, and only
    the pairs too close to call are measured input by input.

    Args:
        src, dst, coast_gap, reach, during: ``(P,)`` per directed pair.
        middle: ``(P,)`` or ``(P, C)`` complex step ends, m.

    Returns:
        Bool broadcastable to ``middle``'s shape.
    """
    clear = coast_gap - reach >= during
    unsure = np.flatnonzero(~clear & (coast_gap + reach >= during))
    if middle.ndim == 2:
        clear = clear[:, None]
    if unsure.size:
        clear = np.broadcast_to(clear, middle.shape).copy()
        index = (unsure,) + (None,) * (middle.ndim - 1)
        clear[unsure] = segment_distance(state.position[src[index]], middle[unsure], state.position[dst[index]],
                                         state.corridor_end[dst[index]]) >= during[index]
    return clear


def _stop_far_end(dst, state: "_State", dt: float):
    """The far end of vehicles ``dst``'s (believed) stopping segments, complex m."""
    a = state.a_max[dst]
    speed = np.abs(state.velocity[dst])
    return state.position[dst] + state.velocity[dst] * (stopping_length(speed, a, dt) / np.maximum(speed, 1e-300))


def _cone_separates(src, dst, inputs, state: "_State", dt: float, blur) -> np.ndarray:
    """Whether vehicle ``src``'s motion cone under ``inputs`` points away from everything ``dst``'s stopping segment
    can be (option ``separate_moving``, :func:`shield.separation.cone_separates`); shapes as :func:`_separates`."""
    wide = np.ndim(inputs) > np.ndim(src)
    lift = (lambda values: values[:, None]) if wide else (lambda values: values)  # noqa: E731
    margin = 0.0 if blur is None else lift(blur[dst])
    return cone_separates(lift(state.position[src]), lift(state.velocity[src]), inputs, dt, lift(state.position[dst]),
                          lift(_stop_far_end(dst, state, dt)), margin, _SLACK)


def _separates(src, dst, inputs, state: "_State", dt: float, blur) -> np.ndarray:
    """Whether vehicle ``src``, at rest, moves straight away from everything ``dst``'s stopping segment can be
    (module docstring, "Separating from rest"): ``u . (p_src - q) >= blur_dst`` for ``u = a / |a|`` and
    both ends ``q`` of ``dst``'s (believed) stopping segment. ``inputs``: complex, broadcastable against ``src``."""
    far = _stop_far_end(dst, state, dt)
    magnitude = np.abs(inputs)
    unit = np.conj(inputs / np.where(magnitude > 0.0, magnitude, 1.0))
    mine = state.position[src]
    if np.ndim(inputs) > np.ndim(src):
        mine, far, near = mine[:, None], far[:, None], state.position[dst][:, None]
    else:
        near = state.position[dst]
    margin = 0.0 if blur is None else (blur[dst][:, None] if np.ndim(inputs) > np.ndim(src) else blur[dst])
    gap = np.minimum((unit * (mine - near)).real, (unit * (mine - far)).real)
    return (magnitude > 0.0) & (gap >= margin + _SLACK)


def _recovers(src, dst, inputs, state: "_State", dt: float, recover_speed: float) -> np.ndarray:
    """Whether inputs move vehicles ``src`` away from ``dst`` fast enough (the recovery rule).

    The away speed ``w = v . u`` (``u``: unit vector from ``dst`` to ``src``) must reach
    ``min(w + a dt / 2, recover_speed)`` by the end of the step, or stay at least
    ``recover_speed`` once there; a vehicle still closing (``w < 0``) must push away at full
    authority along ``u``. Coincident vehicles take ``u = -+1`` by index order, so
    the two of a pair choose opposite directions.

    Args:
        src, dst: ``(P,)`` directed recovering pairs.
        inputs: ``(P,)`` or ``(P, C)`` complex accelerations, m/s^2.

    Returns:
        Bool of ``inputs``' shape.
    """
    return recovery_accepts(state.position[src] - state.position[dst], state.velocity[src], state.a_max[src], inputs,
                            src < dst, dt, recover_speed, _SLACK)


def check_removed_options(options) -> None:
    """``ValueError`` naming the first option of ``options`` (names) that was removed (:data:`REMOVED_OPTIONS`)."""
    for name in options:
        if name in REMOVED_OPTIONS:
            raise ValueError(f"robust law: option {name} was removed ({REMOVED_OPTIONS[name]})")


def _refusing_removed(law):
    """``law`` that first refuses the options of :data:`REMOVED_OPTIONS` by name (its signature is ``law``'s, and
    its ``removed_options`` attribute lets :func:`shield.filter_accelerations` say so before the call)."""
    @functools.wraps(law)
    def checked(*args, **options):
        check_removed_options(options)
        return law(*args, **options)

    checked.removed_options = REMOVED_OPTIONS
    return checked


#: The largest magnitude of a position coordinate, m, for which the law's floating-point slack (1e-9 m, on every
#: certificate comparison) covers the rounding of the law's own arithmetic and of the env's integration of the
#: positions: one ulp at 1e5 m is 1.5e-11 m, 68 of them to the slack. At the model's bound of 1e9 m
#: (:data:`ca_env.config.POSITION_LIMIT`) one ulp is 1.2e-7 m, and pairs ratcheted inside d_min by rounding (the
#: certified start accepted). The law, its start condition and :func:`compensated_claim` hold within it; the law's
#: entry points refuse positions beyond it (the law is translation-invariant: move the scene nearer the origin).
POSITION_RANGE = 1e5


def check_positions(positions, where: str = "positions") -> None:
    """``ValueError`` naming ``where`` unless every coordinate of ``positions`` is finite and within
    :data:`POSITION_RANGE` of the origin."""
    values = np.asarray(positions, dtype=float)
    worst = np.maximum.reduce(np.abs(values), axis=None, initial=0.0)  # NaN if any is NaN
    if not worst <= POSITION_RANGE:
        if not np.isfinite(values).all():
            raise ValueError(f"robust law: {where} contains NaN or inf")
        raise ValueError(f"robust law: {where} has a coordinate of magnitude {worst:.6g} m, beyond the {POSITION_RANGE:g} m "
                         "within which the law's 1e-9 m slack covers floating-point rounding (shield.robust.POSITION_RANGE); "
                         "translate the scene nearer the origin")


@_refusing_removed
def robust_law(
    positions,
    velocities,
    nominal_accelerations,
    *,
    d_min,
    a_max,
    dt,
    turn: float = np.pi / 2,
    keep_moving: bool = True,
    creep_speed: float = 0.3,
    recover_speed: float = 0.5,
    v_max: float | None = None,
    separate: bool = False,
    separate_moving: bool = False,
    non_cooperative=None,
    engine: str = "numpy",
    certificate: str = "stopping",
) -> ShieldResult:
    """The robust law (module docstring) for any N and leading batch shape.

    Args:
        positions, velocities, nominal_accelerations: ``(..., N, 2)`` m, m/s, m/s^2; positions within
            :data:`POSITION_RANGE` of the origin (beyond it ``ValueError``: the slack no longer covers rounding).
        d_min: m.
        a_max: ``(..., N)`` m/s^2.
        dt: control period, s.
        turn: clockwise angle (rad) between the nominal direction and the input an
            overriding vehicle aims for; 0 aims at the nominal itself (to study deadlock).
        keep_moving: prefer any certified moving candidate to coasting or braking, so
            that a vehicle boxed in at rest backs out instead of waiting for ever.
        creep_speed: m/s; a threatened vehicle slower than this follows the right-of-way
            rule even when its nominal input is certified (0 disables).
        recover_speed: m/s (> 0), the away speed that a vehicle of a pair outside the
            invariant builds up to while it recovers (module docstring, "Recovery").
        v_max: the env's speed limit, m/s, or None (module docstring, "Speed limit"): a
            scalar, or one value per vehicle (last axis N, broadcasting to ``(..., N)``: a sequence of another
            length, one value for N > 1 included, is refused, not broadcast); the law certifies
            each vehicle's inputs as :func:`ca_env.dynamics.speed_limited` makes them under its
            own limit.
        separate: a vehicle at rest may also take an input that moves it straight away from
            everything a threat's stopping segment can be (module docstring, "Separating from
            rest"); off by default (the law's outputs as before).
        separate_moving: any vehicle, moving or not, may also take an input whose whole motion over the step and
            new stopping segment point away from everything a threat's stopping segment can be
            (:mod:`shield.separation`, which gives the argument; issue 24); off by default. Numpy engine and
            stopping certificate only, not with non-cooperative vehicles.
        non_cooperative: None (default: every vehicle runs the law, outputs as before), or a bool
            mask of vehicles that do not, one bool per vehicle (last axis N, broadcasting to ``(..., N)``; one
            bool marks every vehicle, a sequence of another length is refused) (module docstring,
            "Non-cooperative vehicles"): the others treat each of them through its future ray
            ``{p + v t, t >= 0}`` with no uncertainty, and their own output is their nominal.
            Exact states only (:func:`robust_view_law` refuses it); not with ``separate``.
        engine: ``"numpy"`` (default, the reference) or ``"compiled"``: the same law as one
            compiled loop (:mod:`shield.robust_compiled`), several times faster, for
            every option but ``separate`` and non-cooperative vehicles (those raise ``ValueError``), on exact states or received views
            (:func:`robust_view_law`), and under ``certificate="timed"`` (:mod:`shield.timed`,
            "Engines"). With the stopping certificate the two give bit-identical outputs (one set
            of scalar primitives, one tie-break: :mod:`shield.robust_compiled`, "One source");
            under ``certificate="timed"`` they agree up to rounding.
        certificate: ``"stopping"`` (default: the stopping corridors above) or ``"timed"``, an
            experiment: the weaker, time-aware invariant "if both brake from now on, they stay
            d_min apart" with its own certificate and safety argument (:mod:`shield.timed`), for exact
            states and received views (:func:`robust_view_law`) with the options ``turn``, ``keep_moving``,
            ``creep_speed``, ``recover_speed``, ``v_max`` and ``engine`` (others raise ``ValueError``); it
            recovers as this one does, at the same threshold (:mod:`shield.timed`, "Recovery").

    The options of :data:`REMOVED_OPTIONS` raise ``ValueError`` saying they were removed.

    Returns:
        :class:`ShieldResult` with ``accelerations`` ``(..., N, 2)``, ``active``,
        ``engaged`` and ``threats`` ``(..., N)``, and the corridors as ``regions``.
    """
    return _robust(positions, velocities, nominal_accelerations, d_min=d_min, a_max=a_max, dt=dt, turn=turn,
                   keep_moving=keep_moving, creep_speed=creep_speed, recover_speed=recover_speed, v_max=v_max,
                   separate=separate, separate_moving=separate_moving, non_cooperative=non_cooperative, engine=engine,
                   certificate=certificate)


def _robust(positions, velocities, nominal_accelerations, *, d_min, a_max, dt, turn, keep_moving, creep_speed,
            recover_speed, v_max, separate=False, separate_moving=False, owners=None, blur=None, rho_speed=None,
            radii=None, non_cooperative=None, engine="numpy", certificate="stopping") -> ShieldResult:
    """:func:`robust_law`, and its per-receiver form (:func:`robust_view_law`).

    Args:
        owners: ``(R,)`` flat indices, one per batch row: only that vehicle's output is
            wanted in its row (the row is its receiver's view), so only pairs with it are
            formed; None: every vehicle of every row.
        blur: ``(M,)`` flat, m: how far each vehicle's true corridor and stopping segment
            can lie from those drawn from its (believed) state (0 for exact states).
        rho_speed: ``(M,)`` flat, m/s: the largest speed each vehicle may have, for ``rho``.
        radii: ``(r_p, r_v)``, each ``(M,)`` flat (m, m/s): the sets of :func:`neighbour_sets` around each
            believed state, which ``certificate="timed"`` widens by itself (:mod:`shield.timed`); None for exact states.
        non_cooperative: :func:`robust_law`'s option (exact states only: not with ``owners``).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if certificate not in CERTIFICATES:
        raise ValueError(f"certificate must be one of {CERTIFICATES}, got {certificate!r}")
    shape = positions.shape
    check_positions(positions)
    v_max = _flat_limit(v_max, shape[:-1])
    free = _flat_mask(non_cooperative, shape[:-1])  # non-cooperative vehicles, or None
    uncovered = ((["separate"] if separate else []) + (["separate_moving"] if separate_moving else [])
                 + (["non_cooperative"] if free is not None else []))
    if certificate == "timed" and uncovered:
        raise ValueError(f"robust law: certificate='timed' does not cover {', '.join(uncovered)}; "
                         f"use certificate='stopping' (the default) for them")
    if engine == "compiled" and uncovered:
        raise ValueError(f"robust law: engine='compiled' does not cover {', '.join(uncovered)}; "
                         f"use engine='numpy' (the default) for them")
    n = shape[-2]
    a_max = np.asarray(a_max, dtype=float)
    a_max = (a_max if a_max.shape == shape[:-1] else np.broadcast_to(a_max, shape[:-1])).reshape(-1)
    # Points are complex x + iy: one numpy call per vector operation.
    position = as_complex(positions.reshape(-1, 2))
    velocity = as_complex(velocities.reshape(-1, 2))
    proposed = as_complex(nominal_accelerations.reshape(-1, 2))
    proposed = speed_limited(velocity, project_to_disk(proposed, a_max), v_max, a_max, dt)
    if free is not None and (separate or separate_moving):
        raise ValueError(f"robust law: the {'separate_moving' if separate_moving else 'separate'} option does not "
                         "cover non-cooperative vehicles; use one or the other")
    m = position.size
    active = np.zeros(m, dtype=bool)
    threats = np.zeros(m, dtype=np.int64)
    steer = proposed  # the input the law certifies as the vehicle's own: its nominal, projected and limited
    result = steer.copy()
    regions = _NO_REGIONS

    def finish() -> ShieldResult:
        as_vectors = lambda values: values.view(float).reshape(shape)  # noqa: E731
        # `active` is exactly "applied differs from the nominal"; `engaged` is where the
        # switching rule chose the input (it may have chosen the nominal itself).
        overridden = (result != proposed).reshape(shape[:-1])
        return ShieldResult(as_vectors(result), overridden, threats.reshape(shape[:-1]), as_vectors(proposed),
                            regions, engaged=active.reshape(shape[:-1]))

    if n < 2:
        return finish()
    if certificate == "timed":
        from shield.timed import timed_law

        result, active, threats = timed_law(position, velocity, steer, a_max, v_max, n, d_min=d_min, dt=dt, turn=turn,
                                            keep_moving=keep_moving, creep_speed=creep_speed, fan=FAN, slack=_SLACK,
                                            engine=engine, owners=owners, radii=radii, recover_speed=recover_speed)
        return finish()
    if engine == "compiled":
        # The same steps as below, as one compiled loop (shield.robust_compiled).
        result, active, threats, k, l, coast_end, corridor_end, rho = robust_compiled.compiled_law(
            position, velocity, steer, a_max, v_max, n, d_min=d_min, dt=dt, turn=turn, keep_moving=keep_moving,
            creep_speed=creep_speed, recover_speed=recover_speed, fan=FAN, slack=_SLACK, owners=owners, blur=blur,
            rho_speed=rho_speed)
        if k.size:
            regions = CorridorRegions(_State(position, velocity, coast_end, corridor_end, a_max, rho), k, l, threats,
                                      n, d_min)
        return finish()
    # Every number from here on comes from robust_compiled's primitives (PRIMITIVE), as in the compiled loop.
    speed = PRIMITIVE["modulus"](velocity)
    length = PRIMITIVE["corridor_length"](speed, a_max, dt)
    rho = uncertainty_radius(speed if rho_speed is None else rho_speed, a_max, dt)
    pair_reach = length + rho
    if free is not None:
        # Non-cooperative vehicles (module docstring): the corridor is the future ray, drawn as
        # a segment of length `ray`, rho = 0. The ray's end lies farther from p_j than any point
        # of any vehicle's step or stopping segment (the positions' extent plus the largest
        # corridor and rho), so every distance to the segment equals the distance to the ray.
        ray = (float(np.ptp(position.real)) + float(np.ptp(position.imag)) + 2.0 * float(np.max(pair_reach))
               + d_min + 1.0)
        rho = np.where(free, 0.0, rho)
        pair_reach = np.where(free, ray, pair_reach)
    if owners is None:
        k, l = candidate_pairs(position, pair_reach, np.arange(m) // n if m > n else None, d_min)
    else:
        # Receiver rows: only the pairs of each row's own vehicle, with every other of its row.
        reach = length + rho + (0.0 if blur is None else blur)
        others = (owners - owners % n)[:, None] + np.arange(n)[None, :]
        k = np.broadcast_to(owners[:, None], others.shape)
        keep = (others != k) & (PRIMITIVE["modulus"](position[others] - position[k]) < d_min + reach[others] + reach[k])
        k, l = k[keep], others[keep]
    if k.size == 0:
        return finish()
    corridor_end = PRIMITIVE["segment_end"](position, velocity, length)
    if free is not None:
        corridor_end = np.where(free, position + (velocity / np.where(speed > 0.0, speed, 1.0)) * ray, corridor_end)
    state = _State(position, velocity, PRIMITIVE["coast_end"](position, velocity, dt), corridor_end, a_max, rho)
    # Each pair's corridor gap; then, for the threat pairs only and both ways round, one
    # call measures the distances from W_j to vehicle i's coasting chord [p_i, p_i + v_i dt],
    # to that chord's end, and to the nominal input's stopping segment.
    corridor_gap = segment_distance(position[k], state.corridor_end[k], position[l], state.corridor_end[l])
    threat = corridor_gap < d_min + rho[k] + rho[l] + (0.0 if blur is None else blur[k] + blur[l])
    if not np.count_nonzero(threat):
        return finish()
    k, l, corridor_gap = k[threat], l[threat], corridor_gap[threat]
    src = np.concatenate([k, l])
    dst = np.concatenate([l, k])
    threats = np.bincount(src, minlength=m)
    regions = CorridorRegions(state, k, l, threats, n, d_min)
    middle, end = _step_and_stop(src, steer[src], state, dt)
    start, coast_end = position[src], state.coast_end[src]
    target, target_end = position[dst], state.corridor_end[dst]
    coast_gap, coast_end_gap, nominal_stop = segment_distance(
        np.concatenate([start, coast_end, middle]), np.concatenate([coast_end, coast_end, end]),
        np.concatenate([target, target, target]), np.concatenate([target_end, target_end, target_end]),
    ).reshape(3, -1)
    during, after = _clearances(src, dst, state, dt, d_min)
    if blur is not None:
        during, after = during + blur[dst], after + blur[dst]
    if free is not None:  # a non-cooperative j stays on its ray: no a_j dt^2 / 2 during the step (rho_j = 0 after)
        during = np.where(free[dst], (d_min + _SLACK) + state.a_max[src] * (dt * dt / 8.0), during)
    reach = state.a_max[src] * (0.5 * dt * dt)
    # Pairs outside the invariant S recover instead of certifying (module docstring). The
    # corridor W contains the stopping segment, so only pairs whose corridors are closer
    # than d_min can be outside S: those alone are measured.
    recovering = None  # (P,) bool over the directed threat pairs, where any pair recovers
    threshold = certified_gap(d_min)  # the certificate's, so that no pair is left between the two
    if np.minimum.reduce(corridor_gap) < threshold:
        close = np.flatnonzero(corridor_gap < threshold)
        tk, tl = k[close], l[close]
        stop_end = PRIMITIVE["segment_end"](position, velocity, stopping_length(speed, a_max, dt))
        broken = np.zeros(corridor_gap.size, dtype=bool)
        # With uncertain states only a pair below the threshold for every state its sets allow (the
        # true one among them) recovers.
        spread = 0.0 if blur is None else blur[tk] + blur[tl]
        gap = segment_distance(position[tk], stop_end[tk], position[tl], stop_end[tl]) + spread
        # A pair that may still be in S (gap >= d_min) keeps certifying, or braking, which keeps S, unless it is
        # exactly known (no blur) and neither vehicle closes on the other: then recovery cannot bring it closer.
        kept = gap >= d_min
        if kept.any():
            u, _ = direction(position[tk] - position[tl], 0.0)
            closing = (PRIMITIVE["along"](velocity[tk], u) < -_SLACK) | (PRIMITIVE["along"](velocity[tl], u) > _SLACK)
            kept &= closing | (spread > 0.0)
        broken[close] = (gap < threshold) & ~kept
        if broken.any():
            recovering = np.concatenate([broken, broken])
    # Vehicle i overrides where its nominal input fails the certificate against any threat.
    fails = (nominal_stop < after) | ~_chords_clear(src, dst, middle, coast_gap, reach, during, state)
    at_rest = None
    separates = _cone_separates if separate_moving else _separates
    if separate or separate_moving:
        # Exactly at rest (braking brings a vehicle exactly to rest); with separate_moving every vehicle may separate.
        at_rest = np.ones(m, dtype=bool) if separate_moving else velocity == 0.0
        fails &= ~(at_rest[src] & separates(src, dst, steer[src], state, dt, blur))
    if recovering is not None:
        fails = np.where(recovering, ~_recovers(src, dst, steer[src], state, dt, recover_speed), fails)
    active = np.bincount(src[fails], minlength=m) > 0
    if creep_speed > 0:
        # Inside an avoid set and nearly at rest: follow the right-of-way rule even where the
        # nominal would pass, so that a jammed group keeps turning the same way instead of
        # being pulled back into the jam every other step.
        active |= (threats > 0) & (speed < creep_speed)
    if free is not None:
        active &= ~free  # a non-cooperative vehicle flies its nominal
    if owners is not None:
        mine = np.zeros(m, dtype=bool)
        mine[owners] = True
        active &= mine  # the other vehicles of a receiver row are beliefs, not decisions
    if not np.count_nonzero(active):
        return finish()

    # Every input's step ends within `reach` of the coasting end (see _chords_clear). A
    # pair whose coasting chord, or that chord's end, is closer than this to failing rules
    # out every input: such a vehicle brakes without trying candidates.
    blocked = (coast_gap + reach < during) | (coast_end_gap + reach < after)
    if recovering is not None:
        blocked &= ~recovering
    if at_rest is not None:
        blocked &= ~at_rest[src]  # a vehicle at rest may still separate
    acting = np.flatnonzero(active)  # braking is needed only there
    brake = np.zeros(m, dtype=complex)
    brake[acting] = PRIMITIVE["brake"](velocity[acting], a_max[acting], dt)
    braking = active & (np.bincount(src[blocked], minlength=m) > 0)
    result[braking] = brake[braking]
    free = active & ~braking
    if not np.count_nonzero(free):
        return finish()

    vehicles = np.flatnonzero(free)
    slot = np.full(m, -1)
    slot[vehicles] = np.arange(vehicles.size)
    mine = free[src]
    src, dst = src[mine], dst[mine]
    if recovering is not None:
        recovering = recovering[mine]
    coast_gap, during, after, reach = np.stack([coast_gap, during, after, reach])[:, mine]
    owner = slot[src]
    a = a_max[vehicles]
    base = steer[vehicles]
    brake = brake[vehicles]

    # Right-of-way: an overriding vehicle aims to the right of where it wants to go (its
    # nominal input, else its velocity, else away from its threats), by the angle `turn`,
    # at full authority. Every vehicle turning the same way makes symmetric encounters
    # circulate instead of stall, and the rule commutes with rotations and relabelling
    # (up to ties between equally good candidates: see the module docstring).
    heading = right_of_way_heading(base, a, velocity, vehicles, owner, src, dst, position)
    desired = PRIMITIVE["scaled"](a, heading, robust_compiled.right_of_way_turn(turn))

    # Candidates (V, C): the desired input; 16 directions around the heading at full and
    # half authority; half the nominal; coasting; braking. The vehicle takes the certified
    # candidate closest to the desired input, else brakes.
    columns = [desired[:, None], PRIMITIVE["scaled"](a[:, None], heading[:, None], FAN),
               PRIMITIVE["scaled"](0.5, base, 1.0 + 0j)[:, None], np.zeros((vehicles.size, 1), dtype=complex), brake[:, None]]
    rescuing = None
    if recovering is not None and recovering.any():
        # A recovering vehicle aims at its nominal input (least change) and may also escape
        # at full authority away from its recovering neighbours; for the others that last
        # column repeats braking, which the choice below never prefers to the real one.
        rescuing = np.bincount(owner[recovering], minlength=vehicles.size) > 0
        escape, none = direction(repulsion(owner[recovering], src[recovering], dst[recovering], position,
                                             vehicles.size), 1e-300)
        columns[0] = np.where(rescuing, base, desired)[:, None]
        columns.append(np.where(rescuing & ~none, PRIMITIVE["scaled"](a, escape, 1.0 + 0j), brake)[:, None])
        desired = columns[0][:, 0]
    candidates = np.concatenate(columns, axis=1)
    # The inputs as the speed limit lets the vehicle fly them (braking is never changed).
    # Each vehicle's own speed limit (-1: none, as the compiled loop takes it).
    own_limit = -1.0 if v_max is None else (v_max if np.ndim(v_max) == 0 else v_max[vehicles][:, None])
    candidates = PRIMITIVE["limited"](velocity[vehicles, None], candidates, own_limit, a[:, None], dt)

    def certified(inputs: np.ndarray) -> np.ndarray:
        """``(V, C)`` whether each vehicle's inputs ``(V, C)`` pass the certificate against all its threats."""
        count = inputs.shape[1]
        middle, end = _step_and_stop(vehicles[:, None], inputs, state, dt)
        middle, end = middle[owner], end[owner]
        ok = segment_distance(middle, end, position[dst, None], state.corridor_end[dst, None]) >= after[:, None]
        ok &= _chords_clear(src, dst, middle, coast_gap, reach, during, state)
        if at_rest is not None:
            ok |= at_rest[src][:, None] & separates(src, dst, inputs[owner], state, dt, blur)
        if rescuing is not None:
            ok[recovering] = _recovers(src[recovering], dst[recovering], inputs[owner[recovering]], state, dt,
                                       recover_speed)
        failures = np.bincount((owner[:, None] * count + np.arange(count)).ravel(), weights=(~ok).ravel(),
                               minlength=vehicles.size * count)
        return failures.reshape(vehicles.size, count) == 0

    safe = certified(candidates)
    cost = PRIMITIVE["cost"](candidates, desired[:, None])  # at most 2 a
    if keep_moving:
        cost[:, _COAST:_BRAKE + 1] += 2.0 * a[:, None]  # so any certified moving candidate beats coasting and braking
        if rescuing is not None:
            cost[~rescuing, _BRAKE + 1] += 2.0 * a[~rescuing]  # the repeated braking column
    choice, found = _tie_break(np.where(safe, cost, np.inf), a, vehicles % n)
    chosen = candidates[np.arange(vehicles.size), choice]
    result[vehicles] = np.where(found, chosen, brake)
    return finish()


def _tie_break(cost: np.ndarray, a: np.ndarray, index: np.ndarray):
    """The rule's choice among certified candidates (module docstring, "Ties"), as the compiled loop makes it.

    Args:
        cost: ``(V, C)`` m/s^2, ``inf`` where a candidate is not certified.
        a: ``(V,)`` each vehicle's a_max, m/s^2.
        index: ``(V,)`` each vehicle's index in its row.

    Returns:
        ``(choice, found)``: ``(V,)`` int64 columns and ``(V,)`` bool, whether any candidate is certified. The
        certified candidates within ``TIE a`` of the cheapest (``robust_compiled.tied_kernel``) are tied; of those
        an even vehicle takes the lowest column and an odd one the highest (``robust_compiled.preferred_kernel``).
    """
    best = np.min(cost, axis=1)
    found = np.isfinite(best)
    tied = np.isfinite(cost) & PRIMITIVE["tied"](cost, best[:, None], a[:, None])
    lowest = np.argmax(tied, axis=1)
    highest = cost.shape[1] - 1 - np.argmax(tied[:, ::-1], axis=1)
    return np.where(index % 2 == 0, lowest, highest), found


def _per_vehicle(name: str, values: np.ndarray, vehicles: tuple) -> np.ndarray:
    """``values`` broadcast to the ``vehicles`` shape ``(..., N)``, flat; ``ValueError`` naming ``name`` unless it has
    one value per vehicle: its last axis N, its other axes broadcasting (a length-1 sequence for N > 1 is refused,
    not broadcast to every vehicle)."""
    if values.ndim > len(vehicles) or values.shape[-1] != vehicles[-1]:
        raise ValueError(f"robust law: {name} has shape {values.shape}, expected a scalar or one value per vehicle "
                         f"(shape (..., {vehicles[-1]}) broadcasting to {vehicles})")
    try:
        return np.broadcast_to(values, vehicles).reshape(-1)
    except ValueError:
        raise ValueError(f"robust law: {name} has shape {values.shape}, expected a scalar or one value per vehicle "
                         f"(broadcasting to {vehicles})") from None


def _flat_limit(v_max, vehicles):
    """``v_max`` as None, a float, or flat ``(M,)`` over the ``vehicles`` shape; ``ValueError`` naming ``v_max`` for
    a value that is not a finite positive speed or a wrong shape (:func:`_per_vehicle`)."""
    if v_max is None:
        return None
    try:
        limit = np.asarray(v_max, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"robust law: v_max must be None, a speed or one speed per vehicle (m/s), got {v_max!r}") from None
    if not (np.isfinite(limit).all() and (limit > 0.0).all()):
        raise ValueError(f"robust law: v_max must be finite and > 0 m/s (each vehicle's), got {v_max!r}")
    if limit.ndim == 0:
        return float(limit)
    return _per_vehicle("v_max", limit, vehicles)


def _flat_mask(mask, vehicles):
    """The ``non_cooperative`` option as a flat ``(M,)`` bool mask over the ``vehicles`` shape, or None when it is
    None or marks no vehicle (then the law's outputs are exactly those without it). One bool marks every vehicle
    (the option's documented form); a sequence needs one bool per vehicle (:func:`_per_vehicle`)."""
    if mask is None:
        return None
    values = np.asarray(mask)
    if values.dtype != bool:
        raise ValueError(f"robust law: non_cooperative must be bools (one per vehicle), got dtype {values.dtype}")
    flat = np.broadcast_to(values, vehicles).reshape(-1) if values.ndim == 0 else _per_vehicle(
        "non_cooperative", values, vehicles)
    return flat if flat.any() else None


def neighbour_sets(positions, velocities, ages, *, position_noise, velocity_noise, a_max, v_max=None):
    """The set each vehicle's state can be in now, from a message of age ``tau`` (module docstring, "Received views").

    A message states ``(p, v)`` within ``e_p``, ``e_v`` of the true state at its stamp;
    since then the vehicle has applied some ``|a| <= a_max``, so now its position lies within
    ``r_p = e_p + e_v tau + a_max tau^2 / 2`` of ``p + v tau`` and its velocity within
    ``r_v = e_v + a_max tau`` of ``v`` (and its speed is at most ``v_max``).

    Args:
        positions, velocities: ``(..., N, 2)`` the messages, m, m/s.
        ages: ``(..., N)`` s, the messages' ages ``tau`` (0 for an exact state).
        position_noise, velocity_noise: ``e_p`` m, ``e_v`` m/s: scalars, or arrays broadcasting to ``ages`` (per
            pair: the set filter's radii, or intent's errors, :mod:`ca_env.comms`).
        a_max: ``(..., N)`` or scalar, the senders' bounds, m/s^2.
        v_max: m/s or None (scalar or the senders' ``(..., N)``; not used in the radii).

    Returns:
        ``(centres (..., N, 2), velocities (..., N, 2), r_p (..., N), r_v (..., N))``, m and m/s;
        exact states (age 0 with no noise) get radii 0.
    """
    # The formula lives with the link's model (ca_env.comms), which the set filter uses too.
    return message_sets(positions, velocities, ages, position_noise=position_noise, velocity_noise=velocity_noise,
                        a_max=a_max)


def set_blur(speed, r_p, r_v, a_max, dt, v_max=None):
    """``(blur, top speed)``: how far the true corridor and stopping segment can lie from the believed ones, m.

    The corridor's far end is ``p + f(v)`` with ``f(v) = v dt + v |v| / (2 a)``, whose
    Jacobian has norm at most ``dt + |v| / a``; over the velocity disk of radius ``r_v``
    about ``v`` that is at most ``dt + s / a`` with ``s = min(|v| + r_v, v_max)`` the top
    speed. Both ends move by at most ``r_p + r_v (dt + s / a)``, and the Hausdorff distance
    between two segments is at most the larger end displacement. The stopping segment's end
    ``v / |v| l(|v|)`` has the smaller Lipschitz constant ``s / a + dt / 2``.

    Args:
        speed: ``(...)`` believed speed, m/s; r_p, r_v: ``(...)`` the set's radii, m, m/s.
        a_max: ``(...)`` m/s^2; dt: s; v_max: m/s or None, scalar or ``(...)`` (each vehicle's own limit).
    """
    top = speed + r_v
    if v_max is not None:
        top = np.minimum(top, np.maximum(speed, v_max))
    return r_p + r_v * (dt + top / a_max), top


def compensated_claim(config, *, compensate: bool = True, position_noise: float | None = None,
                      velocity_noise: float | None = None, v_max: float | None = None,
                      non_cooperative=None, treats_non_cooperative: bool = True,
                      coasting: bool = False, intent_kept: bool = True, separate_moving: bool = False) -> str | None:
    """Whether the robust law's safety claim holds under ``config``'s conditions: None if it does, else why not.

    The claim (module docstring, "Received views"): from a start where every pair is
    certified (:func:`certified_start`, on the true states), no pair comes closer than
    ``d_min`` at any time, provided

    1. every vehicle runs the law (no ``non_cooperative`` vehicle), or (module docstring,
       "Non-cooperative vehicles") the env has no communication and sensing conditions, the law
       is given the non-cooperative mask (its ``non_cooperative`` option, which
       :meth:`shield.Shield.for_config` sets; ``treats_non_cooperative``), and the caller
       declares that every non-cooperative vehicle flies a constant velocity (zero nominal
       acceleration; ``coasting``). Then the claim covers every pair with a cooperative
       vehicle, and pairs of two non-cooperative ones are certified only if they never come
       within ``d_min`` (:func:`course_gaps`, which the start must meet instead of
       :func:`certified_start`'s default);
    2. the law compensates (``compensate``) with noise bounds at least the env's
       (``position_noise >= config.position_noise``, ``velocity_noise >= config.velocity_noise``);
    3. the law certifies inputs under the env's speed limits (``v_max`` equal to
       ``config.v_max``, vehicle by vehicle), or the env has none (module docstring, "What each
       vehicle must know": each vehicle's own limit and every vehicle's ``a_max`` exactly; of
       the neighbours' limits an upper bound would do, but the law takes one array for both);
    4. every vehicle holds a message from every other (always: the start exchange of
       :mod:`ca_env.comms`), of any finite age. There is no maximum age: loss and latency
       make ``tau`` grow, the sets grow with it, and a vehicle with stale data sees a
       larger threat, certifies less and brakes more (safety is kept, progress is not);
    5. every position stays within :data:`POSITION_RANGE` (1e5 m) of the origin, where the law's 1e-9 m slack
       covers floating-point rounding. The config does not bound the positions, so this is not checked here: the
       law and :func:`certified_start` refuse positions beyond it (``ValueError``), so an episode that leaves the
       range stops with that error instead of flying on uncertified;
    6. every set the law is handed holds the sender's true state (module docstring, "Received views"). The
       bare messages' sets do under 2. to 4. The link's options keep it so, on two conditions:
       with ``EnvConfig.message_intent`` every sender applies, over the control period from a message's stamp,
       the input that message announces (``intent_kept``: the simulated link attaches the input the core applied,
       so it holds there; on hardware the sender must fly what it broadcast); with ``EnvConfig.view_filter`` the
       link's filter propagates with every sender's true ``a_max`` and the env's noise bounds (it takes them from
       the config, so it holds there), each disk it keeps is then a smallest disk around an intersection of
       sets that each hold the true state (:func:`ca_env.comms.intersect_disks`), and the law takes the view's
       per-pair radii as its noise bounds (:func:`robust_view_law`, :meth:`shield.Shield.filter_view`);
    7. with the law's option ``separate_moving`` (``separate_moving``; :mod:`shield.separation`), every vehicle
       flies a constant input over each step (the env's zero-order hold; the speed limit as in 3.), so that its
       motion and new stopping segment lie in the cone of ``v`` and ``v + a dt`` that the rule tests, and every
       vehicle runs the law (the option is refused with non-cooperative vehicles). Its argument needs nothing
       of the link beyond 6.: the same sets, the same ``blur``.

    Args:
        config: an :class:`ca_env.EnvConfig`.
        compensate: whether the law compensates.
        position_noise, velocity_noise: the bounds the law assumes (default: the env's).
        v_max: the speed limit the law assumes, scalar or per vehicle (default: the env's).
        non_cooperative: the ``(N,)`` mask of vehicles without the law (default: the env's).
        treats_non_cooperative: whether the law is given that mask (its ``non_cooperative`` option).
        coasting: the caller declares that every non-cooperative vehicle's nominal input is zero
            (it flies a constant velocity; at rest it is a static obstacle).
        intent_kept: the caller declares that, with ``EnvConfig.message_intent``, every sender applies the input
            its message announces over the control period from its stamp (condition 6; the simulation does).
        separate_moving: whether the law runs with its ``separate_moving`` option (condition 7).

    Raises:
        ValueError: naming the argument: ``config`` not an :class:`ca_env.EnvConfig`, a noise bound that is not a
            finite number >= 0, a ``v_max`` that is not None, a speed > 0 or one per vehicle, a ``non_cooperative``
            mask that is not one bool per vehicle, or a flag that is not a bool.
    """
    if not isinstance(config, EnvConfig):
        raise ValueError(f"compensated_claim: config must be an ca_env.EnvConfig, got {type(config).__name__}")
    for name, value in (("compensate", compensate), ("treats_non_cooperative", treats_non_cooperative),
                        ("coasting", coasting), ("intent_kept", intent_kept), ("separate_moving", separate_moving)):
        Flag().check(f"compensated_claim: {name}", value)
    Range(0.0, POSITION_LIMIT, low_open=False, high_open=False, none="the env's", unit="m").check(
        "compensated_claim: position_noise", position_noise)
    Range(0.0, VELOCITY_LIMIT, low_open=False, high_open=False, none="the env's", unit="m/s").check(
        "compensated_claim: velocity_noise", velocity_noise)
    try:
        law_limit = _flat_limit(v_max, (config.n_agents,))
    except ValueError as error:
        raise ValueError(f"compensated_claim: {error}") from None
    if non_cooperative is not None:
        values = np.asarray(non_cooperative)
        if values.dtype != bool or values.shape != (config.n_agents,):
            raise ValueError(f"compensated_claim: non_cooperative must be one bool per vehicle, shape "
                             f"({config.n_agents},), got {non_cooperative!r}")
    mask = config.non_cooperative_mask if non_cooperative is None else np.asarray(non_cooperative, dtype=bool)
    conditions = config.has_conditions
    if mask.any():
        count = int(mask.sum())
        if separate_moving:
            return (f"{count} non-cooperative vehicle(s): the separate_moving option's argument (shield.separation) "
                    "needs every vehicle to run the law")
        if conditions:
            return (f"{count} non-cooperative vehicle(s): the guarantee against them needs exact states "
                    "(no communication and sensing conditions)")
        if not treats_non_cooperative:
            return f"{count} non-cooperative vehicle(s) do not run the law, and the law treats them as cooperative"
        if not coasting:
            return (f"{count} non-cooperative vehicle(s) are not declared to fly a constant velocity "
                    "(coasting=True): against another course nothing is guaranteed")
    if conditions and not compensate:
        return "the law does not compensate for the communication and sensing conditions"
    e_p = config.position_noise if position_noise is None else position_noise
    e_v = config.velocity_noise if velocity_noise is None else velocity_noise
    if conditions and (e_p < config.position_noise or e_v < config.velocity_noise):
        return (f"the law assumes noise bounds {e_p:g} m, {e_v:g} m/s below the env's "
                f"{config.position_noise:g} m, {config.velocity_noise:g} m/s")
    if conditions and config.message_intent and not intent_kept:
        return ("the messages announce their senders' inputs (EnvConfig.message_intent) but the senders are not "
                "declared to apply them (intent_kept=False): the sets built on the announced inputs need not hold "
                "the true states")
    limit = config.v_max if v_max is None else v_max
    if config.v_max is not None and not np.array_equal(
            config.v_max_array if law_limit is None else np.broadcast_to(law_limit, (config.n_agents,)), config.v_max_array):
        return f"the law certifies under v_max = {limit} but the env limits the speed to {config.v_max}"
    return None


#: Bytes per receiver-sender pair at the peak of a shielded step on received views (the link's tables
#: included): the peak resident memory of ``ca-eval --scenario random --shield robust --seeds 1
#: --max-steps 20`` with the starmac conditions was 1.93 GB at N = 2,000 and 3.87 GB at 3,000, 386 bytes
#: per added pair (against 103 without the shield: ca_env.comms.LINK_BYTES_PER_PAIR).
VIEW_BYTES_PER_PAIR = 390


def check_view_memory(copies: int, n: int) -> None:
    """``ValueError`` before the work when the law's ``(B, N, N)`` received views of ``copies`` swarms of ``n``
    vehicles cannot fit in this machine's memory (:func:`ca_env.config.check_pair_memory`)."""
    check_pair_memory(copies * n * n, VIEW_BYTES_PER_PAIR,
                      "the robust law's N x N received views (communication and sensing conditions) for {copies} "
                      "cop{plural} of N = {n:,} vehicles", "use fewer vehicles or copies, or no communication conditions",
                      copies=copies, plural="y" if copies == 1 else "ies", n=n)


def robust_view_law(
    positions,
    velocities,
    ages,
    nominal_accelerations,
    *,
    d_min,
    a_max,
    dt,
    position_noise: float = 0.0,
    velocity_noise: float = 0.0,
    compensate: bool = True,
    v_max: float | None = None,
    **options,
) -> ShieldResult:
    """The robust law where each vehicle decides from its own received view (module docstring, "Received views").

    Receivers are a batch axis: row ``(b, i)`` is vehicle i's view of copy b (its own state
    exact, the others' from their last messages), and only vehicle i's pairs are formed in
    it, so the cost is that of the pairs involving each receiver (``O(B N^2)`` array work
    for the views themselves, no loop over vehicles or pairs).

    Args:
        positions, velocities: ``(B, N, N, 2)`` m, m/s, ``[b, i, j]`` what i holds of j.
        ages: ``(B, N, N)`` s.
        nominal_accelerations: ``(B, N, 2)`` m/s^2.
        d_min: m; a_max: ``(B, N)`` m/s^2 (each vehicle knows the others' bounds); dt: s.
        position_noise, velocity_noise: the bounds the law assumes, m and m/s: scalars, or ``(B, N, N)`` one per
            receiver and sender (the set filter's radii, :mod:`ca_env.comms`, with the views' ages 0).
        compensate: treat each neighbour through its set (:func:`neighbour_sets`); False takes
            the messages as exact, current states (for comparison; no claim).
        v_max: the env's speed limit, m/s, or None: a scalar, or one value per vehicle
            (broadcasting to ``(B, N)``); each view takes each sender's own limit.
        **options: the other options of :func:`robust_law`.

    Returns:
        :class:`ShieldResult` over ``(B, N)`` vehicles, with each vehicle's tested regions
        as it believes them (:class:`ViewRegions`).

    Raises:
        ValueError: naming the argument, for views, ages, nominal accelerations, ``a_max`` or ``v_max`` of the
            wrong shape (one value per vehicle, not one broadcast to all), NaN or infinite values, negative ages
            or noise bounds, per-pair noise bounds not of shape ``(B, N, N)``, positions beyond :data:`POSITION_RANGE`, or a removed option; no nominal input is
            passed through on such input.
    """
    check_removed_options(options)
    options = {**_VIEW_DEFAULTS, **options}
    if options["non_cooperative"] is not None and np.any(options["non_cooperative"]):
        raise ValueError("robust law: the non_cooperative option needs exact states; it is not available on "
                         "received views (communication and sensing conditions)")
    positions, velocities, ages, nominal_accelerations, a_max, v_max = _checked_views(
        positions, velocities, ages, nominal_accelerations, a_max, v_max, position_noise, velocity_noise, compensate)
    b, n = positions.shape[:2]
    check_view_memory(b, n)
    senders = np.broadcast_to(a_max[:, None, :], (b, n, n))
    rows = b * n
    diagonal = np.arange(n)
    nominal = np.zeros((b, n, n, 2))
    nominal[:, diagonal, diagonal] = nominal_accelerations
    owners = np.arange(rows) * n + np.tile(diagonal, b)
    if v_max is not None and np.ndim(v_max) > 0:  # per vehicle: in every view, each sender's own limit
        v_max = np.broadcast_to(v_max.reshape(b, n)[:, None, :], (b, n, n))
    blur = rho_speed = radii = None
    if compensate:
        positions, velocities, r_p, r_v = neighbour_sets(positions, velocities, ages, position_noise=position_noise,
                                                         velocity_noise=velocity_noise, a_max=senders, v_max=v_max)
        r_p = r_p.copy()
        r_v = r_v.copy()
        r_p[:, diagonal, diagonal] = 0.0  # own state: exact
        r_v[:, diagonal, diagonal] = 0.0
        blur, rho_speed = set_blur(np.linalg.norm(velocities, axis=-1), r_p, r_v, senders, dt, v_max)
        blur, rho_speed = blur.reshape(-1), rho_speed.reshape(-1)
        radii = r_p.reshape(-1), r_v.reshape(-1)  # the timed certificate's own widening (shield.timed)
    result = _robust(positions.reshape(rows, n, 2), velocities.reshape(rows, n, 2), nominal.reshape(rows, n, 2),
                     d_min=d_min, a_max=senders.reshape(rows, n), dt=dt,
                     v_max=v_max if np.ndim(v_max) == 0 else v_max.reshape(rows, n), owners=owners, blur=blur,
                     rho_speed=rho_speed, radii=radii, **options)
    pick = lambda values: values.reshape((rows * n,) + values.shape[2:])[owners].reshape((b, n) + values.shape[2:])  # noqa: E731
    regions = ViewRegions(result.regions, blur) if isinstance(result.regions, CorridorRegions) else _NO_REGIONS
    return ShieldResult(pick(result.accelerations), pick(result.active), pick(result.threats), pick(result.nominal),
                        regions, engaged=pick(result.engaged))


def _checked_views(positions, velocities, ages, nominal_accelerations, a_max, v_max, position_noise, velocity_noise,
                   compensate):
    """:func:`robust_view_law`'s arguments as float arrays (``a_max`` ``(B, N)``; ``v_max`` None, a float or flat
    ``(B N,)``), or ``ValueError`` naming the argument (that function's "Raises")."""
    arrays = {}
    for name, value in (("positions", positions), ("velocities", velocities), ("ages", ages),
                        ("nominal_accelerations", nominal_accelerations), ("a_max", a_max)):
        arrays[name] = real_array(f"robust_view_law: {name}", value)
    positions = arrays["positions"]
    if positions.ndim != 4 or positions.shape[1] != positions.shape[2] or positions.shape[3] != 2:
        raise ValueError(f"robust_view_law: positions must have shape (B, N, N, 2), got {positions.shape}")
    b, n = positions.shape[:2]
    for name, shape in (("velocities", (b, n, n, 2)), ("ages", (b, n, n)), ("nominal_accelerations", (b, n, 2))):
        if arrays[name].shape != shape:
            raise ValueError(f"robust_view_law: {name} has shape {arrays[name].shape}, expected {shape} for positions "
                             f"of shape {positions.shape}")
    check_positions(positions)
    within_bound("robust_view_law: velocities", arrays["velocities"], VELOCITY_LIMIT, "m/s")
    within_bound("robust_view_law: nominal_accelerations", arrays["nominal_accelerations"], NOMINAL_LIMIT, "m/s^2")
    ages = arrays["ages"]
    if not (np.isfinite(ages).all() and (ages >= 0.0).all()):
        raise ValueError("robust_view_law: ages must be finite and >= 0 s (a message's age), got "
                         f"{float(ages[~(np.isfinite(ages) & (ages >= 0.0))].flat[0])!r}")
    a_max = arrays["a_max"]
    a_max = a_max if a_max.ndim == 0 else _per_vehicle("a_max", a_max, (b, n)).reshape(b, n)
    if not (A_MAX_RANGE[0] <= np.min(a_max) and np.max(a_max) <= A_MAX_RANGE[1]):
        raise ValueError(f"robust_view_law: a_max must be finite, each in [{A_MAX_RANGE[0]:g}, {A_MAX_RANGE[1]:g}] m/s^2")
    for name, value, limit, unit in (("position_noise", position_noise, POSITION_LIMIT, "m"),
                                     ("velocity_noise", velocity_noise, VELOCITY_LIMIT, "m/s")):
        if np.ndim(value) == 0:
            Range(0.0, limit, low_open=False, high_open=False, unit=unit).check(f"robust_view_law: {name}", value)
            continue
        # Per pair: the set filter's radii (ca_env.comms, "Set filter"), one per receiver and sender.
        bounds = real_array(f"robust_view_law: {name}", value)
        if bounds.shape != (b, n, n):
            raise ValueError(f"robust_view_law: {name} has shape {bounds.shape}, expected a scalar or {(b, n, n)} "
                             "(one radius per receiver and sender)")
        if not (np.isfinite(bounds).all() and (bounds >= 0.0).all() and (bounds <= limit).all()):
            raise ValueError(f"robust_view_law: {name} must be finite, each in [0, {limit:g}] {unit}")
    Flag().check("robust_view_law: compensate", compensate)
    return (positions, arrays["velocities"], ages, arrays["nominal_accelerations"],
            np.broadcast_to(a_max, (b, n)), _flat_limit(v_max, (b, n)))


#: The defaults of robust_law's options (taken from its signature, so they are declared once).
_VIEW_DEFAULTS = {name: parameter.default for name, parameter in inspect.signature(robust_law).parameters.items()
                  if parameter.kind is inspect.Parameter.KEYWORD_ONLY and parameter.default is not inspect.Parameter.empty
                  and name != "v_max"}
