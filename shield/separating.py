"""The law ``robust-separating``: the robust law with its option ``separate_moving`` always on (issue 24).

A separately named law, so that it has its own leaderboard and envelope rows while the default ``robust``
law stays as it is (a switching filter whose golden digests do not move). It is :func:`shield.robust.robust_law`
(and on received views :func:`shield.robust.robust_view_law`) with ``separate_moving=True``: besides the inputs
the robust law certifies, any vehicle, moving or not, may take an input whose whole motion over the step and
whose new stopping segment point away from every threat's stopping segment (:mod:`shield.separation`, "The
motion cone"). That is what keeps a swarm moving on a real link, where the compensated sets grow with each
message's age and the robust law alone parks the vehicles a few centimetres outside ``d_min``.

**A switching filter still.** The rule only widens the set of inputs a vehicle may keep: a nominal input is
left alone unless it fails both the certificate and the motion-cone test (``fails &= ~separates`` in
:mod:`shield.robust.stopping`), and where it fails both, the law picks its input among the candidates as the
robust law does. It does not correct before a boundary, so the issue's clause for laws that correct earlier
does not apply; its guarantee is the certificate's: every input it applies is certified or passes the
motion-cone test, whose safety argument is :mod:`shield.separation`, "Why it is safe".

Its claim (:func:`separating_claim`) is :func:`shield.robust.compensated_claim` with its condition 7 (every
vehicle flies a constant input over each step, and every vehicle runs the law); it fails closed where the
option's argument is not covered: non-cooperative vehicles, with one ``ValueError`` line (under the timed certificate
the rule also needs the vehicle ``d_min`` from the threat's whole stopping segment: :mod:`shield.robust.timed`,
"Separating while moving"). Both engines run it, with bit-identical outputs
(``engine="compiled"``: :func:`shield.robust.compiled.cone_separates_kernel`, the one source of the rule), in the
plane and in space (dim 3: :func:`shield.robust.compiled.cone_separates_d_kernel`; :mod:`shield.separation`, "In D
dimensions"; measured on the STARMAC link in docs/three-d.md).
Options: those of the robust law but ``separate`` (the cone rule at rest is that rule) and ``separate_moving``
(always on).

**Its certificate stays the stopping one.** The robust law's default certificate is the timed one since
2026-12-24, commit 8aa497a; this law's default stays ``certificate="stopping"`` (``certificate="timed"`` is accepted). Its rule is
the motion-cone argument of :mod:`shield.separation`, which closes with the stopping invariant ``S``; under the timed
certificate the rule also asks the vehicle ``d_min`` plus the blur from the threat's whole believed stopping segment
(:mod:`shield.robust.timed`, "Separating while moving"), a narrower rule, and this law exists to keep swarms moving on
real links, where the blur is large. Every figure of this law (its leaderboard and envelope rows, docs/three-d.md) was
measured under the stopping certificate; the timed variant has not been measured on them.
"""

from __future__ import annotations

import inspect
from typing import Any

from shield.robust import compensated_claim, robust_law, robust_view_law

#: The law's name in the registry (:mod:`shield.registry`).
NAME = "robust-separating"
#: Options of the robust law that this law fixes: ``separate_moving`` on, and ``separate`` (which it implies).
FIXED_OPTIONS = ("separate", "separate_moving")
#: This law's default certificate (module docstring, "Its certificate stays the stopping one").
CERTIFICATE = "stopping"


def _refuse_fixed(where: str, options: dict[str, Any]) -> None:
    fixed = sorted(name for name in options if name in FIXED_OPTIONS)
    if fixed:
        raise ValueError(f"{where}: option(s) {fixed} are fixed by the law {NAME!r} (separate_moving is always on); "
                         f"use the law 'robust' to set them")


def robust_separating_law(positions, velocities, nominal_accelerations, *, d_min, a_max, dt, **options):
    """The robust law with ``separate_moving=True`` (module docstring); shapes, units and options as
    :func:`shield.robust.robust_law` except ``separate`` and ``separate_moving``.

    A switching filter: the nominal is kept unless it fails both the certificate and the motion-cone test.
    Safety: :mod:`shield.separation`, "Why it is safe".

    Raises:
        ValueError: an option this law fixes or does not take (naming it), or any error of the robust law.
    """
    _refuse_fixed(NAME, options)
    unknown = sorted(set(options) - set(_OPTION_NAMES))
    if unknown:
        raise ValueError(f"shield law {NAME!r}: unexpected keyword option(s) {unknown}; accepted: "
                         f"{', '.join(sorted(_OPTION_NAMES))}")
    options.setdefault("certificate", CERTIFICATE)
    return robust_law(positions, velocities, nominal_accelerations, d_min=d_min, a_max=a_max, dt=dt,
                      separate_moving=True, **options)


_ROBUST_SIGNATURE = inspect.signature(robust_law)
# The signature the registry reads (LawSpec.accepted_options): the robust law's, less the options fixed here, with
# this law's default certificate.
robust_separating_law.__signature__ = _ROBUST_SIGNATURE.replace(parameters=[
    p.replace(default=CERTIFICATE) if name == "certificate" else p
    for name, p in _ROBUST_SIGNATURE.parameters.items() if name not in FIXED_OPTIONS])
_OPTION_NAMES = tuple(name for name, p in robust_separating_law.__signature__.parameters.items()
                      if p.kind is p.KEYWORD_ONLY and name not in ("d_min", "a_max", "dt"))


def robust_separating_view_law(positions, velocities, ages, nominal_accelerations, *, d_min, a_max, dt, **options):
    """:func:`shield.robust.robust_view_law` with ``separate_moving=True``: the law on received views
    (``(B, N, N, 2)`` views, ``(B, N, N)`` ages in s; the rest as there).

    Raises:
        ValueError: an option this law fixes, or any error of the robust view law.
    """
    _refuse_fixed(NAME, options)
    options.setdefault("certificate", CERTIFICATE)
    return robust_view_law(positions, velocities, ages, nominal_accelerations, d_min=d_min, a_max=a_max, dt=dt,
                           separate_moving=True, **options)


def separating_claim(config, **conditions: Any) -> str | None:
    """Whether this law's safety claim holds under ``config``: :func:`shield.robust.compensated_claim` with its
    condition 7 (the ``separate_moving`` option's argument, :mod:`shield.separation`): every vehicle flies a
    constant input over each step and every vehicle runs the law. None if it holds, else why not.

    Args:
        config: an :class:`ca_env.EnvConfig`.
        **conditions: the other keyword arguments of :func:`shield.robust.compensated_claim`.

    Raises:
        ValueError: ``separate_moving`` given (it is always on here), or any error of ``compensated_claim``.
    """
    if "separate_moving" in conditions:
        raise ValueError(f"separating_claim: separate_moving is always on for the law {NAME!r} (condition 7); "
                         "do not pass it")
    return compensated_claim(config, separate_moving=True, **conditions)
