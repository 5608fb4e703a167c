"""The law ``robust-separating`` (shield/separating.py): the robust law with ``separate_moving`` on, under its own
name, through every path a law name runs through, failing closed as the option does."""

from __future__ import annotations

import numpy as np
import pytest

from ca_env import EnvConfig
from ca_env.comms import CONDITION_PRESETS
from shield import LAWS, Shield, filter_accelerations
from shield.registry import claims_safety, law_spec
from shield.robust import robust_law, robust_view_law
from shield.separating import FIXED_OPTIONS, NAME, robust_separating_law, separating_claim

D_MIN, A, DT = 2.0, 1.7, 0.05


def _crowd(seed: int, b: int = 32, n: int = 3):
    """``b`` copies of ``n`` vehicles at rest on a ring just over d_min apart (where the in-step clearance
    certifies nothing), with PD inputs toward the antipodal goals (tests/test_separation.py's rim case)."""
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0, 2 * np.pi, (b, 1)) + 2 * np.pi * np.arange(n) / n
    radius = (D_MIN + rng.uniform(0.0, 0.25, (b, 1))) / (2 * np.sin(np.pi / n))
    positions = radius[..., None] * np.stack([np.cos(angle), np.sin(angle)], -1)
    velocities = np.zeros((b, n, 2))
    nominal = np.clip(-1.5 * 2 * positions, -A, A)
    nominal *= np.minimum(1.0, A / np.maximum(np.linalg.norm(nominal, axis=-1, keepdims=True), 1e-12))
    return positions, velocities, nominal


def test_registered_with_the_robust_options_less_the_fixed_ones():
    assert NAME in LAWS and claims_safety(NAME)
    spec, robust = law_spec(NAME), law_spec("robust")
    assert set(spec.options) == set(robust.options) - set(FIXED_OPTIONS)
    names, any_option = spec.accepted_options
    assert names == set(spec.options) and not any_option
    assert spec.view_law is not None and not spec.peer and spec.dims == (2, 3)  # in space too (shield.separation)
    assert spec.certified_start == robust.certified_start and spec.bind is robust.bind


def test_it_is_the_robust_law_with_separate_moving_bit_for_bit():
    positions, velocities, nominal = _crowd(0)
    a_max = np.full(positions.shape[:2], A)
    kwargs = dict(d_min=D_MIN, a_max=a_max, dt=DT)
    # Its default certificate is the stopping one (shield/separating.py), the robust law's the timed one since
    # 2026-12-24, commit 8aa497a; with certificate="timed" it is the robust law's default with the option.
    ours = filter_accelerations(positions, velocities, nominal, law=NAME, **kwargs)
    theirs = robust_law(positions, velocities, nominal, separate_moving=True, certificate="stopping", **kwargs)
    plain = robust_law(positions, velocities, nominal, certificate="stopping", **kwargs)
    assert np.array_equal(ours.accelerations, theirs.accelerations)
    assert np.array_equal(ours.active, theirs.active)
    timed = filter_accelerations(positions, velocities, nominal, law=NAME, certificate="timed", **kwargs)
    default = robust_law(positions, velocities, nominal, separate_moving=True, **kwargs)
    assert np.array_equal(timed.accelerations, default.accelerations) and np.array_equal(timed.active, default.active)
    # On received views (a noisy view of each receiver, the robust view law with the option).
    b, n = positions.shape[:2]
    rng = np.random.default_rng(1)
    view_p = positions[:, None] + rng.uniform(-0.07, 0.07, (b, n, n, 2))
    view_v = velocities[:, None] + rng.uniform(-0.07, 0.07, (b, n, n, 2))
    idx = np.arange(n)
    view_p[:, idx, idx], view_v[:, idx, idx] = positions, velocities
    ages = np.zeros((b, n, n))
    ages[:, idx, idx] = 0.0
    view_kwargs = dict(kwargs, position_noise=0.1, velocity_noise=0.1)
    shield = Shield(NAME, D_MIN, DT)
    from ca_env.comms import ReceivedView

    view = ReceivedView(positions=view_p, velocities=view_v, ages=ages, position_noise=0.1, velocity_noise=0.1)
    ours = shield.filter_view(view, nominal, a_max)
    theirs = robust_view_law(view_p, view_v, ages, nominal, separate_moving=True, certificate="stopping", **view_kwargs)
    plain = robust_view_law(view_p, view_v, ages, nominal, certificate="stopping", **view_kwargs)
    assert np.array_equal(ours.accelerations, theirs.accelerations)
    assert not np.array_equal(ours.accelerations, plain.accelerations)  # the option changes something here


@pytest.mark.parametrize("options, message", [
    ({"non_cooperative": (True, False)}, "separate_moving option does not cover non-cooperative"),
    ({"separate_moving": False}, "unexpected keyword option"),
    ({"separate": True}, "unexpected keyword option"),
    ({"bogus": 1}, "unexpected keyword option"),
])
def test_fails_closed_as_the_option_does(options, message):
    positions = np.array([[0.0, 0.0], [6.0, 0.0]])
    zeros = np.zeros((2, 2))
    with pytest.raises(ValueError, match=message):
        filter_accelerations(positions, zeros, zeros, law=NAME, d_min=D_MIN, a_max=np.full(2, A), dt=DT, **options)
    with pytest.raises(ValueError, match=message):
        Shield(NAME, D_MIN, DT, options)
    # Called directly, the function refuses the options it fixes and those it does not take, in one line.
    with pytest.raises(ValueError, match=f"{NAME}"):
        robust_separating_law(positions, zeros, zeros, d_min=D_MIN, a_max=np.full(2, A), dt=DT,
                              **({"separate_moving": True} if "separate" in str(options) or "bogus" in options
                                 else {"bogus": 0}))


def test_its_claim_names_condition_7():
    config = EnvConfig(**CONDITION_PRESETS["starmac"])
    assert separating_claim(config) is None
    exact = EnvConfig(n_agents=4, non_cooperative=1)
    reason = separating_claim(exact, coasting=True)
    assert reason is not None and "separate_moving" in reason  # condition 7: every vehicle runs the law
    with pytest.raises(ValueError, match="separate_moving"):
        separating_claim(config, separate_moving=False)
    assert "condition 7" in separating_claim.__doc__


def test_wrapper_and_ca_eval_run_it_on_a_real_link(tmp_path, capsys):
    from ca_env import parallel_env
    from shield import ShieldWrapper
    from train.evaluate import main

    env = ShieldWrapper(parallel_env(EnvConfig(n_agents=4, scenario="antipodal", **CONDITION_PRESETS["crazyswarm"])),
                        NAME)
    observations, _ = env.reset(seed=0)
    for _ in range(5):
        observations, *_ = env.step({agent: env.action_space(agent).sample() for agent in env.agents})
    assert env.agents and len(observations) == 4
    out = tmp_path / "eval.json"
    code = main(["--scenario", "antipodal", "--n-agents", "4", "--policy", "goal", "--shield", NAME,
                 "--conditions", "crazyswarm", "--episodes", "1", "--max-steps", "40", "--json", str(out),
                 "--no-progress"])
    assert code in (0, None)
    import json

    summary = json.loads(out.read_text())
    assert summary["safety_claim"] is None and summary["metrics"]["violations"] == 0
    # A non-cooperative vehicle: the option's argument does not cover it, refused in one line (exit 2).
    with pytest.raises(SystemExit) as exit_info:
        main(["--scenario", "antipodal", "--n-agents", "4", "--policy", "zero", "--shield", NAME,
              "--non-cooperative", "1", "--episodes", "1", "--max-steps", "5", "--no-progress"])
    assert exit_info.value.code == 2
    assert "separate_moving option does not cover non-cooperative" in capsys.readouterr().err


def test_ca_eval_claim_of_the_robust_law_names_the_option():
    """ca-eval's safety claim passes the robust law's separate_moving option on to condition 7."""
    from train.evaluate import EvalArgs, safety_claim

    exact = EnvConfig(n_agents=4, non_cooperative=1)
    args = EvalArgs(policy="zero", shield="robust", shield_options={"separate_moving": True}, config=exact)
    reason = safety_claim(args)
    assert reason is not None and "separate_moving" in reason
    args.shield_options = {}
    assert safety_claim(args) is None  # the coasting vehicle is covered without the option
