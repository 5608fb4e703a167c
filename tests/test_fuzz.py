"""Fuzzing every public entry point: a call either succeeds with finite outputs within
bounds, or raises ``ValueError`` -- never another exception type, never a NaN.

Entry points: ``EnvConfig(...)``, ``SwarmCore.reset`` / ``SwarmEnv.reset`` options,
``SwarmEnv.step`` actions, and ``filter_accelerations`` (inputs and options of every law).
"""

import dataclasses
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import ca_env
from ca_env import EnvConfig, SwarmCore
from ca_env.config import (
    A_MAX_RANGE, D_MIN_RANGE, DT_RANGE, FIELD_RANGES, NOMINAL_LIMIT, POSITION_LIMIT, VELOCITY_LIMIT, Flag, OneOf, PerVehicle, Range,
)
from ca_env.dynamics import pairwise_distances
from ca_env.observation import OBSERVATION_LIMIT
from shield import filter_accelerations
from shield.filter import LAW_OPTIONS, LAWS

SETTINGS = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# --- value strategies ---------------------------------------------------------------------------

junk = st.one_of(
    st.none(), st.booleans(), st.text(max_size=3), st.complex_numbers(max_magnitude=10.0),
    st.lists(st.floats(allow_nan=False, width=32), max_size=2), st.just(np.nan), st.just(object()),
    st.integers(-(10**400), 10**400), st.just(np.float32(1.5)), st.just(np.int64(3)), st.just(np.bool_(True)),
)
any_float = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
    st.sampled_from([0.0, -0.0, 1e-320, 1e-6, 1e6, 1e9, 1e154, 1e300, -1.0, math.inf, -math.inf, math.nan]),
)
anything = st.one_of(any_float, st.integers(-5, 10**6), junk)


def mostly(valid, bad, odds: int = 5):
    """``valid`` about ``odds`` times in ``odds + 1``, else ``bad``: most calls get far enough to run."""
    # sampled_from draws about uniformly (integers lean toward 0) and shrinks to the first: valid
    return st.sampled_from([True] * odds + [False]).flatmap(lambda ok: valid if ok else bad)


def in_range(spec: Range):
    """Values ``spec`` accepts (floats, or ints for an integer range; None where allowed)."""
    if spec.integer:
        values = st.integers(int(spec.low), int(min(spec.high, spec.low + 50)))
    else:
        low = None if spec.low == -math.inf else spec.low
        high = None if spec.high == math.inf else spec.high
        values = st.floats(low, high, exclude_min=spec.low_open and low is not None,
                           exclude_max=spec.high_open and high is not None,
                           allow_infinity=spec.high == math.inf and not spec.high_open, allow_nan=False)
    return st.one_of(st.none(), values) if spec.none is not None else values


def finite(array) -> bool:
    return bool(np.all(np.isfinite(np.asarray(array, dtype=float))))


def check_start_state(core: SwarmCore, config: EnvConfig) -> None:
    """What a successful reset guarantees: finite, bounded, at least d_min apart."""
    assert finite(core.positions) and finite(core.velocities) and finite(core.goals)
    assert np.abs(core.positions).max() <= POSITION_LIMIT and np.abs(core.goals).max() <= POSITION_LIMIT
    assert np.abs(core.velocities).max() <= VELOCITY_LIMIT
    if config.n_agents > 1:
        assert pairwise_distances(core.positions).min() >= config.d_min
    assert np.isfinite(core.observe()).all()


# --- EnvConfig ----------------------------------------------------------------------------------

VALID_FIELDS = {
    **{name: in_range(spec) for name, spec in FIELD_RANGES.items()},
    "scenario": st.sampled_from(sorted(ca_env.SCENARIOS)),
    "n_agents": st.one_of(st.none(), st.integers(1, 70)),
    "a_max": st.one_of(in_range(Range(*A_MAX_RANGE, low_open=False, high_open=False)),
                       st.lists(st.floats(*A_MAX_RANGE), min_size=8, max_size=8)),
    "terminate_on_collision": st.booleans(),
    "terminate_on_all_goals": st.booleans(),
    "scenario_params": st.just({}),
    "render_mode": st.sampled_from([None, "rgb_array", "human"]),
    "start_check": st.sampled_from(["error", "warn", "off"]),
    "task": st.sampled_from(["goal", "search"]),
    # Valid for task "search" (a ValueError with task "goal", which takes none).
    "task_params": st.one_of(st.just({}), st.fixed_dictionaries({}, optional={
        "n_targets": st.integers(1, 16), "bearing_noise": st.floats(1e-3, 0.5), "n_particles": st.integers(16, 4000),
        "sensing_period": st.integers(1, 50), "credit": st.sampled_from(["team", "agent"]),
        "detection_range": st.one_of(st.none(), st.floats(0.1, 1e3)),
        "field_of_view": st.one_of(st.none(), st.floats(1e-3, 2 * np.pi)), "detection_probability": st.floats(1e-3, 1.0),
        "negative_information": st.booleans(), "target_motion": st.floats(0.0, 10.0),
    })),
    "observe_received_view": st.booleans(),
    "view_filter": st.booleans(),
    "message_intent": st.booleans(),
    "dim": st.sampled_from([2, 3]),
    # Valid with dim 3 only (a ValueError with dim 2, which has no vertical axis).
    "v_max_z": st.one_of(st.none(), st.floats(1e-3, 1e3)),
    "d_min_z": st.one_of(st.none(), st.floats(0.1, 10.0)),  # dim 3 only, like v_max_z
    "non_cooperative": st.one_of(st.integers(0, 2), st.lists(st.booleans(), min_size=8, max_size=8)),
    "v_max": st.one_of(in_range(Range(0.0, math.inf, low_open=True, high_open=True, none="no speed limit")),
                       st.lists(st.floats(1e-3, 1e3), min_size=8, max_size=8)),
}
BAD_FIELDS = {
    "scenario_params": st.one_of(
        st.dictionaries(st.sampled_from(["spacing", "radius", "rings", "speed", "angle_deg", "nope"]), anything, max_size=2),
        junk,
    ),
    "a_max": st.one_of(anything, st.lists(anything, max_size=9), st.tuples(anything, anything)),
    "v_max": st.one_of(anything, st.lists(anything, max_size=9), st.tuples(anything, anything)),
    "start_check": st.one_of(st.just("ERROR"), anything),
    "dim": st.one_of(st.sampled_from([0, 1, 4, 2.0, True, "3"]), anything),
    "task": st.one_of(st.just("Search"), anything),
    "task_params": st.one_of(
        st.dictionaries(st.sampled_from(["n_targets", "bearing_noise", "n_particles", "credit", "field_of_view",
                                         "detection_probability", "negative_information", "nope"]), anything,
                        max_size=2),
        junk,
    ),
}


@st.composite
def config_kwargs(draw):
    by_name = {f.name: f for f in dataclasses.fields(EnvConfig)}
    assert set(VALID_FIELDS) == set(by_name), "a new EnvConfig field needs a fuzzing strategy here"
    names = draw(st.lists(st.sampled_from(sorted(by_name)), unique=True, max_size=6))
    return {name: draw(mostly(VALID_FIELDS[name], BAD_FIELDS.get(name, anything), odds=3)) for name in names}


def _config_or_value_error(kwargs):
    try:
        return EnvConfig(**kwargs)
    except ValueError:
        return None


@SETTINGS
@given(kwargs=config_kwargs())
def test_env_config_accepts_only_valid_fields(kwargs):
    config = _config_or_value_error(kwargs)
    event("ValueError" if config is None else "built")
    if config is None:
        return
    for name, accepted in (("d_min", Range(*D_MIN_RANGE, low_open=True, high_open=False)),
                           ("dt", Range(*DT_RANGE, low_open=False, high_open=False))):
        assert accepted.accepts(getattr(config, name)), name
    for name in ("terminate_on_collision", "terminate_on_all_goals", "observe_received_view", "view_filter",
                 "message_intent"):
        assert type(getattr(config, name)) is bool
    for name in ("goal_tolerance", "position_scale", "velocity_scale", "reward_progress", "reward_goal",
                 "penalty_separation", "penalty_effort"):
        value = getattr(config, name)
        assert type(value) is float and math.isfinite(value) and value >= 0, name
    assert type(config.n_agents) is int and config.n_agents >= 1
    assert type(config.max_steps) is int and config.max_steps >= 1
    assert config.v_max is None or type(config.v_max) in (float, tuple)
    if config.v_max is not None:
        limits = config.v_max_array
        assert limits.shape == (config.n_agents,) and np.all(np.isfinite(limits) & (limits > 0))
    assert config.sensing_radius > 0 and not math.isnan(config.sensing_radius)
    assert np.all((config.a_max_array >= A_MAX_RANGE[0]) & (config.a_max_array <= A_MAX_RANGE[1]))
    assert config.start_check in ("error", "warn", "off")
    for name in ("broadcast_period", "latency", "packet_loss", "position_noise", "velocity_noise"):
        value = getattr(config, name)
        assert type(value) is float and math.isfinite(value) and value >= 0, name
    assert config.packet_loss <= 1
    mask = config.non_cooperative_mask
    assert mask.shape == (config.n_agents,) and mask.dtype == bool
    assert type(config.dim) is int and config.dim in (2, 3)
    assert config.v_max_z is None or (type(config.v_max_z) is float and config.v_max_z > 0 and config.dim == 3)
    assert config.d_min_z is None or (type(config.d_min_z) is float and config.d_min_z > 0 and config.dim == 3)
    assert config.separation_radius >= config.d_min
    assert EnvConfig(**config.to_dict()) == config


# --- reset: scenario parameters and options -----------------------------------------------------


@st.composite
def scenario_configs(draw):
    name = draw(st.sampled_from(sorted(ca_env.SCENARIOS)))
    scenario = ca_env.SCENARIOS[name]
    dim = draw(st.sampled_from([2, 3]))
    accepted = {**scenario.params, **(scenario.params_3d if dim == 3 else {})}
    names = draw(st.lists(st.sampled_from(sorted(accepted)), unique=True, max_size=3))
    params = {name: draw(mostly(in_range(accepted[name]) if hasattr(accepted[name], "low") else st.booleans(),
                                anything, odds=2)) for name in names}
    n = draw(st.one_of(st.none(), st.integers(1, 12)))
    d_min = draw(st.sampled_from([0.5, 2.0, 20.0]))
    return dict(scenario=name, n_agents=n, d_min=d_min, scenario_params=params, dim=dim)


@SETTINGS
@given(kwargs=scenario_configs(), seed=st.integers(0, 3))
def test_scenario_reset_is_valid_or_raises_value_error(kwargs, seed):
    config = _config_or_value_error(kwargs)
    if config is None or config.n_agents > 100:
        return
    core = SwarmCore(config)
    try:
        core.reset(seeds=[seed])
    except ValueError:
        event("ValueError at reset")
        return
    event("valid start")
    check_start_state(core, config)


SPREAD = np.array([[0.0, 0.0], [50.0, 0.0], [0.0, 50.0]])


def _array_value(key):
    valid = {
        "positions": st.builds(lambda scale, shift: SPREAD * scale + shift, st.floats(0.01, 1e6),
                               st.floats(-1e8, 1e8)),
        "velocities": st.lists(st.lists(st.floats(-1e6, 1e6), min_size=2, max_size=2), min_size=3, max_size=3),
        "goals": st.lists(st.lists(st.floats(-1e9, 1e9), min_size=2, max_size=2), min_size=3, max_size=3),
    }.get(key, anything)
    bad = st.one_of(
        st.lists(st.lists(any_float, min_size=2, max_size=2), min_size=3, max_size=3),
        st.builds(lambda fill: np.full((3, 2), fill), any_float),
        st.builds(lambda offset: SPREAD + offset, st.floats(-1e10, 1e10)),
        st.just(np.zeros((3, 2), dtype=bool)), st.just(np.zeros((3, 2), dtype=complex)), st.just(np.zeros((1, 2))),
        st.just(np.zeros((2, 3, 2))), st.just([[1.0, 2.0], [3.0]]), junk,
    )
    return mostly(valid, bad, odds=3)


@st.composite
def options_dicts(draw):
    keys = draw(st.lists(st.sampled_from(["positions", "velocities", "goals", "unrelated", "position", 7]),
                         unique=True, max_size=3))
    return {key: draw(_array_value(key)) for key in keys}


options_strategy = mostly(st.one_of(st.none(), options_dicts()), junk, odds=8)


@SETTINGS
@given(options=options_strategy, seed=st.integers(0, 2))
def test_core_reset_options_are_valid_or_raise_value_error(options, seed):
    config = EnvConfig(scenario="random", n_agents=3, d_min=2.0)
    core = SwarmCore(config, batch_size=2)
    try:
        core.reset(seeds=[seed, seed + 1], options=options)
    except ValueError:
        event("ValueError")
        return
    event("valid start")
    check_start_state(core, config)


@SETTINGS
@given(options=options_strategy)
def test_env_reset_options_are_valid_or_raise_value_error(options):
    env = ca_env.parallel_env(scenario="antipodal", n_agents=3, d_min=2.0)
    try:
        observations, infos = env.reset(seed=0, options=options)
    except ValueError:
        return
    assert all(np.isfinite(o).all() for o in observations.values())
    check_start_state(env.core, env.config)


# --- step actions -------------------------------------------------------------------------------

action_junk = st.one_of(
    st.none(), st.text(max_size=3), st.lists(st.floats(allow_nan=False, width=32), max_size=3), st.just(np.nan),
    st.just(object()), st.integers(-10, 10), st.just(np.float32(0.5)), st.just([10**400, 0]), st.just([True, False]),
    st.just(np.zeros(2, dtype=complex) + 1j), st.just([1e200, 0.0]),
)
@st.composite
def action_dicts(draw):
    agents = draw(st.lists(st.sampled_from(["quad_0", "quad_1", "quad_2"]), unique=True, max_size=3))
    valid = st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
    bad = st.one_of(st.tuples(st.sampled_from([math.nan, math.inf, -math.inf]), st.floats(-2.0, 2.0)),
                    st.tuples(st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)),
                    st.lists(st.floats(-1.0, 1.0), max_size=3), action_junk)
    actions = {agent: draw(mostly(valid, bad, odds=4)) for agent in agents}
    if draw(st.integers(0, 9)) == 0:
        actions[draw(st.sampled_from(["quad_9", "x", 0]))] = (0.0, 0.0)
    return actions


actions_strategy = mostly(action_dicts(), action_junk, odds=10)


@pytest.mark.parametrize("law", [None, "robust", "many-vehicle"])
@SETTINGS
@given(actions=actions_strategy)
def test_env_step_actions_are_valid_or_raise_value_error(law, actions):
    base = ca_env.parallel_env(scenario="antipodal", n_agents=3, a_max=(1.0, 1.7, 3.0))
    env = base
    if law is not None:
        from shield import ShieldWrapper

        env = ShieldWrapper(base, law)
    env.reset(seed=0)
    try:
        observations, rewards, _, _, infos = env.step(actions)
    except ValueError:
        event("ValueError")
        return
    event("stepped")
    a_max = base.config.a_max_array
    for i, agent in enumerate(base.possible_agents):
        assert np.isfinite(observations[agent]).all() and np.abs(observations[agent]).max() <= OBSERVATION_LIMIT
        assert math.isfinite(rewards[agent])
        acceleration = infos[agent]["acceleration"]
        assert finite(acceleration) and np.linalg.norm(acceleration) <= a_max[i] * (1 + 1e-12)
        if law is not None:
            assert finite(infos[agent]["shield_applied"]) and finite(infos[agent]["shield_proposed"])


@pytest.mark.parametrize("action", [[10**400, 0], np.zeros(2, dtype=complex) + 1j, [True, False]],
                         ids=["huge-int", "complex-array", "bool"])
def test_step_rejects_non_real_actions(action):
    env = ca_env.parallel_env(scenario="crossing")
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="quad_0"):
            env.step({"quad_0": action, "quad_1": [0.0, 0.0]})


def test_a_huge_finite_action_is_applied_at_full_authority_or_rejected():
    env = ca_env.parallel_env(scenario="crossing")
    env.reset(seed=0)
    try:
        with np.errstate(over="ignore"):
            _, _, _, _, infos = env.step({"quad_0": [1e200, 0.0], "quad_1": [0.0, 0.0]})
    except ValueError:
        return
    np.testing.assert_allclose(infos["quad_0"]["acceleration"], [env.config.a_max, 0.0])


# --- filter_accelerations -----------------------------------------------------------------------


def _valid_option_value(spec):
    if isinstance(spec, Flag):
        return st.booleans()
    if isinstance(spec, OneOf):
        return st.sampled_from(spec.choices)
    if isinstance(spec, PerVehicle):  # one value, or a list of them (of any length: a wrong one is a ValueError)
        one = _valid_option_value(spec.item)
        return st.one_of(one, st.lists(one, min_size=1, max_size=7), *([st.none()] if spec.none is not None else []))
    low = max(spec.low, -10.0)
    high = min(spec.high, 10.0)
    return st.floats(low, high, exclude_min=spec.low_open and low == spec.low, exclude_max=spec.high_open and high == spec.high)


@st.composite
def law_options(draw, law):
    spec = LAW_OPTIONS[law]
    options = {}
    for name in draw(st.lists(st.sampled_from(sorted(spec)), unique=True, max_size=3)) if spec else []:
        options[name] = draw(mostly(_valid_option_value(spec[name]), anything, odds=6))
    if draw(st.integers(0, 15)) == 0:
        options["no_such_option"] = 1.0
    return options


coordinate = st.one_of(st.floats(-2e9, 2e9), st.sampled_from([1e9, -1e9, 1e6, 0.0, 1e154, math.nan, math.inf]))


@st.composite
def filter_inputs(draw, law):
    n = draw(mostly(st.just(2) if law == "two-vehicle" else st.integers(1, 6), st.integers(0, 4), odds=8))
    batch = draw(mostly(st.sampled_from([(), (2,), (1, 2)]), st.sampled_from([(0,), (3, 0)]), odds=10))
    shape = batch + (n, 2)
    size = int(np.prod(shape))

    def array(limit, scale):
        valid = st.one_of(
            st.lists(st.floats(-scale, scale), min_size=size, max_size=size),
            st.lists(st.floats(-limit, limit), min_size=size, max_size=size),
        ).map(lambda values: np.array(values, dtype=float).reshape(shape))
        bad = st.one_of(
            st.just(np.zeros(shape, dtype=bool)), st.just(np.zeros(shape, dtype=complex) + 1j),
            st.just(np.zeros(batch + (n + 1, 2))), st.just(np.zeros(batch + (n, 3))), junk,
            st.just(np.arange(size, dtype=np.int64).reshape(shape) * 10),
            st.lists(coordinate, min_size=size, max_size=size).map(lambda values: np.array(values).reshape(shape)),
        )
        return draw(mostly(valid, bad, odds=8))

    positions = array(POSITION_LIMIT, 20.0)
    velocities = array(VELOCITY_LIMIT, 8.0)
    nominal = array(NOMINAL_LIMIT, 5.0)
    a_max = draw(mostly(
        st.one_of(st.floats(0.1, 5.0), st.floats(*A_MAX_RANGE),
                  st.lists(st.floats(0.1, 5.0), min_size=n, max_size=n).map(np.array),
                  st.lists(st.floats(0.1, 5.0), min_size=size // 2, max_size=size // 2).map(
                      lambda values: np.array(values).reshape(shape[:-1]))),
        st.one_of(st.sampled_from([0.0, -1.0, 1e-320, 1e300, math.inf, math.nan, True]),
                  st.lists(st.floats(0.1, 5.0), min_size=n + 1, max_size=n + 1).map(np.array),
                  st.just(np.ones(shape[:-1], dtype=bool)), st.just(np.ones(shape[:-1], dtype=complex)), junk),
        odds=8))
    d_min = draw(mostly(st.one_of(st.floats(0.5, 5.0), st.floats(1e-9, D_MIN_RANGE[1])),
                        st.one_of(st.sampled_from([0.0, -1.0, 2e6, math.nan, math.inf, True, "2"]), junk), odds=8))
    dt = draw(mostly(st.one_of(st.floats(0.01, 0.5), st.floats(*DT_RANGE)),
                     st.one_of(st.sampled_from([0.0, 1e-7, 1e4, math.inf, True, "0.05"]), junk), odds=8))
    return positions, velocities, nominal, a_max, d_min, dt


@pytest.mark.parametrize("law", list(LAWS))
@SETTINGS
@given(data=st.data())
def test_filter_accelerations_is_valid_or_raises_value_error(law, data):
    positions, velocities, nominal, a_max, d_min, dt = data.draw(filter_inputs(law))
    options = data.draw(law_options(law))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # an overflow inside a law is a failure too
        try:
            result = filter_accelerations(positions, velocities, nominal, d_min=d_min, a_max=a_max, dt=dt, law=law,
                                          **options)
        except ValueError:
            event("ValueError")
            return
    event("filtered")
    accelerations = np.asarray(result.accelerations)
    assert accelerations.shape == np.shape(positions)
    assert np.isfinite(accelerations).all() and np.isfinite(np.asarray(result.nominal)).all()
    bound = np.broadcast_to(np.asarray(a_max, dtype=float), accelerations.shape[:-1])
    assert np.all(np.linalg.norm(accelerations, axis=-1) <= bound * (1 + 1e-9))
    assert np.asarray(result.active).shape == accelerations.shape[:-1]


@pytest.mark.parametrize("law, options", [
    ("two-vehicle", {}), ("many-vehicle", {}), ("robust", {}), ("robust", {"engine": "compiled"}),
    ("robust", {"certificate": "timed"}), ("robust", {"certificate": "timed", "engine": "compiled"}),
], ids=["two-vehicle", "many-vehicle", "robust", "robust-compiled", "robust-timed", "robust-timed-compiled"])
@pytest.mark.parametrize("corner", range(8))
def test_every_law_at_the_corners_of_the_bounds(law, options, corner):
    """The magnitude bounds are what keeps the arithmetic finite: try their extremes."""
    rng = np.random.default_rng(corner)
    n = 2 if law == "two-vehicle" else 4
    scale_p = [POSITION_LIMIT, 1.0][corner % 2]
    a_max = [A_MAX_RANGE[0], A_MAX_RANGE[1]][(corner // 2) % 2]
    dt = [DT_RANGE[0], DT_RANGE[1]][(corner // 4) % 2]
    positions = np.clip(rng.uniform(-1, 1, (n, 2)) * scale_p, -POSITION_LIMIT, POSITION_LIMIT)
    velocities = np.sign(rng.uniform(-1, 1, (n, 2))) * VELOCITY_LIMIT
    nominal = np.sign(rng.uniform(-1, 1, (n, 2))) * NOMINAL_LIMIT
    if law == "robust" and scale_p == POSITION_LIMIT:
        # The robust law holds its claim only where its slack covers rounding (shield.robust.POSITION_RANGE):
        # beyond, it refuses the positions by name; its corner is that range.
        from shield.robust import POSITION_RANGE

        with pytest.raises(ValueError, match="positions .*POSITION_RANGE"):
            filter_accelerations(positions, velocities, nominal, d_min=2.0, a_max=a_max, dt=dt, law=law, **options)
        positions = positions * (POSITION_RANGE / POSITION_LIMIT)
    for d_min in (D_MIN_RANGE[1], 1e-9, 2.0):
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            result = filter_accelerations(positions, velocities, nominal, d_min=d_min, a_max=a_max, dt=dt, law=law,
                                          **options)
        assert np.isfinite(result.accelerations).all()
        assert np.all(np.linalg.norm(result.accelerations, axis=-1) <= a_max * (1 + 1e-9))


# --- the declared boundary itself ---------------------------------------------------------------


@pytest.mark.parametrize("law", list(LAWS))
def test_declared_options_are_the_laws_keyword_parameters(law):
    """LAW_OPTIONS declares exactly each law's options, and every default passes its spec."""
    import inspect

    from shield.filter import law_function

    parameters = inspect.signature(law_function(law)).parameters
    options = {name: p.default for name, p in parameters.items()
               if name not in ("positions", "velocities", "nominal_accelerations", "d_min", "a_max", "dt")}
    assert set(options) == set(LAW_OPTIONS[law])
    for name, default in options.items():
        assert LAW_OPTIONS[law][name].accepts(default), (law, name, default)


def test_declared_choices_are_the_law_modules_constants():
    from shield.many_vehicle import COMBINATIONS
    from shield.robust import CERTIFICATES, ENGINES
    from shield.two_vehicle import ALPHA_MODES

    assert LAW_OPTIONS["two-vehicle"]["alpha_mode"].choices == ALPHA_MODES
    assert LAW_OPTIONS["many-vehicle"]["combination"].choices == COMBINATIONS
    assert LAW_OPTIONS["robust"]["engine"].choices == ENGINES
    assert LAW_OPTIONS["robust"]["certificate"].choices == CERTIFICATES


STATE = dict(positions=np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]), velocities=np.zeros((3, 2)),
             nominal_accelerations=np.zeros((3, 2)))


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(a_max=np.ones(2)), r"a_max has shape \(2,\), expected a scalar or shape \(3,\)"),
        (dict(positions=np.zeros((0, 2)), velocities=np.zeros((0, 2)), nominal_accelerations=np.zeros((0, 2)),
              law="many-vehicle"), "at least one vehicle"),
        (dict(velocities=np.full((3, 2), 1e154)),
         "velocities has a coordinate of magnitude 1e154 m/s, beyond the model's bound of 1e6 m/s"),
        (dict(positions=STATE["positions"] * 1e299), "positions has a coordinate of magnitude"),
        (dict(positions=STATE["positions"] > 5), "positions must hold real numbers.*bool"),
        (dict(nominal_accelerations=np.zeros((3, 2)) + 1j), "nominal_accelerations must hold real numbers.*complex"),
        (dict(positions=[[0, 0], [1]]), "positions must be a numeric array"),
        (dict(creep_speed="x"), "shield law 'robust': option creep_speed must be a number in \\[0, inf\\)"),
        (dict(turn=math.nan), "shield law 'robust': option turn must be a finite number"),
        (dict(keep_moving=1), "option keep_moving must be a bool"),
        (dict(turns=1.0), "unexpected keyword option.*'turns'.*accepted: .*creep_speed, .*keep_moving"),
        (dict(law="many-vehicle", combination="bogus"), "option combination must be one of 'paper', 'centroid', 'largest'"),
        (dict(law="many-vehicle", margin="no"), "shield law 'many-vehicle': option margin must be a bool"),
        (dict(law="two-vehicle", alpha_mode=1), "option alpha_mode must be one of 'single', 'cooperative'"),
        (dict(law="none", margin=True), "law 'none' takes no options"),
        (dict(d_min=True), r"d_min must be a number in \(0, 1e6\] m, got True"),
        (dict(d_min=math.inf), "d_min must be"),
        (dict(dt="0.05"), "dt must be a number in"),
        (dict(dt=0.0), "dt must be a number in"),
        (dict(a_max=1e-320), r"a_max must be finite, each a number in \[1e-6, 1e6\] m/s\^2, got 1e-320"),
        (dict(a_max=np.ones(3, dtype=bool)), "a_max must hold real numbers.*bool"),
    ],
)
def test_filter_accelerations_names_the_problem(change, message):
    arguments = {**STATE, "d_min": 2.0, "dt": 0.05, "a_max": 1.7, "law": "robust", **change}
    if arguments["law"] == "two-vehicle":
        arguments = {**arguments, **{k: v[:2] for k, v in STATE.items()}}
    with pytest.raises(ValueError, match=message):
        filter_accelerations(**arguments)


def test_law_functions_check_their_own_flags():
    from shield.many_vehicle import many_vehicle_law
    from shield.two_vehicle import two_vehicle_law

    two = (np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="margin must be a bool"):
        two_vehicle_law(*two, d_min=2.0, a_max=1.7, dt=0.05, margin="no")
    with pytest.raises(ValueError, match="paper_angle must be a bool"):
        two_vehicle_law(*two, d_min=2.0, a_max=1.7, dt=0.05, paper_angle=None)
    with pytest.raises(ValueError, match="margin must be a bool"):
        many_vehicle_law(*two, d_min=2.0, a_max=1.7, dt=0.05, margin=0)


@pytest.mark.parametrize("law", list(LAWS))
def test_valid_input_of_every_dtype_gives_the_float_result(law):
    """Checks only: ints and float32 are read as the same floats as before (bit for bit)."""
    positions = np.array([[0, 0], [3, 0]])
    velocities = np.array([[1, 0], [-1, 0]])
    nominal = np.array([[1, 1], [0, -1]])
    base = filter_accelerations(positions.astype(float), velocities.astype(float), nominal.astype(float),
                                d_min=2.0, a_max=1.7, dt=0.05, law=law)
    for dtype in (np.int64, np.int32, np.float32):
        other = filter_accelerations(positions.astype(dtype), velocities.astype(dtype), nominal.astype(dtype),
                                     d_min=2.0, a_max=1.7, dt=0.05, law=law)
        np.testing.assert_array_equal(other.accelerations, base.accelerations)


@pytest.mark.parametrize("field, value", [("n_agents", 10**6 + 1), ("n_agents", 10**400),
                                          ("neighbors_observed", 1001), ("neighbors_observed", 2**62)])
def test_sizes_that_would_exhaust_memory_are_rejected(field, value):
    """Array sizes come from n_agents and neighbors_observed: a huge one is a ValueError, not an OOM kill."""
    with pytest.raises(ValueError, match=f"EnvConfig.{field}"):
        EnvConfig(**{field: value})


def test_the_size_limits_themselves_are_accepted():
    from ca_env.config import N_AGENTS_LIMIT, NEIGHBORS_LIMIT

    assert EnvConfig(n_agents=N_AGENTS_LIMIT).n_agents == N_AGENTS_LIMIT
    assert EnvConfig(neighbors_observed=NEIGHBORS_LIMIT).observation_size == 4 + 5 * NEIGHBORS_LIMIT
