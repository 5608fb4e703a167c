"""A shield law written outside the package (docs/user-laws.md): brake when a neighbour is near."""

import numpy as np

from ca_env.config import Range
from shield import LawSpec, ShieldResult


def brake_law(positions, velocities, nominal_accelerations, *, d_min, a_max, dt, radius=4.0):
    """Brake as hard as allowed while any other vehicle is within ``radius`` m; else fly the nominal.

    positions, velocities, nominal_accelerations: (..., N, 2) in m, m/s, m/s^2; a_max: (..., N) m/s^2.
    """
    gaps = positions[..., :, None, :] - positions[..., None, :, :]  # (..., N, N, 2)
    distance = np.hypot(gaps[..., 0], gaps[..., 1])
    n = positions.shape[-2]
    distance[..., np.arange(n), np.arange(n)] = np.inf  # not one's own neighbour
    near = (distance < radius).sum(axis=-1)  # (..., N) neighbours within radius
    speed = np.hypot(velocities[..., 0], velocities[..., 1])
    a = np.broadcast_to(a_max, speed.shape)
    # Opposite to the velocity, no harder than stops the vehicle within one step.
    brake = -velocities * (np.minimum(a, speed / dt) / np.maximum(speed, 1e-12))[..., None]
    accelerations = np.where((near > 0)[..., None], brake, nominal_accelerations)
    return ShieldResult.from_accelerations(accelerations, nominal_accelerations, a_max, threats=near)


#: The same law with its option checked: radius in (0, 100] m.
BRAKE = LawSpec(brake_law, options={"radius": Range(0.0, 100.0, low_open=True, high_open=False, unit="m")})

#: A spec whose function lacks the law's arguments (for the error tests).
BAD_SPEC = LawSpec("brake_law:not_a_signature")

#: Not a law (for the error tests).
NOT_A_LAW = 3


def bad_output_law(positions, velocities, nominal_accelerations, *, d_min, a_max, dt):
    """A broken law: NaN accelerations (the package must refuse them, not pass them on)."""
    shape = positions.shape[:-1]
    nan = np.full(positions.shape, np.nan)
    return ShieldResult(nan, np.ones(shape, dtype=bool), np.zeros(shape, dtype=int), nominal_accelerations)


def not_a_signature(positions, velocities):
    """A function without the law's arguments (for the error tests)."""
    return positions
