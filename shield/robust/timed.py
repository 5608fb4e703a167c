"""The robust law with a time-aware certificate: ``robust_law(..., certificate="timed")``, the default since
2026-12-24, commit 8aa497a (``certificate="stopping"`` keeps the stopping corridors).

The stopping certificate (:mod:`shield.robust.stopping`, docs/robust-law.md) keeps every pair's *stopping segments*
``d_min`` apart: where two vehicles could each stop is kept apart as sets, whenever they
would get there. Two vehicles crossing each other's path a few seconds apart break it,
so the law overrides traffic that would pass safely (docs/robust-selection.md: its overrides
average about 2 m/s^2 of correction). This certificate keeps the weaker invariant

    T: if both vehicles of a pair brake from now on, they stay at least ``d_min`` apart at every time,

with braking the sampled braking of :func:`ca_env.dynamics.braking_acceleration`. Stopping
segments ``d_min`` apart imply T, so the robust law's certified start
(:func:`shield.robust.certified_start`) is a start in T.

**Certificate.** Vehicle i's input ``c`` passes against j when, for every input
``|u_j| <= a_j`` that j may apply during the step:

* during the step the pair stays ``d_min`` apart: the relative chord from
  ``p_j - p_i`` to ``(p_j + v_j dt) - (p_i + v_i dt + c dt^2 / 2)`` keeps
  ``d_min + a_j dt^2 / 2 + |c| dt^2 / 8`` from the origin (``u_j`` moves j by at most
  ``a_j dt^2 / 2``; the relative parabola sags ``|c| dt^2 / 8`` from its chord);
* from the state after the step, T holds: i's braking from its exact new state against j's
  braking from its state after *coasting*, widened by how far j's braking can lie from that
  reference for any ``u_j``. At time t after the step that is at most
  ``r_j(t) = a_j dt^2 / 2 + a_j dt min(t, T_j)``, ``T_j = (|v_j| + a_j dt) / a_j + dt`` (:func:`tube_radius`): the
  start moves by ``|u_j| dt^2 / 2 <= a_j dt^2 / 2`` and the velocity by ``|e| = |u_j| dt <= a_j dt``, and the
  braking path ``F_t(w) = w/|w| s(|w|, t)`` from velocity ``w`` is Lipschitz in ``w`` with constant
  ``min(t, T_j)`` over the velocities ``|w| <= |v_j| + a_j dt`` (*the tube's bound*, 2026-12-24). Proof:
  ``s(sigma, t)``, the sampled braking's travel from speed ``sigma`` after time ``t``, is a sum over its steps of
  convex non-decreasing functions of ``sigma`` (each step's speeds are ``max(sigma - k a dt, 0)``, and within a
  step the travel ``x tau - min(a, x / dt) tau^2 / 2`` is convex in its start speed ``x``), so it is convex with
  ``s(0, t) = 0``; its slope is at most the time spent moving, ``min(t, sigma / a + dt) <= min(t, T_j)``. The
  Jacobian of ``F_t`` is symmetric with eigenvalues ``s / sigma`` (across the line) and ``ds/dsigma`` (along it),
  and ``0 <= s / sigma <= ds/dsigma`` by convexity, so its norm is ``ds/dsigma <= min(t, T_j)``; along the segment
  from ``v_j`` to ``w`` (split at 0, where ``F_t`` is continuous) ``|F_t(w) - F_t(v_j)| <= min(t, T_j) |e|``.
  (Until 2026-12-24 the direction's change was bounded apart, by Dunkl-Williams, ``|w/|w| - v/|v|| <= 2 |e| /
  (|w| + |v|)``, which gave ``3 a_j dt min(t, T_j)``: three times the growth simulation shows, and at dt = 0.1 a
  band of ``0.11`` m beyond ``d_min`` around a vehicle at rest in which no moving neighbour passed, where the
  validation rows jammed: docs/robust-selection.md, "The timed certificate at dt 0.1".) The induction of
  "Safety" below (the stopping certificate's is docs/robust-law.md, "Why it is safe") uses the tube only through
  this bound, a one-step, sampled-data bound of the kind the paper's Section III margin lacks (docs/paper-notes.md,
  section 4), so it holds as before. T is checked on the braking steps: over each, both
  vehicles move along fixed lines with decelerations at most ``a``, so the relative curve
  keeps within ``(a_i + a_j) dt^2 / 8`` of its chord, and the chord must keep
  ``d_min + (a_i + a_j) dt^2 / 8 + r_j(end of the step)`` from the origin. Past
  :data:`MAX_BRAKING_STEPS` steps (slow braking: a small dt or a_max) what is left of each braking
  lies on the rest of its line (the stopping length bounds the sampled travel), and the two
  rests must keep ``d_min + r_j(T_j)`` apart.

**Safety.** T holds at every sample, by induction over the four cases of a pair: both
inputs certified (each certified against every input of the other, the other's actual one
among them); one certified and the other braking (braking is an input of the disk); both
braking (the pair follows the joint braking from the previous sample, along which T held:
the sampled braking depends on the current state only). In each case the step itself keeps
``d_min`` (certified, or part of the joint braking). So from a start in T, a vehicle that
takes a certified input or brakes never comes within ``d_min`` of another vehicle that does
the same. The bounds are in exact arithmetic; comparisons take the robust law's ``1e-9`` m
slack, as its certificate does.

**Rule.** A vehicle whose own input passes against every neighbour within reach keeps it;
otherwise it takes the certified candidate of the robust law's table closest to its
right-of-way aim (its nominal direction turned ``turn`` clockwise, at full authority; with
``keep_moving``, coasting and braking last), and brakes when none is certified. Ties between certified candidates
are broken as under the stopping certificate (docs/robust-law.md, "Ties"; :func:`shield.robust.primitives.tie_break`,
since 2026-12-24: before, every vehicle took the lowest tied column). The rule only chooses among certified inputs
and braking, so it does not enter the argument below. A vehicle
slower than ``creep_speed`` inside one of the robust law's avoid sets follows that rule even
where its own input passes, as under the stopping certificate. Non-cooperative vehicles: below.

**Recovery** (as under the stopping certificate, docs/robust-law.md, "Recovery"). A pair outside T (a start
inside ``d_min``, a fault) certifies no input, and braking would leave two vehicles at rest inside ``d_min``
there for ever. Such a pair *recovers* (:func:`recovering_pairs`): it is closer than ``d_min + slack``, the
certificate's own threshold (:func:`shield.robust.stopping.certified_gap`; every certificate comparison carries the slack,
so no pair is left between the two), and it is not a pair at least ``d_min`` apart that may still hold T while
its vehicles close. Each of its two vehicles then accepts against the other only the inputs of the recovery
rule (:func:`shield.robust.primitives.recovery_accepts`): with ``u`` the unit vector from the other to itself at the start
of the step and ``w = v . u`` its away speed, the speed along ``u`` after the step must reach
``min(w + a dt / 2, recover_speed)`` (or stay at least ``recover_speed``); a vehicle still closing must push
along ``u`` at full authority, the optimal evasion of eq. (13) (accelerate away from the point of closest
approach, here the current one). Against its other neighbours it still needs the certificate, and it brakes
where no candidate passes; its candidates are the rule's plus a full-authority escape away from its recovering
neighbours, and it aims at its own input (least change).

*Why it never gets closer, and then holds.* (1) Both vehicles at rest or separating (``w >= 0`` along their
``u``, which is the pair's line, opposite for the two): within the step each one's velocity along ``u`` is linear
in time (the input is constant over the step, :func:`ca_env.dynamics.integrate`) and non-negative at both ends,
braking included (it scales the velocity by a factor in ``[0, 1]``), so each one's position along ``u`` does not
decrease, and the distance, at least the gap along ``u``, which equals the distance at the start of the step, does
not decrease during the step. At the next sample the pair is still at rest or separating, so by induction the
distance never decreases while it recovers; the away speed grows by at least ``a dt / 2`` a step up to
``recover_speed``, so the distance reaches ``d_min + slack`` in bounded time. (2) There the pair holds T: both
separating, joint braking keeps each position along ``u`` non-decreasing for all later times (same argument), so
the pair stays at least its current distance apart, at least ``d_min``. From there it no longer recovers: the
certificate, or braking, keeps T by the induction of "Safety"; a pair in T that comes within ``d_min + slack``
without closing recovers again under (1), which never brings it closer, and one that closes keeps certifying or
braking, which keeps T. (3) The other pairs of a
recovering vehicle: its input is certified against each of them, or it brakes, so "Safety" covers them as before.
(4) A pair already closing inside ``d_min`` pushes apart at full authority, but may lose more distance before it
turns: recovery, as under the stopping certificate, is argued only for pairs at rest or separating. With received
views a pair recovers only when it is closer than the threshold for every state the sets allow (its distance plus
both position radii), and only without uncertainty (radii 0) may it recover from ``d_min`` to ``d_min + slack``.

**Separating from rest** (option ``separate``, off by default; both engines, exact states and received views, in the
plane and in space; since 2026-12-24). Recovery starts below ``d_min + slack``, but the in-step clearance asks
``d_min + a_j dt^2 / 2 + |c| dt^2 / 8`` from the current relative position, so two vehicles at rest between the two
(2.001 m for ``d_min = 2``) certify no input and stay braked for ever. As under the stopping certificate
(docs/robust-law.md, "Separating from rest") a vehicle i exactly at rest (``v_i = 0``; braking stops exactly) may also
take, against a neighbour j, an input ``a`` that moves it straight away from everything j's stopping segment can be:
``u . (p_i - q) >= blur_j + slack`` for ``u = a / |a|`` and both ends ``q`` of j's believed stopping segment (the
stopping certificate's primitive, :func:`shield.robust.compiled.separates_kernel`, in space ``separates_d_kernel``;
``blur_j`` is :func:`shield.robust.set_blur`'s, 0 on exact states). The test is linear in ``q`` and j's true stopping
segment ``Sigma_j`` lies within ``blur_j`` of the believed one, so ``u . (p_i - q) >= 0`` for every ``q`` of
``Sigma_j``. Such an input passes against j where the certificate's own test fails.

*Why T holds.* With i at rest, i's braking is to stay at ``p_i`` and j's runs along the whole of ``Sigma_j`` (the
sampled braking moves along the line of j's velocity to the segment's far end), so for this pair T is exactly
``dist(p_i, Sigma_j) >= d_min``. Every point ``x`` of i's motion over the step (``p_i + a t^2 / 2``: the input is
constant over the step, speed limit included) and of its braking after it (along its velocity ``a dt``) is
``p_i + s u``, ``s >= 0``, so for every ``q`` of ``Sigma_j``
``|x - q|^2 = |p_i - q|^2 + 2 s u . (p_i - q) + s^2 >= |p_i - q|^2 >= d_min^2``. Pair by pair, by what j does in the
same step (the induction of "Safety"):

1. j applies an input certified against i (its own input passes, or a candidate): j's certificate covers every input
   of i's disk over the step, i's among them, and T after it, as before;
2. j brakes: during the step j is on ``Sigma_j`` and i on its ray, so the pair keeps ``d_min``; after it j's new
   stopping segment is the rest of ``Sigma_j`` and i's braking stays on its ray, so joint braking from the next
   sample keeps ``d_min`` at every time: T holds;
3. j separates from i too: j is at rest (``Sigma_j = {p_j}``); with ``w = (p_i - p_j) / |p_i - p_j|`` each one's
   motion and braking lie on its own ray with ``u_i . w >= 0`` and ``u_j . w <= 0`` (each test against the other's
   position, with blur against every position the other's set allows), so
   ``|x_i - x_j| >= (x_i - x_j) . w >= |p_i - p_j| >= d_min`` at every time of the step and of the joint braking
   after it: T holds;
4. j recovers from i: then i recovers from j too (:func:`recovering_pairs` is symmetric) and takes the recovery
   rule's inputs against it, not this rule's; "Recovery" covers the pair.

So T holds at every sample and ``d_min`` in every step, as in "Safety". The rule only adds inputs that a vehicle at
rest may take against a neighbour; which one it takes is the choice of "Rule", unchanged, and braking stays the
fallback. The argument uses dot products, the triangle inequality and the sampled braking's line only, so it holds in
any D (the half-space through ``p_i`` normal to ``u`` in place of the half-plane), with the D twin of the test. On
received views i's own state is exact and case 2 needs only the Hausdorff bound ``blur_j``, the one the stopping
certificate's rule uses, from the same sets. Not with non-cooperative vehicles (refused: a coasting j is no braking
j). tests/test_timed_separate.py checks cases 2 and 3 against simulation at the edge (from 1e-6 m to 3 mm beyond
``d_min``; inputs that the test refuses there come within ``d_min``). *Engines*: the numpy engine ORs the primitive's
answer into the certificate's for every pair whose vehicle is at rest, before recovery's answers replace a recovering
pair's; the compiled front calls the same kernel; the choice takes a ``(Q, C)`` table of the primitive's answers
computed once, in numpy, for both engines (as recovery's), and a pair that the coasting pre-test rules out no longer
rules out every candidate of a vehicle with a separating candidate against it.

**Separating while moving** (option ``separate_moving``, off by default; both engines, exact states and received
views, in the plane and in space; since 2026-12-24). Under the stopping certificate any vehicle may take an input whose
motion cone points away from everything a threat's stopping segment can be (:mod:`shield.separation`, "The test":
:func:`shield.robust.compiled.cone_separates_kernel`): every point ``x`` of i's motion over the step and of its new
stopping segment has ``(x - p_i) . (p_i - q) >= 0`` for every ``q`` of ``Sigma_j``, so
``dist(x, Sigma_j) >= dist(p_i, Sigma_j)``. That argument closes with ``dist(p_i, Sigma_j) >= d_min``, which ``S``
gives; T does not (a moving i may be nearer than ``d_min`` to a part of ``Sigma_j`` that j reaches only after i has
gone). So under this certificate the input passes against j when the cone test passes *and* i's position is at least
``d_min + blur_j + slack`` from j's whole believed stopping segment (the segment distance from ``p_i``, the law's
primitive; then at least ``d_min`` from the true ``Sigma_j``). *Why T holds*, by what j does in the same step:

1. j applies an input certified against i: it covers every input of i's disk, as before;
2. j brakes: j is on ``Sigma_j`` during the step and on the rest of it after, i's motion and its braking after the
   step (on its new stopping segment) are in the cone, so every distance is at least
   ``dist(p_i, Sigma_j) >= d_min``: the step keeps ``d_min`` and T holds at the next sample;
3. j separates from i too (by this rule, or from rest by ``separate``): ``p_j`` lies in ``Sigma_j`` and ``p_i`` in
   ``Sigma_i``, so both tests give ``(x_i - p_i) . w >= 0 >= (x_j - p_j) . w``, ``w = (p_i - p_j) / |p_i - p_j|``, for
   every point of both motions and both new stopping segments, at any two times, so
   ``|x_i - x_j| >= |p_i - p_j| >= d_min`` (``p_j`` is a point of ``Sigma_j``) during the step and along the joint
   braking after it: T holds;
4. j recovers from i: then i recovers from j too and takes the recovery rule's inputs against it.

As for ``separate``, the rule only adds inputs, the choice and braking are unchanged, the argument is
dimension-free (the D twins of the primitives), received views need only ``blur_j`` (i's own state is exact), and
non-cooperative vehicles are refused. Not built: a timed check along the cone's extreme trajectories, which would
pass inputs whose position is nearer than ``d_min`` to a part of ``Sigma_j`` that j reaches late.
tests/test_timed_separate.py checks cases 2 and 3 against simulation at the edge (1e-6 m to 3 mm beyond ``d_min``).
*Engines*: as for ``separate``, with every vehicle allowed to separate; the compiled front calls the same two
kernels (the segment distance, then the cone test), in the same order.

**Non-cooperative vehicles** (option ``non_cooperative``: exact states, both engines, in the plane and in space;
since 2026-12-24). A vehicle j that does not run the law breaks the case "both braking": it flies on. As under the stopping
certificate (docs/robust-law.md, "Non-cooperative vehicles") a cooperative vehicle then takes the whole avoidance of
a j on a known course, here the one :func:`shield.robust.compensated_claim` declares (``coasting``): j keeps its
velocity (zero input). For a cooperative i and a non-cooperative j the invariant is

    T_j: if i brakes from now on and j keeps its velocity, they stay at least ``d_min`` apart at every time

(pairs of two cooperative vehicles keep T; two non-cooperative ones are the start's, :func:`shield.robust.course_gaps`).
A start of :func:`shield.robust.certified_start` with the mask is in T_j: i's braking lies on its stopping segment,
j's coasting on its ray ``R_j``, and the two are ``d_min`` apart. The certificate is the one above with j's authority
0 (``a_j = 0``: a vehicle no input moves, whose braking is its coasting; :func:`timed_law` passes the non-cooperative
vehicles' ``a_max`` as 0 to the test, the same scalar primitives on both engines):

* during the step j moves exactly along ``p_j + v_j t``: the chord keeps ``d_min + |c| dt^2 / 8`` (no
  ``a_j dt^2 / 2``, as the stopping certificate's in-step clearance for a non-cooperative j);
* after the step j's reference, its coasting, is exact: the tube is 0 (:func:`tube_radius` with ``a = 0``), and over
  each braking step the relative curve's acceleration is i's alone, at most ``a_i``: its chord keeps
  ``d_min + a_i dt^2 / 8``;
* j's braking has no end: past the measured steps, or once i has stopped, what is left is the rest of i's braking
  segment against the rest of j's ray ``{q + v_j t, t >= 0}`` (``q``: j's position after the measured steps), which
  must keep ``d_min`` apart. The distance to the ray is :func:`shield.robust.compiled.ray_gap_kernel`: the ray drawn by
  :func:`shield.robust.compiled.ray_end_kernel` (the stopping certificate's, one formula) past the projection of
  both ends of the segment on it, where the ray's nearest point to the segment lies (for each point of the segment
  the nearest point of the ray is its clamped projection, and the projection is linear along the segment);
* the early pass: every later relative position is a point of j's ray less a point of i's braking segment, a convex
  set that holds every chord between two of them, so once the ray keeps the largest clearance
  ``d_min + a_i dt^2 / 8`` from i's braking segment every later check passes (in place of the disk of the remaining
  brakings, which j's unbounded coasting has no radius for).

*Safety.* By the induction of "Safety", for a pair of a cooperative i and a non-cooperative j in two cases. i applies
a certified input: it was certified against j's exact motion over the step (j coasts), and T_j from the exact states
after it. i brakes: the pair follows i's braking and j's coasting from the previous sample, along which T_j held (the
sampled braking depends on the current state only, and j's coasting goes on along the same line at the same
speed), the step included. j decides nothing (its output is its nominal). So from a certified start with the mask,
no pair with a cooperative vehicle comes within ``d_min``, as long as every non-cooperative vehicle keeps its
velocity. *Recovery* is as above: a j at rest or separating keeps its away speed (it coasts), so its position along
``u`` does not decrease, and (1) and (2) hold for the pair as for two cooperative vehicles (at ``d_min`` plus the
slack, i's braking and j's coasting both keep their positions along ``u`` non-decreasing: T_j holds); a j closing
inside ``d_min`` is not argued, as (4). *Reach*: a non-cooperative vehicle's reach is its ray's,
:func:`shield.robust.compiled.ray_length` (as under the stopping certificate), so every vehicle of its batch row is a
candidate partner of it (``O(N)`` pairs each); a non-cooperative vehicle is never the deciding end of a pair.

*What it covers less than the stopping certificate.* That certificate's argument holds for any j whose ray at every
sample lies inside its previous one (slowing or speeding along it without reversing, untested); T_j is timed, and
a j that speeds up or slows down along its ray is somewhere else at a given time than its coasting, so only a
constant velocity is covered (what ``coasting`` declares and what is tested). *Not covered*: a j that turns or
accelerates (a Pursuer: no guarantee, as under the stopping certificate), received views (refused by
:func:`shield.robust.robust_view_law`), and ``separate`` and ``separate_moving`` (refused with non-cooperative
vehicles, as under the stopping certificate: their case 2 needs a braking j).

*In space* (dim 3). The argument measures Euclidean distances between points, chords, segments and a ray, and uses
that j's coasting stays on its line at its speed and that a point of j's ray less a point of i's braking segment
ranges over a convex set: nothing names a coordinate, so it holds in any D as stated ("In D dimensions", below). The
D twins of the test and of the probe (:func:`shield.robust.compiled.timed_pass_d_kernel`,
:func:`~shield.robust.compiled.timed_probe_d_kernel`) take the ``a_j = 0`` case in the planar kernels' order: the
tube 0 (:func:`tube_radius`, ``a = 0``), the in-step clearance without ``a_j dt^2 / 2`` and the braking steps' chords
with ``a_i dt^2 / 8`` (the same scalar clearances with ``a_j = 0``), the early pass against the ray
(:func:`shield.robust.compiled.ray_gap_d_kernel`: the planar ray gap with the D segment distance and the stopping
certificate's ``ray_end_d_kernel``), no early pass by the ball of the remaining brakings, the loop left once i has
stopped, and the rest of i's braking against the rest of j's ray past the measured steps; in the probe j's travel
is ``k v_j dt`` (no rest). A non-cooperative vehicle's reach is :func:`shield.robust.compiled.ray_length_d`'s; with the
ground plane only the cooperative vehicles keep it (a non-cooperative one decides nothing). Both engines run these
kernels, so they are bit-identical (tests/test_timed_noncoop_three_d.py: the twin against simulation and against
the planar kernel, fuzzed states and whole episodes on both engines, 0 violations from certified starts).

**Received views** (:func:`shield.robust.robust_view_law`: the communication and sensing conditions
of :mod:`ca_env.comms`). Vehicle i knows its own state exactly and j's only as a believed state
``(p, v)``: j's true one lies within ``r_p`` of ``p`` and ``r_v`` of ``v``
(:func:`shield.robust.neighbour_sets`). Against that belief the certificate takes j's reference
from the believed coasting ``p + v dt`` and widens by what the true state can change: over the
step j's true motion lies within ``r_p + r_v dt + a_j dt^2 / 2`` of ``p + v t``, so the in-step
clearance grows by ``r_p + r_v dt``; after it, j's true start lies within
``r_p + r_v dt + a_j dt^2 / 2`` of the reference and its velocity within ``|e| <= a_j dt + r_v``,
so the braking bound above gives the tube
``r_j(t) = a_j dt^2 / 2 + a_j dt min(t, T_j) + r_p + r_v dt + r_v min(t, T_j)`` with
``T_j = (|v| + r_v + a_j dt) / a_j + dt`` (:func:`tube_radius`; the tube's bound on the segment from the believed
velocity to the true one after the step, ``|e| <= a_j dt + r_v``, every speed on it at most ``|v| + r_v + a_j dt``).
Then i's certified input keeps
``d_min`` against every true state of j's set and every input of j, the true one among them, so
the induction above carries over: T is a property of the true states, and joint braking follows the
true states from where T held. As under the stopping certificate the claim needs every vehicle to run
the compensated law with the env's bounds (:func:`shield.robust.compensated_claim`); only the
receiver of each view decides in it.

**Engines.** ``engine="compiled"`` runs the certificate as numba loops
(:func:`shield.robust.compiled.timed_certified` and :func:`~shield.robust.compiled.timed_choice`): each
test stops at its first failing check, or passes early once the disk that the two brakings' remaining
lengths leave around the current relative position keeps the largest clearance still to check (every
later relative position lies in it, the stopping length bounding the sampled travel), and skips the chords of the
braking steps that lie in the disk, around the last relative position, that their travel can reach and that keeps the
largest clearance. An overriding vehicle tries its candidates in the order of their cost, taking the first certified
one and then, of those tied with it, the one the tie-break prefers, as :func:`shield.robust.primitives.tie_break` over
all of them does; it tries none against a pair that no input can pass (told from its
coasting: any input's step ends within ``a_i dt^2 / 2`` of coasting's and its braking within its own tube
:func:`tube_radius` of coasting's braking, so a coasting chord that misses its clearance by more fails for every
input), tests each candidate first at the braking step where coasting came closest to failing, and tries first the
neighbour that failed the last candidate. These change which checks run and in what order, not their answer
in exact arithmetic (the bounds they rest on hold with margins far above rounding; the applied inputs stayed
bit-identical over 100 recorded states of ``random``, N = 200, and in tests/test_timed.py).

**In D dimensions** (dim 3; docs/robust-law.md, "In D dimensions"). Every bound above is one of the Euclidean norm
between points, lines and segments, none of the plane, so the certificate and its argument hold in any D as stated:

* *the tube's bound* (the planar proof used the plane only through the Jacobian): ``F_t(w) = w/|w| s(|w|, t)`` has
  the Jacobian ``(s / sigma) (I - w w^T / |w|^2) + (ds/dsigma) w w^T / |w|^2``, symmetric, with the eigenvalue
  ``s / sigma`` on the ``D - 1`` directions across the line and ``ds/dsigma`` along it. The convexity argument is on
  the speed ``sigma`` alone, so its norm is ``ds/dsigma <= min(t, T_j)`` in any D; the segment from ``v_j`` to ``w``
  meets 0 only where the two are opposite on one line, where ``F_t`` is continuous, as in the plane. So the tube
  ``r_j(t)`` is the same (:func:`tube_radius`, one primitive for every D);
* *the sags and the step*: a curve whose acceleration is at most ``A`` stays within ``A dt^2 / 8`` of its chord, and
  an input of the ball ``|u| <= a`` moves a step's end at most ``a dt^2 / 2``, in any D; each braking moves along
  the fixed line of its velocity, so over a braking step the relative curve keeps within ``(a_i + a_j) dt^2 / 8`` of
  its chord, and the rests are segments, as in the plane;
* *the engines' shortcuts*: the disks of "Engines" (the early pass, the skipped chords, the coasting pre-test's
  Hausdorff bound) are balls of the same radii;
* *recovery* is measured along ``u``, one-dimensional; *received views*' sets are balls (:mod:`ca_env.comms`), so the
  widening is the same; *candidate pairs*: a pair within reach in space is within reach on the horizontal
  projection, where the sweep runs (:func:`shield.robust.compiled.candidate_pairs_d`).

What changes is how points are stored and which candidates the rule draws. Points are real ``(M, D)`` vectors; the
test and the probe are D-dimensional twins of the planar kernels (:func:`shield.robust.compiled.timed_pass_d_kernel`,
:func:`~shield.robust.compiled.timed_probe_d_kernel`: the same checks in the same order, every bound from the same
scalar kernels: the tube, the clearances :func:`~shield.robust.compiled.timed_during_kernel` and
:func:`~shield.robust.compiled.timed_braking_clearance_kernel`, the braking's speeds and advances, the stopping
length; the vector formulas from the D-dimensional primitives). The candidates are the stopping certificate's in space:
the right-of-way aim in the heading's frame and the fan on the sphere (:data:`shield.robust.options.FAN_SPACE`). The
rule only chooses among certified inputs and braking, so the fan does not enter the argument. Both engines call the
same D-dimensional kernels (the numpy engine through their generalized ufuncs, :data:`shield.robust.primitives.SPACE`;
the compiled engine through the planar loops' own source run over the D twins, so the planar loops' machine code is
unchanged), so they are bit-identical in space as in the plane (tests/test_timed_three_d.py).

**The ground plane** (option ``ground``, dim 3; docs/robust-law.md, "The ground plane"). As under the stopping
certificate every vehicle also keeps its own invariant ``G_i``, "its stopping segment lies at or above the plane":
its input, threatened or not, must pass the ground certificate (the step's parabola and the stopping segment after
it at or above ``ground`` plus the slack: :func:`shield.robust.primitives.keeps_ground`, the stopping certificate's
own test), and a vehicle outside ``G_i`` recovers upward by the pair rule with the ground in the other's place. An
applied input passes both the ground's certificate and this one against every neighbour, else the vehicle brakes.
*Safety*: the two invariants are kept apart. ``G_i`` holds at every sample by the stopping certificate's induction
(a certified input keeps the step and the new segment above the plane; braking moves along the old segment, whose
sub-segment is the new one). T holds by the induction of "Safety" above, whose cases need only that each vehicle
applies an input certified against its neighbours or brakes; the ground only removes candidates, and braking, the
fallback of both, keeps both. So from a start in T with every ``G_i`` (:func:`shield.robust.certified_start`,
:func:`shield.robust.below_ground`) no pair comes within ``d_min`` and no centre goes below the plane, sampled or
not. The candidates get the climb column ``a (0, 0, 1)``; a candidate that fails the ground's test gets an infinite
cost, so that neither engine takes it (the test is computed once, in numpy, for both).

**A vertical speed limit** (option ``v_max_z``, dim 3; docs/robust-law.md, "A vertical speed limit"; both engines,
exact states and received views; since 2026-12-24). The env flies ``speed_limited`` under the cylinder
``|v_xy| <= v_max``, ``|v_z| <= v_max_z``: the projection of ``v + a dt`` onto a convex set, then onto the ball
``|a| <= a_max``, so the applied input is constant over the step and in the ball, and braking from inside the
cylinder (``v`` scaled by a factor in ``[0, 1)``) is never changed. The argument above uses of the inputs only that:
j's unknown input is some ``|u_j| <= a_j`` constant over the step (the tube's bound, with the speed after the step at
most ``|v_j| + a_j dt``), joint braking is the sampled braking, and i's certified input is the one that flies. So the
certificate needs no change; what changes is that i certifies what flies: its own input comes limited by the
env's rule (:func:`shield.robust.law.run_law`, ``speed_limited`` with ``v_max_z``) and its candidates by the cylinder's
limit (:func:`shield.robust.primitives.candidate_table` with ``limit_z``: ``shield.robust.compiled.limited_box_d_kernel``,
one source for both engines), as under the stopping certificate. On received views the receiver's own state is
exact, so the same holds for its inputs; a sender's set stays the ball of :func:`shield.robust.neighbour_sets` (the
cylinder only cuts its inputs down), and this certificate's widening uses the radii and the believed speed only, no
top speed, so it holds as it is; ``separate``'s ``blur_j`` takes the cylinder's largest speed
``hypot(v_max_j, v_max_z)`` as the senders' top speed (:func:`shield.robust.robust_view_law`), as under the stopping
certificate. Recovery accepts the candidates as they fly; where the cylinder keeps a vehicle from building its away
speed no candidate is accepted and it brakes (liveness, not safety, as under the stopping certificate).

**One source.** The test of one input against one neighbour (:func:`shield.robust.compiled.timed_pass_kernel`),
the coasting pre-test and probe (:func:`~shield.robust.compiled.timed_probe_kernel`) and the tube
(:func:`~shield.robust.compiled.tube_kernel`) are scalar primitives, which the compiled loops call and the numpy
engine calls as ufuncs of the same functions (:data:`shield.robust.primitives.PRIMITIVE`): :func:`timed_certified`
and :func:`timed_probes`. The numpy engine answers every candidate with them, a pair that the pre-test rules out
failing all of them, and takes :func:`shield.robust.primitives.tie_break` of the certified costs; the compiled one
tries the candidates in the order of their cost until the first certified one and those tied with it are known.
The candidates and their costs are computed once, in numpy,
for both, except in the compiled engine's common case (the plane, exact states, no ground:
:func:`shield.robust.compiled.timed_rule`, since 2026-12-24), where the whole rule is one compiled pass that builds
the heading, the candidate table and the recovery and separation tables vehicle by vehicle from the same scalar
primitives in the same order as :func:`shield.robust.primitives.candidate_table` and this module's numpy steps. The
compiled choice also skips the probe and the tests of a pair that the broad phase
(:func:`shield.robust.compiled.timed_certain_kernel`) shows every input to pass, and the test stops as soon as its
answer is decided (:data:`shield.robust.compiled.CERTAIN_MARGIN`) and answers its loop from closed forms of the
brakings where they are sure of it (:func:`shield.robust.compiled.rough_tail_kernel`, since 2026-12-25); neither
changes an answer (tests/test_timed_broad_phase.py, since 2026-12-24). The probe takes coasting's braking in closed
form too (since 2026-12-25): it calls a pair blocked only where the chord misses by more than the rounding that
parts those numbers from the test's (:func:`shield.robust.compiled.closed_form_error_kernel`), and its step, which
only orders the checks, is the first of the smallest margin. In the plane it also fails, before any exact test, the
candidates that a rough check of the probe's chord and the disk fails (:func:`shield.robust.compiled.rough_probe_row`,
vector code, since 2026-12-25), and its common case neither draws the candidates of a vehicle that a probe shows
blocked nor costs those that the rough check fails; these change no answer either. So the two engines give bit-identical outputs
(tests/test_robust_compiled.py: whole episodes, and the compiled rule against the numpy steps on fuzzed states), and
``NUMBA_DISABLE_JIT=1`` runs the same source as plain Python.

Points are complex ``x + iy`` in the plane and real ``(M, D)`` vectors in space; arrays are flat over ``B`` batch rows
of ``n`` vehicles (``M = B n``).
"""

from __future__ import annotations

import numpy as np

from shield.robust.compiled import (candidate_pairs, candidate_pairs_d, ray_length, ray_length_d, right_of_way_turn,
                                     timed_choice)
from shield.robust.compiled import timed_certified as compiled_timed_certified
from shield.robust.compiled import timed_rule as compiled_timed_rule
from shield.robust.options import FAN, FAN_SPACE, SLACK, Decision, RobustOptions, aim_coefficients
from shield.robust.primitives import (PLANE, PRIMITIVE, candidate_table, direction, keeps_ground, points_of,
                                      recovery_accepts, rescue_column, right_of_way_heading, stopping_length, tie_break,
                                      uncertainty_radius)
from shield.robust.regions import NO_REGIONS


def braking_travel(speed: np.ndarray, a_max: np.ndarray, dt: float, steps: int) -> np.ndarray:
    """``(..., steps + 1)``: the distance covered after ``k = 0 .. steps`` steps of the sampled braking, m.

    The speed after ``k`` steps is ``max(speed - k a dt, 0)`` and each step covers the mean of its end speeds times
    ``dt`` (the deceleration is constant over a step): the primitives ``PRIMITIVE["braking_speed"]`` and
    ``PRIMITIVE["braking_advance"]`` that :func:`shield.robust.compiled.timed_pass_kernel` sums, in its order, so
    the same bits.

    Args:
        speed, a_max: ``(...)`` m/s and m/s^2; dt: s; steps: braking steps to count.
    """
    k = np.arange(steps + 1)
    sigma = PRIMITIVE["braking_speed"](speed[..., None], a_max[..., None] * dt, k)
    travel = np.zeros(sigma.shape)
    np.cumsum(PRIMITIVE["braking_advance"](sigma[..., :-1], sigma[..., 1:], dt), axis=-1, out=travel[..., 1:])
    return travel


def tube_radius(t, speed, a_max, dt: float, r_p=0.0, r_v=0.0):
    """``r(t) = a dt^2 / 2 + a dt min(t, T)``, ``T = (|v| + a dt) / a + dt``: how far a vehicle's braking after any
    one input can lie from its braking after coasting, ``t`` s after that step, m (module docstring, "Certificate":
    the braking path is ``min(t, T)``-Lipschitz in the velocity). With a believed state, true within ``r_p`` m and
    ``r_v`` m/s (received views), from the believed one's coasting: ``+ r_p + r_v dt + r_v min(t, T)``,
    ``T = (|v| + r_v + a dt) / a + dt`` (module docstring, "Received views").

    Args:
        t: s after the step (``inf``: the whole braking); speed: ``|v|``, m/s; a_max: m/s^2; dt: s;
        r_p, r_v: m and m/s, the believed state's radii (0: exact).
    """
    return PRIMITIVE["tube"](t, speed, a_max, dt, r_p, r_v)


def _unit(vectors: np.ndarray, points=PLANE) -> np.ndarray:
    """Unit vectors (points of ``points``), 0 for 0 (:func:`shield.robust.primitives.direction` with no threshold)."""
    return direction(vectors, 0.0, points)[0]


def timed_certified(src, dst, inputs, position, velocity, a_max, dt: float, d_min: float, slack: float,
                    steps: int, r_p=None, r_v=None, probe=0) -> np.ndarray:
    """``(Q, C)`` bool: whether input ``inputs[q, c]`` of vehicle ``src[q]`` passes the certificate against ``dst[q]``.

    The test of one input against one neighbour is one scalar primitive
    (:func:`shield.robust.compiled.timed_pass_kernel`, as the ufunc ``PRIMITIVE["timed_pass"]``), which the compiled
    loops call too: both engines compute the same numbers and stop at the same check (module docstring, "Engines").

    Args:
        src, dst: ``(Q,)`` flat indices of the directed pairs.
        inputs: ``(Q, C)`` complex, m/s^2 (already on the disk and speed-limited); in space ``(Q, C, D)`` real.
        position, velocity, a_max: the flat state: ``(M,)`` complex in the plane, ``(M, D)`` real in space (then the
            primitive is :func:`shield.robust.compiled.timed_pass_d_kernel`, as a generalized ufunc).
        steps: braking steps to check one by one (:func:`braking_steps`); what is left of both brakings after
            them is checked whole, as the distance between the rest of each one's line.
        r_p, r_v: ``(M,)`` m and m/s, how far each vehicle's true position and velocity can lie from the given
            ones (received views: ``dst``'s, ``src``'s own being exact), or None (exact states).
        probe: ``(Q, 1)`` int or 0: a braking step whose chord is checked first (:func:`timed_probes`); it changes
            which check fails first, not the answer.
    """
    rp_j, rv_j = (0.0, 0.0) if r_p is None else (r_p[dst][:, None], r_v[dst][:, None])
    return points_of(position)["timed_pass"](position[src][:, None], velocity[src][:, None], a_max[src][:, None],
                                             position[dst][:, None], velocity[dst][:, None], a_max[dst][:, None], rp_j,
                                             rv_j, inputs, dt, d_min, slack, steps, probe)


def timed_probes(src, dst, position, velocity, a_max, dt: float, d_min: float, slack: float, steps: int, r_p=None,
                 r_v=None) -> np.ndarray:
    """``(Q,)`` int64: per directed pair, -1 where coasting shows that no input of ``src`` can pass against ``dst``
    (module docstring, "Engines"), else the braking step where coasting came closest to failing (the ``probe`` of
    :func:`timed_certified`). The scalar primitive :func:`shield.robust.compiled.timed_probe_kernel`, as the
    compiled loop calls it (in space its D twin, :func:`~shield.robust.compiled.timed_probe_d_kernel`)."""
    rp_j, rv_j = (0.0, 0.0) if r_p is None else (r_p[dst], r_v[dst])
    return points_of(position)["timed_probe"](position[src], velocity[src], a_max[src], position[dst], velocity[dst],
                                              a_max[dst], rp_j, rv_j, dt, d_min, slack, steps)


def reach(speed: np.ndarray, a_max: np.ndarray, dt: float, r_p=0.0, r_v=0.0) -> np.ndarray:
    """How far a vehicle can get from its position over one step of any input and the braking after it,
    plus its tube ``r(T)``, m. Every relative position of a pair under any inputs lies in the disk of radius
    ``reach_i + reach_j`` (less the tubes) around ``p_j - p_i``, and so does every chord between two of them: a
    pair farther apart than ``d_min + reach_i + reach_j`` passes the certificate with any inputs. ``r_p``, ``r_v``:
    a believed state's radii (:func:`tube_radius`), in the tube; the believed coasting and braking it is drawn
    around are shorter than the exact vehicle's step and braking taken here."""
    stopping = stopping_length(speed + a_max * dt, a_max, dt)
    # The step and the braking after it; the whole tube; its own share of the curvature term and the slack.
    return (speed * dt + a_max * (0.5 * dt * dt) + stopping + tube_radius(np.inf, speed, a_max, dt, r_p, r_v)
            + a_max * (dt * dt / 8.0) + 1e-6)


#: The most braking steps measured one by one; beyond them the rest of each braking is checked as a whole
#: (its segment, time-agnostic), which bounds the work where braking takes many steps (a small dt, or a
#: small a_max: 128 steps cover braking from 10.9 m/s at a_max = 1.7 m/s^2 and dt = 0.05 s; at 64, the
#: fastest pursuers of the leaderboard's rows were cut short, with a little more correction there).
MAX_BRAKING_STEPS = 128


def braking_steps(speeds: np.ndarray, a_max: np.ndarray, dt: float) -> int:
    """Braking steps to measure: until every vehicle of ``speeds`` (m/s; their bounds ``a_max``) has stopped, at
    most :data:`MAX_BRAKING_STEPS`."""
    if speeds.size == 0:
        return 1
    return int(min(np.max(np.ceil(speeds / (a_max * dt))) + 2, MAX_BRAKING_STEPS))


def recovering_pairs(src, dst, position, velocity, d_min: float, slack: float, r_p=None):
    """``(Q,)`` bool: which directed pairs ``src -> dst`` recover instead of certifying (module docstring, "Recovery").

    A pair recovers when its distance (plus ``r_p`` of both ends with received views) is below ``d_min + slack``,
    the certificate's own threshold (:func:`shield.robust.stopping.certified_gap`), except a pair at least ``d_min`` apart
    that may still hold T: one whose vehicles close on each other (either's velocity along the line between them
    below ``-slack``), or any with uncertain states (``r_p > 0``). Symmetric: ``dst -> src`` recovers with it.

    Args:
        src, dst: ``(Q,)`` flat indices; position, velocity: ``(M,)`` complex, or ``(M, D)`` real, m and m/s.
        d_min: m; slack: m (and m/s for the closing test); r_p: None or ``(M,)`` m.
    """
    points = points_of(position)
    away = position[src] - position[dst]
    gap = points["modulus"](away)
    spread = 0.0 if r_p is None else r_p[src] + r_p[dst]
    if r_p is not None:
        gap = gap + spread
    recover = gap < d_min + slack
    kept = recover & (gap >= d_min)
    if kept.any():
        u = _unit(away, points)
        closing = (points["along"](velocity[src], u) < -slack) | (points["along"](velocity[dst], u) > slack)
        kept &= closing | (np.asarray(spread) > 0.0)
    return recover & ~kept


def timed_law(position, velocity, steer, a_max, v_max, n: int, *, d_min: float, dt: float, turn: float,
              keep_moving: bool, creep_speed: float, fan: np.ndarray, slack: float, engine: str = "numpy",
              owners=None, radii=None, recover_speed: float = 0.5, ground=None, free=None, separate: bool = False,
              blur=None, v_max_z=None, separate_moving: bool = False):
    """The rule of the module docstring on flat arrays: complex points in the plane, real ``(M, D)`` ones in space.

    Args:
        position, velocity: ``(M,)`` complex, m and m/s, ``M = B n``; in space ``(M, D)`` real.
        steer: each vehicle's own input (projected and speed-limited), m/s^2, shaped as ``velocity``.
        a_max: ``(M,)`` m/s^2; v_max: None, a scalar or ``(M,)`` m/s.
        n: vehicles per batch row; d_min: m; dt: s; turn: rad; keep_moving: as in the robust law.
        fan: the candidate directions (``shield.robust.options.FAN``; in space ``FAN_SPACE``); slack: m.
        engine: ``"numpy"`` or ``"compiled"``: the certificate's form (module docstring, "Engines").
        owners: received views: ``(R,)`` flat indices, the one vehicle of each receiver row that decides (the
            others are its beliefs); None for exact states.
        radii: received views: ``(r_p, r_v)``, each ``(M,)`` m and m/s, how far each believed state can be from the
            true one (0 for the owners' own); None for exact states or uncompensated views.
        recover_speed: m/s, the away speed a recovering vehicle builds up to (module docstring, "Recovery").
        ground: None, or in space the altitude of the ground plane every vehicle keeps, m (module docstring, "The
            ground plane").
        free: None, or the non-cooperative vehicles ``(M,)`` bool, on exact states (module docstring,
            "Non-cooperative vehicles"): they fly ``steer``, and the others certify against them coasting.
        separate: a vehicle exactly at rest may also take an input that moves it straight away from everything a
            neighbour's stopping segment can be (module docstring, "Separating from rest").
        blur: received views: ``(M,)`` m, how far each believed stopping segment can lie from the true one
            (:func:`shield.robust.set_blur`), for ``separate`` and ``separate_moving``; None for exact states.
        v_max_z: None, or in space the env's vertical speed limit, m/s: the candidates are limited by the cylinder
            ``|v_xy| <= v_max``, ``|v_z| <= v_max_z`` as the env flies them (module docstring, "A vertical speed
            limit"; ``steer`` comes limited so already).
        separate_moving: any vehicle may also take an input whose motion over the step and new stopping segment point
            away from everything a neighbour's stopping segment can be, where its position is at least ``d_min`` from
            all of it (module docstring, "Separating while moving").

    Returns:
        ``(result, active, threats)``: the applied inputs (shaped as ``steer``), where they differ from
        ``steer`` ``(M,)`` bool, and the neighbours against which ``steer`` fails ``(M,)`` int.
    """
    points = points_of(position)  # the plane's complex primitives, or space's generalized ufuncs
    if engine == "compiled" and points.dim == 2 and radii is None and owners is None and ground is None:
        # The steps below, as one compiled call (the same primitives in the same order: the same bits).
        return compiled_timed_rule(position, velocity, steer, a_max, v_max, n, d_min=d_min, dt=dt, slack=slack,
                                   recover_speed=recover_speed, creep_speed=creep_speed, max_steps=MAX_BRAKING_STEPS,
                                   turn=turn, fan=fan, keep_moving=keep_moving, free=free, separate=separate,
                                   separate_moving=separate_moving)
    m = position.shape[0]
    # The authority each vehicle is certified against: a non-cooperative one has none (its braking is its coasting).
    authority = a_max if free is None else np.where(free, 0.0, a_max)
    result = steer.copy()
    threats = np.zeros(m, dtype=np.int64)
    at_rest = None  # with separate (separate_moving): (M,) bool, the vehicles at rest (every one), which may separate
    if separate or separate_moving:
        at_rest = np.ones(m, dtype=bool) if separate_moving else (
            velocity == 0.0 if points.dim == 2 else (velocity == 0.0).all(axis=-1))
        stop_end = points["segment_end"](position, velocity, stopping_length(points["modulus"](velocity), a_max, dt))
        margin = np.zeros(m) if blur is None else blur

    def separates(src, dst, inputs):
        """Whether ``inputs`` (``(P,)`` or ``(P, C)`` points) of the directed pairs ``src -> dst`` move the vehicle
        away from everything the neighbour's stopping segment can be: at rest straight away (the stopping
        certificate's primitive :func:`shield.robust.compiled.separates_kernel`, in space ``separates_d_kernel``),
        with ``separate_moving`` its motion cone (:func:`shield.robust.compiled.cone_separates_kernel`, in space
        ``cone_separates_d_kernel``) from a position at least ``d_min`` plus the blur and the slack from the whole
        segment (module docstring, "Separating while moving"); False where ``src`` may not separate."""
        wide = points.leading(inputs) > 1
        lift = (lambda values: values[:, None]) if wide else (lambda values: values)  # noqa: E731
        ok = np.zeros(inputs.shape[:2] if wide else inputs.shape[:1], dtype=bool)
        rows = np.flatnonzero(at_rest[src])
        if rows.size:
            i, j = src[rows], dst[rows]
            if separate_moving:
                clear = points["segment_distance"](position[i], position[i], position[j], stop_end[j]) >= (
                    d_min + margin[j] + slack)
                ok[rows] = lift(clear) & points["cone_separates"](
                    lift(position[i]), lift(velocity[i]), inputs[rows], dt, lift(position[j]), lift(stop_end[j]),
                    lift(margin[j]), slack)
            else:
                ok[rows] = points["separates"](lift(position[i]), inputs[rows], lift(position[j]), lift(stop_end[j]),
                                               lift(margin[j]), slack)
        return ok

    def accepts(pairs, inputs):
        """Whether ``inputs`` (``(P,)`` or ``(P, C)`` points) of the recovering directed pairs ``pairs`` pass recovery."""
        i, j = src[pairs], dst[pairs]
        return recovery_accepts(position[i] - position[j], velocity[i], a_max[i], inputs, i < j, dt, recover_speed,
                                slack, points)

    speed = points["modulus"](velocity)
    r_p, r_v = (None, None) if radii is None else radii
    reaches = reach(speed, a_max, dt) if radii is None else reach(speed, a_max, dt, r_p, r_v)
    if free is not None:  # a non-cooperative vehicle's reach is its ray's (module docstring)
        ray = (ray_length if points.dim == 2 else ray_length_d)(position, reaches, float(d_min))
        reaches = np.where(free, ray, reaches)
    search = candidate_pairs if points.dim == 2 else candidate_pairs_d
    k, l = search(position, reaches, np.arange(m) // n if m > n else None, d_min)
    src, dst = np.concatenate([k, l]), np.concatenate([l, k])
    if free is not None:  # a non-cooperative vehicle decides nothing
        deciding = ~free[src]
        src, dst = src[deciding], dst[deciding]
    if owners is not None:  # only the receiver decides in its row; the others are beliefs
        deciding = np.zeros(m, dtype=bool)
        deciding[owners] = True
        src, dst = src[deciding[src]], dst[deciding[src]]
    if src.size == 0 and ground is None:
        return result, np.zeros(m, dtype=bool), threats
    recovering = recovering_pairs(src, dst, position, velocity, d_min, slack, r_p)
    if not recovering.any():
        recovering = None
    steps = braking_steps(speed[src] + a_max[src] * dt, a_max[src], dt)
    certified = timed_certified if engine == "numpy" else compiled_timed_certified  # the same primitive
    passes = certified(src, dst, steer[src][:, None], position, velocity, authority, dt, d_min, slack, steps, r_p,
                       r_v)[:, 0]
    if at_rest is not None:  # it also passes where it separates (module docstring, "Separating from rest")
        passes |= separates(src, dst, steer[src])
    if recovering is not None:
        rows = np.flatnonzero(recovering)
        passes[rows] = accepts(rows, steer[src[rows]])
    fails = ~passes
    threats = np.bincount(src[fails], minlength=m)
    active = threats > 0
    if creep_speed > 0:
        # The robust law's creep rule, on its own avoid sets (docs/robust-law.md): a vehicle nearly at rest inside one
        # follows the right-of-way rule even where its own input passes, so that a jam keeps turning.
        length = PRIMITIVE["corridor_length"](speed, a_max, dt)  # the corridor's, as in shield.robust.stopping
        rho = uncertainty_radius(speed, a_max, dt)
        end = points["segment_end"](position, velocity, length)
        inside = points["segment_distance"](position[src], end[src], position[dst], end[dst]) < (
            d_min + rho[src] + rho[dst])
        active |= (np.bincount(src[inside], minlength=m) > 0) & (speed < creep_speed)
    grounding = None  # (M,) bool, the vehicles that recover from the ground, with a ground
    if ground is not None:
        # Every vehicle keeps the ground, threatened or not, as under the stopping certificate (module docstring, "The
        # ground plane"): its input's step and the stopping segment after it stay above the plane.
        stop_end = points["segment_end"](position, velocity, stopping_length(speed, a_max, dt))
        grounding = PRIMITIVE["ground_recovering"](position[:, 2], stop_end[:, 2], velocity[:, 2], ground, slack)
        coast_end = points["coast_end"](position, velocity, dt)

        def grounded(src, inputs):
            """Whether ``inputs`` of vehicles ``src`` (broadcastable against their leading axes) keep the ground."""
            middle = points["step_end"](coast_end[src], inputs, dt)
            end = points["step_stop"](middle, velocity[src], inputs, a_max[src], dt)
            return keeps_ground(position, velocity, a_max, src, inputs, middle, end, dt, ground, grounding[src],
                                recover_speed, slack)

        deciding = np.arange(m) if owners is None else owners  # in receiver rows only the receiver decides
        if free is not None:  # a non-cooperative vehicle decides nothing (it flies its nominal)
            deciding = deciding[~free[deciding]]
        active[deciding] |= ~grounded(deciding, steer[deciding])
    if not active.any():
        return result, active, threats
    vehicles = np.flatnonzero(active)
    slot = np.full(m, -1)
    slot[vehicles] = np.arange(vehicles.size)
    mine = active[src]
    src, dst = src[mine], dst[mine]
    owner = slot[src]
    a = a_max[vehicles]
    base = steer[vehicles]
    brake = points["brake"](velocity[vehicles], a, dt)
    heading = right_of_way_heading(base, a, velocity, vehicles, owner, src, dst, position, points)
    if points.dim == 2:
        desired = PRIMITIVE["scaled"](a, heading, right_of_way_turn(turn))
    else:  # the aim in the heading's frame, as under the stopping certificate (docs/robust-law.md, "In D dimensions")
        desired = points["turned"](a, heading, aim_coefficients(right_of_way_turn(turn)))
    if recovering is not None:
        recovering = recovering[mine]
    # As under the stopping certificate (shield.robust.primitives.rescue_column).
    rescue = rescue_column(recovering, owner, src, dst, position, vehicles.size, points)
    rescuing = None if rescue is None else rescue[0]
    # The robust law's candidate table (shield.robust.primitives.candidate_table), each vehicle's own speed limit
    # as the compiled loops take it (-1: none).
    limit = -1.0 if v_max is None else (v_max if np.ndim(v_max) == 0 else v_max[vehicles][:, None])
    candidates, cost = candidate_table(base, heading, desired, brake, a, velocity[vehicles], limit, dt, fan,
                                       keep_moving, rescue, points, climb=ground is not None,
                                       least_change=None if grounding is None else grounding[vehicles],
                                       limit_z=v_max_z)
    if ground is not None:  # a candidate that leaves the ground's certificate is never taken (both engines)
        cost = np.where(grounded(vehicles[:, None], candidates), cost, np.inf)
    rows = None if rescuing is None else np.flatnonzero(recovering)
    accepted = None if rows is None else accepts(rows, candidates[owner[rows]])
    # With separate (separate_moving): (Q, C) whether each candidate separates its vehicle from the pair's neighbour.
    parted = None if at_rest is None else separates(src, dst, candidates[owner])
    if engine == "compiled":
        choice = timed_choice(vehicles, candidates, cost, owner, dst, position, velocity, authority, dt, d_min, slack,
                              steps, r_p, r_v, rows, accepted, n=n, separating=parted)
        found = choice >= 0
    else:
        # What the compiled loop answers, for every candidate: a pair that coasting shows no input can pass fails
        # them all, the others are tested from the braking step where coasting came closest to failing.
        probe = timed_probes(src, dst, position, velocity, authority, dt, d_min, slack, steps, r_p, r_v)
        ok = timed_certified(src, dst, candidates[owner], position, velocity, authority, dt, d_min, slack, steps, r_p,
                             r_v, np.maximum(probe, 0)[:, None]) & (probe >= 0)[:, None]
        if parted is not None:
            ok |= parted
        if rows is not None:
            ok[rows] = accepted
        count = candidates.shape[1]
        failures = np.bincount((owner[:, None] * count + np.arange(count)).ravel(), weights=(~ok).ravel(),
                               minlength=vehicles.size * count).reshape(vehicles.size, count)
        safe = failures == 0
        choice, found = tie_break(np.where(safe, cost, np.inf), a, vehicles % n)
    chosen = candidates[np.arange(vehicles.size), choice]
    result[vehicles] = points.where(found, chosen, brake)
    changed = result != steer
    return result, (changed if points.dim == 2 else changed.any(axis=-1)), threats


class TimedCertificate:
    """The time-aware certificate (module docstring): :class:`shield.robust.options.Certificate` by
    :func:`timed_law`, in either engine."""

    name = "timed"

    def decide(self, position, velocity, steer, a_max, v_max, n: int, *, d_min: float, dt: float,
               options: RobustOptions, free=None, owners=None, blur=None, rho_speed=None, radii=None) -> Decision:
        """The rule of the module docstring on the flat state (:class:`shield.robust.options.Certificate`), in the
        plane or in space (module docstring, "In D dimensions"); ``free``, the non-cooperative vehicles, on exact
        states only (module docstring, "Non-cooperative vehicles"), and the sets' ``radii`` replace the corridors'
        ``blur`` and ``rho_speed``."""
        fan = FAN if position.dtype.kind == "c" else FAN_SPACE  # the plane's fan, or the sphere's (dim 3)
        result, active, threats = timed_law(position, velocity, steer, a_max, v_max, n, d_min=d_min, dt=dt,
                                            turn=options.turn, keep_moving=options.keep_moving,
                                            creep_speed=options.creep_speed, fan=fan, slack=SLACK,
                                            engine=options.engine, owners=owners, radii=radii,
                                            recover_speed=options.recover_speed, ground=options.ground, free=free,
                                            separate=options.separate, blur=blur, v_max_z=options.v_max_z,
                                            separate_moving=options.separate_moving)
        return Decision(result, active, threats, NO_REGIONS)
