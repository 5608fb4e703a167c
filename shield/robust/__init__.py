"""The robust many-vehicle law: stopping-corridor separation (our own design), one package.

Each vehicle keeps its nominal input unless it fails a certificate against a neighbour whose avoid set it is in;
then it takes the certified candidate nearest a right-of-way aim (its nominal direction turned clockwise), or
brakes. From a certified start (:func:`certified_start`: every pair's stopping segments ``d_min`` apart) no pair
comes closer than ``d_min``, every vehicle running the law, on exact states and on received views within the
conditions of :func:`compensated_claim`; pairs outside that invariant recover. The safety argument, the
options and the received-view, recovery and non-cooperative cases are in docs/robust-law.md.

Modules: :mod:`~shield.robust.options` (the options, their checks and coverage), :mod:`~shield.robust.primitives`
(the formulas as numpy ufuncs), :mod:`~shield.robust.compiled` (every numba kernel and the compiled engine),
:mod:`~shield.robust.stopping` and :mod:`~shield.robust.timed` (the two certificates),
:mod:`~shield.robust.law` (:func:`robust_law`), :mod:`~shield.robust.view` (received views),
:mod:`~shield.robust.regions` (what the law tested, to draw).
"""

from __future__ import annotations

from shield.robust.law import robust_law
from shield.robust.options import (CERTIFICATES, ENGINES, FAN, POSITION_RANGE, REMOVED_OPTIONS, SLACK,
                                   RobustOptions, check_positions, check_removed_options)
from shield.robust.primitives import stopping_length, uncertainty_radius
from shield.robust.regions import CorridorRegions, ViewRegions
from shield.robust.stopping import (below_ground, candidate_pairs, certified_gap, certified_start, course_gaps,
                                    stopping_gaps, uncertified_pairs)
from shield.robust.view import (VIEW_BYTES_PER_PAIR, check_view_memory, compensated_claim, neighbour_sets,
                                robust_view_law, set_blur)

__all__ = ["CERTIFICATES", "ENGINES", "FAN", "POSITION_RANGE", "REMOVED_OPTIONS", "SLACK", "VIEW_BYTES_PER_PAIR",
           "CorridorRegions", "RobustOptions", "ViewRegions", "below_ground", "candidate_pairs", "certified_gap",
           "certified_start", "check_positions", "check_removed_options", "check_view_memory", "compensated_claim",
           "course_gaps", "neighbour_sets", "robust_law", "robust_view_law", "set_blur", "stopping_gaps", "stopping_length",
           "uncertainty_radius", "uncertified_pairs"]
